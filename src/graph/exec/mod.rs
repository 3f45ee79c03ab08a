//! Running a build: lock, plan, look at every file the selection touches (in parallel, hashing
//! only what changed), then decide and run nodes as their inputs become known, on a rayon pool.
//!
//! A node is decided when everything it needs is done: its key is computed from its inputs' hashes
//! (a rebuilt input contributes its new output hashes, so identical bytes cut the rebuild off
//! there), compared with its record, and its outputs are checked on disk. Stale nodes run on the
//! pool, at most `-j` at a time, at most `--heavy-jobs` of the memory-heavy ones, and with a token
//! from make's jobserver for every job beyond the first when there is one. Outputs are staged to
//! temporary files and renamed into place; the node's record enters the state only after the last
//! rename, and the state is saved atomically (at the end, and every second during long builds).
//!
//! - `options`: what a run is asked to do.
//! - `session`: what one run knows and changes, and the look at every file before any work.
//! - `decide`: whether a node is up to date; the dry run and the check, which only decide.
//! - `schedule`: stale nodes on the pool within the limits, and what their runs leave.
//! - `node`: one node's run: read its inputs, run its stage, write its outputs.
//! - `remote_job`: the remote cache in a node's run: download a hit, upload after a miss.
//! - `finish`: what a build leaves behind it: the running marker, the build manifest, the
//!   state, the fast path.

mod decide;
mod finish;
mod incremental;
mod node;
mod options;
mod remote_job;
mod schedule;
mod session;

use std::time::Instant;

use anyhow::{Context, Result};

use super::fastpath;
use super::files::StatCache;
use super::kind::DynKind;
use super::lock;
use super::manifest::ManifestSources;
use super::paths::{ContainmentCheck, Project};
use super::plan::Graph;
use super::report::{Event, Reporter, Summary, millis};
use super::snapshot;
use super::state::State;
use session::Session;

pub use node::WriteMode;
pub use options::{BuildOptions, Mode};

