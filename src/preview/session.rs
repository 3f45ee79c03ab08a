//! One preview folder kept up to date: each refresh brings the outputs up to date through the
//! graph, redoes only the cards whose build outputs changed (parts, then plants, then scenes, each
//! tier its own generation when more follow), writes the page and then `status.json`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Result;

use super::build::{self, BuildResult};
use super::cards::{self, Card, Folders, Health, OutputHashes};
use super::catalog::{Catalog, Item, ItemKind};
use super::gallery;
use super::status::{Status, Timings, now};
use super::visuals::{self, Spent};
use crate::error::input_error;
use crate::graph::paths::Project;

/// What the user asked for.
#[derive(Debug, Clone)]
pub struct Request {
    pub project: PathBuf,
    pub names: Vec<String>,
    pub output: PathBuf,
    pub build: bool,
    pub watching: bool,
}

/// How a refresh ended.
#[derive(Debug, Clone)]
pub struct Outcome {
    pub status: Status,
    /// Cards whose assets failed to build, or scenes whose check failed.
    pub failed_cards: usize,
    pub failed_checks: usize,
}

#[derive(Debug)]
pub struct Session {
    request: Request,
    project: Project,
    folders: Folders,
    cards: BTreeMap<String, Card>,
    /// Card order: the last good selection.
    order: Vec<String>,
    generation: u64,
}

