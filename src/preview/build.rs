//! Bringing what the preview shows up to date through the asset graph, in process, and finding out
//! what failed and why (the gallery shows a failed part as a red card with its error).

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;

use anyhow::Result;

use super::catalog::Item;
use crate::error::input_error;
use crate::graph::exec::{self, BuildOptions, Mode};
use crate::graph::jobs;
use crate::graph::paths::Project;
use crate::graph::plan::{Graph, Targets};
use crate::graph::report::Reporter;
use crate::graph::stages;

/// What a build came to.
#[derive(Debug, Default, Clone)]
pub struct BuildResult {
    /// Nodes rebuilt, `KIND:NAME`, in completion order.
    pub rebuilt: Vec<String>,
    /// Nodes that failed, with their error.
    pub failed: BTreeMap<String, String>,
    /// Nodes not built because something they need failed, with the failed node.
    pub skipped: BTreeMap<String, String>,
}

fn targets(items: &[Item]) -> Targets {
    Targets { assets: items.iter().map(|item| item.id.clone()).collect(), ..Targets::default() }
}

fn options(items: &[Item], mode: Mode) -> BuildOptions {
    BuildOptions { mode, ..BuildOptions::build(targets(items), jobs::default_jobs()) }
}

/// Builds what `items` need. `changed` are the sources the watcher saw change, trusted (see
/// [`exec::run_changed`]); none means it does not know, and every file is looked at. A manifest problem is an error; a failing node is reported in the result.
pub fn build(project: &Project, items: &[Item], changed: &[PathBuf]) -> Result<BuildResult> {
    let options = options(items, Mode::Build);
    // Errors of failing nodes also go to stderr, as `sprig build` prints them.
    let mut reporter = Reporter::new(crate::graph::report::MessageFormat::Human, false);
    // No paths: the watcher does not know what changed (the first refresh, a rescan).
    let changes = if changed.is_empty() { exec::Changes::Unknown } else { exec::Changes::Sources(changed) };
    let summary = exec::run_changed(project, stages::builtin(), &options, changes, &mut reporter)?;
    let mut result = BuildResult { rebuilt: summary.built_nodes.clone(), ..BuildResult::default() };
    if summary.failed > 0 || summary.skipped > 0 {
        find_failures(project, items, &mut result)?;
    }
    Ok(result)
}

/// The graph's summary counts failures without naming them, so each node of the selection not
/// rebuilt now runs once more on its own (`build-node`'s path: up-to-date nodes rewrite nothing)
/// in dependency order; the first error of a node is its error, and what depends on it is skipped.
fn find_failures(project: &Project, items: &[Item], result: &mut BuildResult) -> Result<()> {
    let graph = Graph::load(project, stages::builtin())?;
    let selection = graph.select(&targets(items))?;
    let rebuilt: BTreeSet<&str> = result.rebuilt.iter().map(String::as_str).collect();
    for &index in &graph.order {
        let node = &graph.nodes[index];
        if !selection.included[index] || rebuilt.contains(node.id.as_str()) {
            continue;
        }
        let broken_dep = node
            .deps
            .iter()
            .map(|&dep| &graph.nodes[dep].id)
            .find(|dep| result.failed.contains_key(dep.as_str()) || result.skipped.contains_key(dep.as_str()));
        if let Some(dep) = broken_dep {
            let cause = result.skipped.get(dep).cloned().unwrap_or_else(|| dep.clone());
            result.skipped.insert(node.id.clone(), cause);
            continue;
        }
        if let Err(error) = exec::run_single(project, stages::builtin(), &node.id) {
            result.failed.insert(node.id.clone(), format!("{error:#}"));
        }
    }
    Ok(())
}

/// `--no-build`: an error naming every stale node (the graph's check prints each with its reason).
pub fn ensure_fresh(project: &Project, items: &[Item]) -> Result<()> {
    let options = options(items, Mode::Check);
    let mut reporter = Reporter::new(crate::graph::report::MessageFormat::Human, false);
    let summary = exec::run(project, stages::builtin(), &options, &mut reporter)?;
    let stale = summary.pending + summary.maybe;
    if stale > 0 {
        return Err(input_error(format!(
            "--no-build: {stale} asset(s) the preview needs are stale (listed above as `stale: NODE: reason`); \
             run without --no-build to rebuild them, or `sprig build`"
        )));
    }
    Ok(())
}
