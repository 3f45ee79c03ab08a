//! One gallery card per plant, part and scene: what the build left for it (images, numbers,
//! warnings, links), whether it failed, and for scenes the `sprig check` verdict.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use serde::Serialize;
use sprig_runtime::check::{CheckSettings, check_scene};
use sprig_runtime::format::build_manifest::BuildManifest;
use sprig_runtime::format::plant::{Plant, SegmentList};
use sprig_runtime::load::{self, LoadOptions};

use super::build::BuildResult;
use super::catalog::{Item, ItemKind};
use crate::trace::TraceReport;

/// An image on a card, written into the preview folder.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Picture {
    pub label: String,
    /// Relative to the preview folder, `/` separators.
    pub file: String,
    pub width: u32,
    pub height: u32,
    pub animated: bool,
    /// Short content hash: the page asks for `file?v=HASH`, so a reloaded page never shows a
    /// cached old image.
    pub version: String,
}

/// A link to a build output, relative to the preview folder.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct OutputLink {
    pub label: String,
    pub href: String,
}

/// The check's verdict on a scene.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Verdict {
    pub passed: bool,
    /// `name = value unit (limit L)` of every failing metric.
    pub failing: Vec<String>,
    /// The metric with the least margin, as `sprig check` prints it.
    pub tightest: Option<String>,
    pub seconds_simulated: f64,
}

/// Whether the card's assets built.
#[derive(Debug, Clone, Serialize, PartialEq)]
#[serde(tag = "state", rename_all = "kebab-case")]
pub enum Health {
    Built,
    /// This asset or one it needs failed; the images (if any) are the last good ones.
    Failed {
        node: String,
        error: String,
    },
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Card {
    pub kind: ItemKind,
    pub name: String,
    pub id: String,
    pub location: String,
    pub health: Health,
    pub pictures: Vec<Picture>,
    /// Key numbers, in display order.
    pub numbers: Vec<(String, String)>,
    pub warnings: Vec<String>,
    pub links: Vec<OutputLink>,
    pub verdict: Option<Verdict>,
    /// Hash of every build output the card depends on: the card is redone only when it changes.
    pub fingerprint: String,
}

/// The build outputs' content hashes by path (`build-out/manifest.json`); a file missing from it
/// is hashed directly.
#[derive(Debug, Default)]
pub struct OutputHashes {
    by_path: BTreeMap<String, (String, String)>,
}

impl OutputHashes {
    pub fn load(build_out: &Path) -> Self {
        let path = build_out.join(crate::graph::paths::BUILD_MANIFEST);
        let manifest: Option<BuildManifest> =
            std::fs::read(&path).ok().and_then(|bytes| serde_json::from_slice(&bytes).ok());
        let by_path = manifest
            .map(|manifest| {
                manifest.outputs.into_iter().map(|output| (output.path, (output.hash.0, output.node))).collect()
            })
            .unwrap_or_default();
        Self { by_path }
    }

    /// Hash over the outputs of every node of `closure`, as listed, plus the failures among them.
    pub fn fingerprint(&self, build_out: &Path, item: &Item, closure_outputs: &[String], health: &Health) -> String {
        let mut hasher = blake3::Hasher::new();
        hasher.update(item.id.as_bytes());
        for output in closure_outputs {
            hasher.update(output.as_bytes());
            match self.by_path.get(output) {
                Some((hash, _)) => hasher.update(hash.as_bytes()),
                None => match std::fs::read(build_out.join(output)) {
                    Ok(bytes) => hasher.update(blake3::hash(&bytes).as_bytes()),
                    Err(_) => hasher.update(b"missing"),
                },
            };
        }
        if let Health::Failed { node, error } = health {
            hasher.update(node.as_bytes());
            hasher.update(error.as_bytes());
        }
        hasher.finalize().to_hex()[..16].to_owned()
    }
}

/// The health of an item after a build: the first failed or skipped node of its closure.
pub fn health(item: &Item, build: &BuildResult) -> Health {
    if let Some(error) = build.failed.get(&item.id) {
        return Health::Failed { node: item.id.clone(), error: error.clone() };
    }
    for node in &item.closure {
        if let Some(error) = build.failed.get(node) {
            return Health::Failed { node: node.clone(), error: format!("needs {node}, which failed: {error}") };
        }
    }
    if let Some(cause) = build.skipped.get(&item.id) {
        let error = build.failed.get(cause).cloned().unwrap_or_default();
        return Health::Failed { node: cause.clone(), error: format!("needs {cause}, which failed: {error}") };
    }
    Health::Built
}

/// Where a card's files go and where the build outputs are.
#[derive(Debug)]
pub struct Folders {
    pub build_out: PathBuf,
    pub preview: PathBuf,
    /// `build-out/` as seen from the preview folder (for links).
    pub build_out_from_preview: String,
}

impl Folders {
    pub fn new(build_out: PathBuf, preview: PathBuf) -> Self {
        let build_out_from_preview = relative_path(&preview, &build_out);
        Self { build_out, preview, build_out_from_preview }
    }