/// Runs a build (or a dry run, or a check) and returns its summary. Problems with the manifest or
/// the sources are errors (exit 2) raised before any work; a failing node is counted, not raised.
/// Frees everything it loaded: callers that live on (the preview's watcher, tests) may call it
/// again and again.
pub fn run(
    project: &Project,
    kinds: &[&'static dyn DynKind],
    options: &BuildOptions,
    reporter: &mut Reporter,
) -> Result<Summary> {
    run_with(project, kinds, options, reporter, Afterwards::Free, None)
}

/// [`run`] for a process that exits right after it (the command line): it leaves the graph and
/// the state allocated, since freeing tens of thousands of small allocations one by one costs
/// more than a whole no-op decision.
pub fn run_then_exit(
    project: &Project,
    kinds: &[&'static dyn DynKind],
    options: &BuildOptions,
    reporter: &mut Reporter,
) -> Result<Summary> {
    run_with(project, kinds, options, reporter, Afterwards::Exit, None)
}

/// What a caller of [`run_changed`] knows about what changed since its last call.
#[derive(Debug, Clone, Copy)]
pub enum Changes<'a> {
    /// The paths (absolute, or relative to the project root) a watcher of `assets-src/` saw
    /// change, every event seen: the other sources are trusted unchanged and not looked at.
    /// `build-out/` is not watched, so every file there is still looked at.
    Sources(&'a [std::path::PathBuf]),
    /// Anything may have changed (a first call, a watcher that overflowed, asked for a rescan or
    /// reported an error): every file is looked at, exactly as [`run`] does.
    Unknown,
}

/// What the preview's `--watch` calls when a watcher saw files change: brings the selected
/// targets up to date. With [`Changes::Unknown`] the result is exactly [`run`]'s. With
/// [`Changes::Sources`] only the named sources (a folder stands for every file under it) and
/// the outputs are looked at, so a source changed without being named is not seen by this call:
/// it stays as the last build left it until a call with [`Changes::Unknown`] (or any `sprig
/// build`) looks at every file and rebuilds what it concerns, since nothing records it as
/// looked at. A manifest edit, another sprig or a hand-edited state file takes the ordinary path
/// whatever the hint says. [`Summary::built_nodes`] lists the node ids rebuilt; with
/// [`Reporter::silent`] nothing is written to the terminal.
pub fn run_changed(
    project: &Project,
    kinds: &[&'static dyn DynKind],
    options: &BuildOptions,
    changes: Changes<'_>,
    reporter: &mut Reporter,
) -> Result<Summary> {
    let hint = match changes {
        Changes::Sources(paths) => Some(paths),
        Changes::Unknown => None,
    };
    run_with(project, kinds, options, reporter, Afterwards::Free, hint)
}

/// The files of the decided graph a watcher's hint leaves to look at: those the named paths are
/// or hold, and every output. Sorted.
fn hinted_files(project: &Project, decided: &fastpath::Loaded<'_>, hint: &[std::path::PathBuf]) -> Vec<u32> {
    let canonical_root = project.disk().canonicalize(&project.root).ok();
    let mut indices: Vec<u32> = Vec::new();
    for path in hint {
        let relative = if path.is_absolute() {
            let inside = path.strip_prefix(&project.root).ok();
            match inside.or_else(|| canonical_root.as_deref().and_then(|root| path.strip_prefix(root).ok())) {
                Some(relative) => relative,
                None => continue,
            }
        } else {
            path.as_path()
        };
        let Some(relative) = relative.to_str() else { continue };
        indices.extend(decided.files_under(&relative.replace('\\', "/")).map(|index| index as u32));
    }
    indices.extend(decided.files_under(super::paths::OUTPUT_DIR).map(|index| index as u32));
    indices.sort_unstable();
    indices.dedup();
    indices
}

/// Whether the process ends right after a run.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Afterwards {
    Free,
    Exit,
}

fn run_with(
    project: &Project,
    kinds: &[&'static dyn DynKind],
    options: &BuildOptions,
    reporter: &mut Reporter,
    afterwards: Afterwards,
    hint: Option<&[std::path::PathBuf]>,
) -> Result<Summary> {
    let started = Instant::now();
    let _lock = match options.mode {
        Mode::Build => Some(lock::exclusive(project, options.contention, reporter)?),
        Mode::DryRun | Mode::Check => lock::shared(project, options.contention, reporter)?,
    };
    let sources = ManifestSources::discover_remembering(project, options.mode == Mode::Build)?;
    let texts = sources.texts();
    let graph_key = fastpath::graph_key(project.disk(), kinds, &texts);
    let fast_key = fastpath::key(&graph_key, &options.targets);
    drop(texts);
    let saved_fast_path = fastpath::Saved::read(project);
    let decided = saved_fast_path.as_ref().and_then(fastpath::Saved::decided).filter(|decided| decided.key == fast_key);
    if let Some(decided) = &decided {
        let only = hint.map(|hint| hinted_files(project, decided, hint));
        match fastpath::look_at(project, decided, options.jobs, only.as_deref()) {
            fastpath::Look::NoOp => {
                let unused: Vec<String> = decided.unused().iter().map(|name| (*name).to_owned()).collect();
                let summary =
                    Summary { up_to_date: decided.selected as usize, unused: unused.len(), ..Summary::default() };
                reporter.event(&Event::Plan {
                    nodes: decided.nodes as usize,
                    selected: decided.selected as usize,
                    unused: &unused,
                });
                report_unused(reporter, options.mode, &unused);
                reporter.event(&Event::Summary {
                    summary: &summary,
                    duration_ms: millis(started.elapsed()),
                    mode: options.mode.name(),
                });
                return Ok(summary);
            }
            fastpath::Look::Changed(changed) if options.mode == Mode::Build => {
                let pool = worker_pool(options.jobs)?;
                let result = incremental::run(project, kinds, options, reporter, &pool, &graph_key, decided, &changed)?;
                if let Some((summary, bookkeeping)) = result {
                    reporter.event(&Event::Summary {
                        summary: &summary,
                        duration_ms: millis(started.elapsed()),
                        mode: options.mode.name(),
                    });
                    return bookkeeping.map(|()| summary);
                }
            }
            _ => {}
        }
    }
    drop(saved_fast_path);
    let pool = worker_pool(options.jobs)?;
    if options.mode == Mode::Build {
        fastpath::remove(project);
    }
    let graph = match snapshot::load(project, &graph_key, kinds) {
        Some(graph) => graph,
        None => {
            let graph = Graph::load_from(sources, kinds)?;
            if options.mode == Mode::Build
                && let Err(error) = snapshot::save(project, &graph_key, &graph)
            {
                // Only a cache: the next build plans from the manifests again.
                reporter.event(&Event::Note { message: &format!("warning: cannot save the planned graph: {error:#}") });
            }
            graph
        }
    };
    let selection = graph.select(&options.targets)?;
    let (state, state_note) = State::load(project);
    let (cache, cache_note) = StatCache::load(project);
    for note in [state_note, cache_note].into_iter().flatten() {
        reporter.event(&Event::Note { message: &note });
    }
    let interrupted = options.mode == Mode::Build && finish::sweep_if_interrupted(project, reporter)?;
    let mut session = Session::new(project, &graph, &selection, state, cache, options, &pool)?;
    session.previous_interrupted = interrupted;
    let unused: Vec<String> = selection.unused.iter().map(|&index| graph.nodes[index].name.clone()).collect();
    session.summary.unused = unused.len();
    reporter.event(&Event::Plan { nodes: graph.nodes.len(), selected: session.selected, unused: &unused });
    report_unused(reporter, options.mode, &unused);
    if options.mode == Mode::Build {
        reporter.start_bar(session.selected);
    }
    let result = match options.mode {
        Mode::Build => session.build(reporter),
        Mode::DryRun | Mode::Check => {
            session.plan_only(reporter);
            Ok(())
        }
    };
    reporter.finish_bar();
    result?;
    // A bookkeeping write that fails (a full disk) still gets the summary line, then the error.
    let mut bookkeeping = Ok(());
    if options.mode == Mode::Build {
        bookkeeping = session.finish();
        if bookkeeping.is_ok()
            && session.summary.failed == 0
            && session.summary.skipped == 0
            && let Err(error) = session.write_fast_path(&fast_key, &unused)
        {
            // Only a cache: without it the next no-op takes the ordinary path.
            reporter.event(&Event::Note { message: &format!("warning: cannot save the fast path: {error:#}") });
        }
    }
    let mut summary = session.summary.clone();
    summary.decided = session.selected;
    if afterwards == Afterwards::Exit {
        std::mem::forget(session);
        std::mem::forget(graph);
    }
    reporter.event(&Event::Summary {
        summary: &summary,
        duration_ms: millis(started.elapsed()),
        mode: options.mode.name(),
    });
    bookkeeping.map(|()| summary)
}

/// The pool nodes run on; started only once a run has work beyond the fast path's stat pass.
fn worker_pool(jobs: usize) -> Result<rayon::ThreadPool> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(jobs.max(1))
        .thread_name(|index| format!("sprig-job-{index}"))
        .build()
        .context("cannot start the worker threads")
}

pub(super) fn report_unused(reporter: &Reporter, mode: Mode, unused: &[String]) {
    if !unused.is_empty() && mode == Mode::Build {
        let shown: Vec<&str> = unused.iter().take(10).map(String::as_str).collect();
        let more = if unused.len() > shown.len() {
            format!(" and {} more", unused.len() - shown.len())
        } else {
            String::new()
        };
        reporter.event(&Event::Note { message: &format!("unused, not built: {}{more}", shown.join(", ")) });
    }
}

/// `sprig build-node ID`: runs exactly one node, without state or lock, for ninja (see
/// `sprig graph --format ninja`): its inputs must already be built, and outputs whose bytes do
/// not change are left untouched so that ninja's `restat` prunes what depends on them.
pub fn run_single(project: &Project, kinds: &[&'static dyn DynKind], id: &str) -> Result<()> {
    let graph = Graph::load(project, kinds)?;
    let node = graph.nodes.iter().find(|node| node.id == id).ok_or_else(|| {
        crate::error::input_error(format!(
            "no node is named {id:?} (node ids are KIND:NAME, as `sprig graph` lists them)"
        ))
    })?;
    let mut containment = ContainmentCheck::new(project);
    for input in &node.inputs {
        if input.producer.is_none() {
            containment.folder_of(&input.path).map_err(crate::error::input_error)?;
            project.check_inside(&input.path).map_err(crate::error::input_error)?;
        }
    }
    for output in &node.outputs {
        containment.folder_of(output).map_err(crate::error::input_error)?;
    }
    node::execute(project, node, WriteMode::OnlyChanged).with_context(|| format!("{} ({})", node.id, node.location))?;
    Ok(())
}