/// Refuses an output folder that is a file or cannot be written, before any work.
pub fn prepare_output(folder: &Path) -> Result<()> {
    if folder.exists() && !folder.is_dir() {
        return Err(input_error(format!("{}: the output folder is a file, not a folder", folder.display())));
    }
    std::fs::create_dir_all(folder)
        .map_err(|error| input_error(format!("{}: cannot create the output folder: {error}", folder.display())))?;
    let probe = folder.join(".sprig-preview-probe");
    std::fs::write(&probe, b"")
        .map_err(|error| input_error(format!("{}: the output folder is not writable: {error}", folder.display())))?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

impl Session {
    pub fn open(request: Request) -> Result<Self> {
        let project = Project::open(&request.project)?;
        prepare_output(&request.output)?;
        let folders = Folders::new(project.output_dir(), request.output.clone());
        Ok(Self { request, project, folders, cards: BTreeMap::new(), order: Vec::new(), generation: 0 })
    }

    pub fn project_root(&self) -> &Path {
        &self.request.project
    }

    pub fn output(&self) -> &Path {
        &self.request.output
    }

    /// One refresh. `changed` are the watcher's hints, `since` when the first of them was seen. A
    /// manifest problem fails the refresh (the page shows it over the last good cards) and is
    /// returned as the error when nothing was ever shown.
    pub fn refresh(&mut self, changed: &[PathBuf], since: Instant) -> Result<Outcome> {
        let mut timings = Timings { detect_ms: millis(since.elapsed()), ..Timings::default() };
        let changed_names: Vec<String> = changed.iter().map(|path| self.project_relative(path)).collect();
        let prepared = self.prepare(changed, &mut timings);
        let (items, built) = match prepared {
            Ok(prepared) => prepared,
            Err(error) => {
                let message = format!("{error:#}");
                let status = Status {
                    error: Some(message),
                    changed: changed_names,
                    timings: Timings { total_ms: millis(since.elapsed()), ..timings },
                    ..Status::default()
                };
                if self.generation == 0 && !self.request.watching {
                    return Err(error);
                }
                return self.publish(status, since).map(|status| self.outcome(status));
            }
        };
        let hashes = OutputHashes::load(&self.folders.build_out);
        let mut redo: Vec<(&Item, Health, String)> = Vec::new();
        for item in &items {
            let health = cards::health(item, &built);
            let fingerprint = hashes.fingerprint(&self.folders.build_out, item, &item.closure_outputs, &health);
            if self.cards.get(&item.id).is_none_or(|card| card.fingerprint != fingerprint) {
                redo.push((item, health, fingerprint));
            }
        }
        self.order = items.iter().map(|item| item.id.clone()).collect();
        // Tiers, cheapest first: the part the artist edited shows before its plant's animation,
        // and that before the scenes' check; each tier done is a generation when more follow.
        let base = Status { rebuilt: built.rebuilt.clone(), changed: changed_names, ..Status::default() };
        let tiers = [ItemKind::Part, ItemKind::Plant, ItemKind::Scene];
        let mut refreshed = Vec::new();
        for (index, tier) in tiers.iter().enumerate() {
            for (item, health, fingerprint) in redo.iter().filter(|(item, ..)| item.kind == *tier) {
                let card = self.make_card(item, health.clone(), fingerprint.clone(), &mut timings)?;
                refreshed.push(item.id.clone());
                self.cards.insert(item.id.clone(), card);
            }
            let pending: Vec<String> = redo
                .iter()
                .filter(|(item, ..)| tiers[index + 1..].contains(&item.kind))
                .map(|(item, ..)| item.id.clone())
                .collect();
            if self.request.watching && !refreshed.is_empty() && !pending.is_empty() {
                let status = Status { refreshed: refreshed.clone(), pending, timings: timings.clone(), ..base.clone() };
                self.publish(status, since)?;
            }
        }
        let status = Status { refreshed, timings, ..base };
        let status = self.publish(status, since)?;
        Ok(self.outcome(status))
    }

    fn project_relative(&self, path: &Path) -> String {
        let root = std::fs::canonicalize(&self.request.project).unwrap_or_else(|_| self.request.project.clone());
        path.strip_prefix(&root).unwrap_or(path).to_string_lossy().replace('\\', "/")
    }

    fn prepare(&self, changed: &[PathBuf], timings: &mut Timings) -> Result<(Vec<Item>, BuildResult)> {
        let catalog = Catalog::load(&self.project)?;
        let items = catalog.select(&self.request.names)?;
        let started = Instant::now();
        let built = if self.request.build {
            build::build(&self.project, &items, changed)?
        } else {
            build::ensure_fresh(&self.project, &items)?;
            BuildResult::default()
        };
        timings.rebuild_ms = millis(started.elapsed());
        Ok((items, built))
    }

    fn make_card(&self, item: &Item, health: Health, fingerprint: String, timings: &mut Timings) -> Result<Card> {
        let mut card = cards::blank(item, health);
        card.fingerprint = fingerprint;
        let started = Instant::now();
        let mut checking = 0.0;
        match item.kind {
            ItemKind::Part => cards::part_card(&self.folders, item, &mut card)?,
            ItemKind::Plant => cards::plant_card(&self.folders, item, &mut card)?,
            ItemKind::Scene => {
                let check_started = Instant::now();
                cards::scene_card(&self.folders, item, &mut card)?;
                checking = millis(check_started.elapsed());
            }
        }
        let mut drawing = Spent::default();
        match visuals::draw(&self.folders, item, &mut card) {
            Ok(spent) => drawing = spent,
            Err(error) => card.warnings.push(format!("cannot render the preview: {error:#}")),
        }
        timings.check_ms += checking;
        timings.simulate_ms += drawing.simulate_ms;
        timings.render_ms += drawing.render_ms;
        timings.encode_ms += drawing.encode_ms;
        let drawn = drawing.simulate_ms + drawing.render_ms + drawing.encode_ms;
        timings.write_ms += (millis(started.elapsed()) - checking - drawn).max(0.0);
        Ok(card)
    }

    fn current_cards(&self) -> Vec<Card> {
        self.order.iter().filter_map(|id| self.cards.get(id).cloned()).collect()
    }

    /// Writes the page, then the status (the new generation), each atomically.
    fn publish(&mut self, mut status: Status, since: Instant) -> Result<Status> {
        self.generation += 1;
        status.generation = self.generation;
        let cards = self.current_cards();
        status.failed = cards
            .iter()
            .filter(|card| matches!(card.health, Health::Failed { .. }))
            .map(|card| card.id.clone())
            .collect();
        status.time = now();
        let page = gallery::render_page(&cards, &status, self.request.watching);
        crate::fsio::write_atomic(&self.request.output.join("index.html"), page.as_bytes())?;
        status.timings.total_ms = millis(since.elapsed());
        status.write(&self.request.output)?;
        Ok(status)
    }

    fn outcome(&self, status: Status) -> Outcome {
        let cards = self.current_cards();
        let failed_cards = cards.iter().filter(|card| matches!(card.health, Health::Failed { .. })).count();
        let failed_checks = cards.iter().filter(|card| card.verdict.as_ref().is_some_and(|v| !v.passed)).count();
        Outcome { status, failed_cards, failed_checks }
    }

    /// Every source file the selection reads (the watcher's interest), project-relative.
    pub fn cards(&self) -> Vec<Card> {
        self.current_cards()
    }
}

fn millis(duration: Duration) -> f64 {
    (duration.as_secs_f64() * 1e6).round() / 1e3
}

/// One line about a refresh, for the terminal.
pub fn describe(status: &Status) -> String {
    let mut line = format!("generation {}: ", status.generation);
    if let Some(error) = &status.error {
        line.push_str(&format!("refresh failed: {error}"));
        return line;
    }
    let list = |names: &[String]| if names.is_empty() { "nothing".to_owned() } else { names.join(", ") };
    line.push_str(&format!("rebuilt {}; redrew {}", list(&status.rebuilt), list(&status.refreshed)));
    if !status.pending.is_empty() {
        line.push_str(&format!("; next: {}", status.pending.join(", ")));
    }
    if !status.failed.is_empty() {
        line.push_str(&format!("; FAILED: {}", status.failed.join(", ")));
    }
    line.push_str(&format!(" ({:.0} ms)", status.timings.total_ms));
    line
}