    fn link(&self, label: &str, output: &str) -> Option<OutputLink> {
        self.build_out
            .join(output)
            .is_file()
            .then(|| OutputLink { label: label.to_owned(), href: format!("{}/{output}", self.build_out_from_preview) })
    }
}

/// `to` relative to the folder `from` (both made absolute and canonical where they exist), with
/// `/` separators.
pub fn relative_path(from: &Path, to: &Path) -> String {
    let absolute = |path: &Path| {
        std::fs::canonicalize(path).unwrap_or_else(|_| std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf()))
    };
    let (from, to) = (absolute(from), absolute(to));
    let from: Vec<_> = from.components().collect();
    let to: Vec<_> = to.components().collect();
    let common = from.iter().zip(&to).take_while(|(a, b)| a == b).count();
    let mut parts: Vec<String> = vec!["..".to_owned(); from.len() - common];
    parts.extend(to[common..].iter().map(|part| part.as_os_str().to_string_lossy().into_owned()));
    if parts.is_empty() { ".".to_owned() } else { parts.join("/") }
}

/// The size of a PNG or TGA without decoding it.
pub fn image_size(bytes: &[u8]) -> Option<(u32, u32)> {
    image::ImageReader::new(std::io::Cursor::new(bytes)).with_guessed_format().ok()?.into_dimensions().ok()
}

/// Copies an image from `build-out/` into the preview folder (atomically) and describes it.
pub fn copy_picture(folders: &Folders, output: &str, file: &str, label: &str) -> Result<Option<Picture>> {
    let Ok(bytes) = std::fs::read(folders.build_out.join(output)) else { return Ok(None) };
    picture_from_bytes(folders, &bytes, file, label, false).map(Some)
}

/// Writes image bytes into the preview folder and describes them.
pub fn picture_from_bytes(folders: &Folders, bytes: &[u8], file: &str, label: &str, animated: bool) -> Result<Picture> {
    let (width, height) = image_size(bytes).unwrap_or((0, 0));
    let destination = folders.preview.join(file);
    if let Some(parent) = destination.parent() {
        std::fs::create_dir_all(parent).with_context(|| format!("{}: cannot create the folder", parent.display()))?;
    }
    if std::fs::read(&destination).ok().as_deref() != Some(bytes) {
        crate::fsio::write_atomic(&destination, bytes)?;
    }
    Ok(Picture {
        label: label.to_owned(),
        file: file.to_owned(),
        width,
        height,
        animated,
        version: blake3::hash(bytes).to_hex()[..12].to_owned(),
    })
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let bytes = std::fs::read(path).with_context(|| format!("{}: cannot read", path.display()))?;
    serde_json::from_slice(&bytes).with_context(|| format!("{}: not a valid file of its format", path.display()))
}

/// A part's card without pictures from the renderer: the trace overlay (`NAME.preview.png`),
/// its numbers and warnings.
pub fn part_card(folders: &Folders, item: &Item, card: &mut Card) -> Result<()> {
    let name = &item.name;
    let report_path = folders.build_out.join(format!("parts/{name}.report.json"));
    if let Ok(report) = read_json::<TraceReport>(&report_path) {
        let segments: usize = report.branches.iter().map(|branch| branch.segments).sum();
        card.numbers.push(("segments".into(), segments.to_string()));
        card.numbers.push(("branches".into(), report.branches.len().to_string()));
        card.numbers.push(("re-skin PSNR".into(), format!("{:.1} dB", report.reskin_psnr_db)));
        for gate in report.gates.iter().filter(|gate| !gate.passed) {
            card.warnings.push(format!("gate {} failed: {} (limit {})", gate.gate, gate.measured, gate.limit));
        }
        card.warnings.extend(report.warnings.iter().map(|warning| match &warning.branch {
            Some(branch) => format!("{} (branch {branch}): {}", warning.code, warning.message),
            None => format!("{}: {}", warning.code, warning.message),
        }));
    }
    if let Ok(list) = read_json::<SegmentList>(&folders.build_out.join(format!("parts/{name}.segments.json"))) {
        card.numbers.push(("strip".into(), format!("{}x{}", list.strip.width, list.strip.height)));
    }
    let overlay = format!("parts/{name}.preview.png");
    match copy_picture(folders, &overlay, &format!("parts/{name}.trace.png"), "trace overlay, re-skin, difference")? {
        Some(picture) => card.pictures.push(picture),
        None if card.health != Health::Built => {}
        None => card.warnings.push(format!(
            "no trace overlay: the graph built no {overlay}; set `preview = true` in [plant-part.{name}] \
             (or [defaults.plant-part])"
        )),
    }
    for (label, output) in [
        ("segments", format!("parts/{name}.segments.json")),
        ("report", format!("parts/{name}.report.json")),
        ("trace", format!("parts/{name}.trace.json")),
        ("strip (TGA)", format!("parts/{name}.strip.tga")),
        ("overlay", overlay),
    ] {
        card.links.extend(folders.link(label, &output));
    }
    Ok(())
}

/// A plant's numbers and links: parts, segments over every part instance, its file.
pub fn plant_card(folders: &Folders, item: &Item, card: &mut Card) -> Result<()> {
    let plant_file = format!("plants/{}.plant.json", item.name);
    if let Ok(plant) = read_json::<Plant>(&folders.build_out.join(&plant_file)) {
        let mut segments = 0;
        for part in &plant.parts {
            let path = folders.build_out.join("plants").join(&part.segments);
            if let Ok(list) = read_json::<SegmentList>(&path) {
                segments += list.branches.iter().map(|branch| branch.segments.len()).sum::<usize>();
            }
        }
        card.numbers.push(("part instances".into(), plant.parts.len().to_string()));
        card.numbers.push(("segments".into(), segments.to_string()));
    }
    card.links.extend(folders.link("plant", &plant_file));
    Ok(())
}

/// A scene's check verdict (the runtime's `sprig check`, at its default settings) and links.
pub fn scene_card(folders: &Folders, item: &Item, card: &mut Card) -> Result<()> {
    let scene_file = sprig_runtime::format::scene::scene_file(&item.name);
    let path = folders.build_out.join(&scene_file);
    card.links.extend(folders.link("scene", &scene_file));
    if !path.is_file() {
        return Ok(());
    }
    match load::load_scene(&path, Some(&folders.build_out), LoadOptions::ALL) {
        Err(error) => card.verdict = Some(unloadable(&error.to_string())),
        Ok(loaded) => {
            let report = check_scene(&loaded, &CheckSettings::default(), &mut |_| {});
            card.numbers.push(("plants".into(), report.plants.to_string()));
            card.numbers.push(("segments".into(), report.segments.to_string()));
            let describe = |metric: &sprig_runtime::check::Metric| {
                let limit = metric.limit.map_or(String::new(), |limit| format!(" (limit {})", short(limit)));
                format!("{} = {} {}{limit}", metric.name, short(metric.value), metric.unit).replace("  ", " ")
            };
            card.verdict = Some(Verdict {
                passed: report.passed,
                failing: report.metrics.iter().filter(|metric| !metric.passed).map(describe).collect(),
                tightest: report.tightest_metric().map(describe),
                seconds_simulated: report.seconds,
            });
        }
    }
    Ok(())
}

/// Integers as integers, the rest with 4 decimals (`sprig check` prints the same way).
fn short(value: f64) -> String {
    if value == value.trunc() && value.abs() < 1e9 { format!("{value}") } else { format!("{value:.4}") }
}

fn unloadable(error: &str) -> Verdict {
    Verdict { passed: false, failing: vec![format!("cannot load: {error}")], tightest: None, seconds_simulated: 0.0 }
}

/// An empty card for an item.
pub fn blank(item: &Item, health: Health) -> Card {
    Card {
        kind: item.kind,
        name: item.name.clone(),
        id: item.id.clone(),
        location: item.location.clone(),
        health,
        pictures: Vec::new(),
        numbers: Vec::new(),
        warnings: Vec::new(),
        links: Vec::new(),
        verdict: None,
        fingerprint: String::new(),
    }
}

/// Is the item's kind shown with a check verdict?
pub fn checks(kind: ItemKind) -> bool {
    kind == ItemKind::Scene
}
