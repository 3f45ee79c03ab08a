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

use std::collections::{HashMap, HashSet, VecDeque};
use std::panic::AssertUnwindSafe;
use std::path::Path;
use std::sync::mpsc;
use std::time::{Duration, Instant, SystemTime};

use anyhow::{Context, Result, anyhow};
use rayon::prelude::*;

use crate::fsio::StagedOutputs;

use super::fastpath;
use super::fault;
use super::files::{self, FileSig, FileState, Hash, StatCache};
use super::key::{self, KeyParts, Reason};
use super::kind::{DynKind, InputUse};
use super::lock::{self, Contention};
use super::manifest::ManifestSources;
use super::outputs;
use super::paths::{self, ContainmentCheck, Project, ProjectPath, Root};
use super::plan::{Graph, Node, Selection, Targets};
use super::report::{Event, OutputHash, Reporter, Summary};
use super::snapshot;
use super::stage::{ExtraReads, StageInputs};
use super::state::State;

/// What a run does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Build what is stale.
    Build,
    /// Plan and explain; execute and write nothing.
    DryRun,
    /// For CI: report stale, missing and edited outputs; write nothing.
    Check,
}

impl Mode {
    fn name(self) -> &'static str {
        match self {
            Mode::Build => "build",
            Mode::DryRun => "dry-run",
            Mode::Check => "check",
        }
    }
}

#[derive(Debug, Clone)]
pub struct BuildOptions {
    pub targets: Targets,
    pub jobs: usize,
    pub heavy_jobs: usize,
    pub mode: Mode,
    pub contention: Contention,
    /// Make's jobserver (see [`super::jobs::inherited`]): every job beyond the first needs a token.
    pub jobserver: Option<jobserver::Client>,
}

/// Name of the marker that exists while a build may have files in flight.
const RUNNING_MARKER: &str = "running";
/// How often a long build saves its state, so a kill loses at most this much finished work.
const SNAPSHOT_EVERY: Duration = Duration::from_secs(1);

/// Runs a build (or a dry run, or a check) and returns its summary. Problems with the manifest or
/// the sources are errors (exit 2) raised before any work; a failing node is counted, not raised.
pub fn run(
    project: &Project,
    kinds: &[&'static dyn DynKind],
    options: &BuildOptions,
    reporter: &mut Reporter,
) -> Result<Summary> {
    let started = Instant::now();
    let on_wait = |pid: Option<u32>| {
        let who = pid.map_or_else(|| "another sprig run".to_owned(), |pid| format!("another sprig run (pid {pid})"));
        eprintln!("sprig: waiting for {who} to finish with build-out/ ...");
    };
    let _lock = match options.mode {
        Mode::Build => Some(lock::exclusive(&project.state_dir(), options.contention, on_wait)?),
        Mode::DryRun | Mode::Check => lock::shared(&project.state_dir(), options.contention, on_wait)?,
    };
    if options.mode == Mode::Build {
        fault::step("lock taken");
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(options.jobs.max(1))
        .thread_name(|index| format!("sprig-job-{index}"))
        .build()
        .context("cannot start the worker threads")?;
    let sources = ManifestSources::discover(project)?;
    let texts = sources.texts();
    let fast_key = fastpath::key(kinds, &texts, &options.targets);
    if let Some(hit) = fastpath::check(project, &fast_key, &pool) {
        let summary = Summary { up_to_date: hit.selected, unused: hit.unused.len(), ..Summary::default() };
        reporter.event(&Event::Plan { nodes: hit.nodes, selected: hit.selected, unused: &hit.unused });
        report_unused(reporter, options.mode, &hit.unused);
        reporter.event(&Event::Summary {
            summary: &summary,
            duration_ms: millis(started.elapsed()),
            mode: options.mode.name(),
        });
        return Ok(summary);
    }
    if options.mode == Mode::Build {
        fastpath::remove(&project.state_dir());
    }
    let graph_key = fastpath::graph_key(kinds, &texts);
    drop(texts);
    let graph = match snapshot::load(&project.state_dir(), &graph_key, kinds) {
        Some(graph) => graph,
        None => {
            let graph = Graph::load_from(sources, kinds)?;
            if options.mode == Mode::Build {
                snapshot::save(&project.state_dir(), &graph_key, &graph)?;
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
    if options.mode == Mode::Build {
        sweep_if_interrupted(project, reporter)?;
    }
    let mut session = Session::new(project, &graph, &selection, state, cache, options, &pool)?;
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
    if options.mode == Mode::Build {
        session.finish()?;
        if session.summary.failed == 0 && session.summary.skipped == 0 {
            session.write_fast_path(&fast_key, &unused)?;
        }
    }
    let summary = session.summary.clone();
    // The process ends right after: freeing tens of thousands of small allocations one by one
    // would cost more than the whole no-op decision.
    std::mem::forget(session);
    std::mem::forget(graph);
    reporter.event(&Event::Summary {
        summary: &summary,
        duration_ms: millis(started.elapsed()),
        mode: options.mode.name(),
    });
    Ok(summary)
}

fn report_unused(reporter: &Reporter, mode: Mode, unused: &[String]) {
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

fn millis(duration: Duration) -> f64 {
    (duration.as_secs_f64() * 1e6).round() / 1e3
}

/// Removes temporary files a killed build left in `build-out/` (only when the previous build did
/// not finish: its marker is still there). Safe because this run holds the exclusive lock.
fn sweep_if_interrupted(project: &Project, reporter: &Reporter) -> Result<()> {
    let marker = project.state_dir().join(RUNNING_MARKER);
    if !marker.exists() {
        return Ok(());
    }
    let mut removed = 0usize;
    sweep(&project.output_dir(), &mut removed)?;
    reporter.event(&Event::Note {
        message: &format!("the previous build was interrupted; removed {removed} temporary files it left"),
    });
    Ok(())
}

fn sweep(folder: &Path, removed: &mut usize) -> Result<()> {
    let Ok(entries) = std::fs::read_dir(folder) else { return Ok(()) };
    for entry in entries.flatten() {
        let file_type = entry.file_type()?;
        let name = entry.file_name();
        let name = name.to_string_lossy();
        if file_type.is_dir() {
            sweep(&entry.path(), removed)?;
        } else if is_temporary(&name) {
            std::fs::remove_file(entry.path()).with_context(|| format!("{}: cannot remove", entry.path().display()))?;
            *removed += 1;
        }
    }
    Ok(())
}

/// Names `fsio` gives its temporary files: `.NAME.RANDOM.tmp~`.
pub fn is_temporary(name: &str) -> bool {
    name.starts_with('.') && name.ends_with(".tmp~")
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Status {
    /// Outside the selection.
    Excluded,
    /// Waiting for this many dependencies.
    Waiting(usize),
    /// Decided stale, waiting for a job slot.
    Queued,
    Running,
    UpToDate,
    Built,
    Failed,
    /// Not run: something it needs failed (or, in a dry run, will run).
    Blocked,
    /// Dry run and check: would run.
    Pending,
}

/// Everything one run knows and changes.
struct Session<'a> {
    project: &'a Project,
    graph: &'a Graph,
    options: &'a BuildOptions,
    pool: &'a rayon::ThreadPool,
    state: State,
    cache: StatCache,
    files: HashMap<ProjectPath, FileState>,
    status: Vec<Status>,
    /// Per node, once decided or built: the hash of each output, in declared order.
    output_hashes: Vec<Option<Vec<Hash>>>,
    /// Per node: a dependency failed (or, in a dry run, is pending).
    blocked_by: Vec<Option<usize>>,
    selected: usize,
    summary: Summary,
    running_marker: bool,
}

/// What a job hands back.
struct Executed {
    read_hashes: Vec<Option<Hash>>,
    /// Files the stage read beyond its inputs: each with the signature it had before it was read.
    extra_inputs: Vec<(ProjectPath, Option<FileSig>, Hash)>,
    outputs: Vec<(FileSig, Hash)>,
    warnings: Vec<String>,
    duration: Duration,
}

enum Message {
    Finished(usize, Result<Executed>),
    Token(std::io::Result<jobserver::Acquired>),
}

impl<'a> Session<'a> {
    fn new(
        project: &'a Project,
        graph: &'a Graph,
        selection: &Selection,
        state: State,
        mut cache: StatCache,
        options: &'a BuildOptions,
        pool: &'a rayon::ThreadPool,
    ) -> Result<Self> {
        let count = graph.nodes.len();
        let mut status = vec![Status::Excluded; count];
        let mut selected = 0;
        for (index, node) in graph.nodes.iter().enumerate() {
            if selection.included[index] {
                status[index] = Status::Waiting(node.deps.len());
                selected += 1;
            }
        }

        // Every file the selection may look at: sources, outputs, discovered dependencies.
        let mut wanted: Vec<ProjectPath> = Vec::new();
        let mut seen_paths: HashSet<&ProjectPath> = HashSet::new();
        let mut extra: Vec<ProjectPath> = Vec::new();
        for (index, node) in graph.nodes.iter().enumerate() {
            if !selection.included[index] {
                continue;
            }
            for input in node.inputs.iter().filter(|input| input.producer.is_none()) {
                if seen_paths.insert(&input.path) {
                    wanted.push(input.path.clone());
                }
            }
            for output in &node.outputs {
                if seen_paths.insert(output) {
                    wanted.push(output.clone());
                }
            }
            if let Some(record) = state.get(&node.id) {
                extra.extend(record.extra_inputs.iter().filter_map(|(path, _)| ProjectPath::from_stored(path)));
            }
        }
        for path in extra {
            if !seen_paths.contains(&path) {
                wanted.push(path);
            }
        }
        drop(seen_paths);

        let mut containment = ContainmentCheck::new(project);
        let folder_problems: Vec<Option<String>> =
            wanted.iter().map(|path| containment.folder_of(path).err()).collect();
        let seen = SystemTime::now();
        let probed: Vec<(FileState, bool)> = pool.install(|| {
            wanted
                .par_iter()
                .zip(folder_problems.par_iter())
                .map(|(path, problem)| match problem {
                    Some(problem) => (FileState::Unusable(problem.clone()), false),
                    None => files::probe(project, &containment, path, &cache),
                })
                .collect()
        });
        let mut files = HashMap::with_capacity(wanted.len());
        for (path, (file_state, hashed)) in wanted.into_iter().zip(probed) {
            match &file_state {
                FileState::Present { sig, hash } if hashed => cache.record(&path, *sig, *hash, seen, false),
                FileState::Missing | FileState::Unusable(_) => cache.forget(&path),
                FileState::Present { .. } => {}
            }
            files.insert(path, file_state);
        }

        // Sources must all be there, and output folders must not lead outside, before any work.
        let mut problems = Vec::new();
        for (index, node) in graph.nodes.iter().enumerate() {
            if !selection.included[index] {
                continue;
            }
            for input in node.inputs.iter().filter(|input| input.producer.is_none()) {
                let at = input.location.as_deref().unwrap_or(&node.location);
                match files.get(&input.path) {
                    Some(FileState::Present { .. }) => {}
                    Some(FileState::Unusable(problem)) => {
                        problems.push(format!("{at}: {} needs {}: {problem}", node.id, input.path))
                    }
                    _ => problems.push(format!("{at}: {} needs {}, which does not exist", node.id, input.path)),
                }
            }
            for output in &node.outputs {
                if let Err(problem) = containment.folder_of(output) {
                    problems.push(format!("{}: {} cannot write {output}: {problem}", node.location, node.id));
                }
            }
        }
        if !problems.is_empty() {
            problems.sort();
            problems.dedup();
            return Err(crate::error::input_error(problems.join("\n")));
        }

        Ok(Self {
            project,
            graph,
            options,
            pool,
            state,
            cache,
            files,
            status,
            output_hashes: vec![None; count],
            blocked_by: vec![None; count],
            selected,
            summary: Summary::default(),
            running_marker: false,
        })
    }

    /// The hash each input has now: a source's from disk, another node's output from that node.
    fn input_hashes(&self, node: &Node) -> Option<Vec<Hash>> {
        node.inputs
            .iter()
            .map(|input| match input.producer {
                Some(producer) => {
                    let position = self.graph.nodes[producer].outputs.iter().position(|path| *path == input.path)?;
                    self.output_hashes[producer].as_ref().map(|hashes| hashes[position])
                }
                None => self.files.get(&input.path).and_then(FileState::hash).copied(),
            })
            .collect()
    }

    /// Fresh (`None`) or why not. `hashes` are the inputs' hashes in declared order.
    fn staleness(&self, node: &Node, hashes: &[Hash]) -> Option<Reason> {
        let inputs: Vec<(&str, Hash)> =
            node.inputs.iter().zip(hashes).map(|(input, hash)| (input.path.as_str(), *hash)).collect();
        let outputs: Vec<&str> = node.outputs.iter().map(ProjectPath::as_str).collect();
        let parts = key_parts(node, &inputs, &outputs);
        let record = self.state.get(&node.id);
        key::key_change(&parts, record).or_else(|| {
            let record = record?;
            key::check_files(record, |path| self.files.get(path))
        })
    }

    fn recorded_output_hashes(&self, node: &Node) -> Option<Vec<Hash>> {
        let record = self.state.get(&node.id)?;
        node.outputs
            .iter()
            .map(|path| record.outputs.iter().find(|(recorded, _)| recorded == path.as_str()).map(|(_, hash)| *hash))
            .collect()
    }

    /// Dry run and check: decide every node in order, assuming a node that would run reproduces
    /// its recorded outputs (so what depends on it shows as "may run").
    fn plan_only(&mut self, reporter: &Reporter) {
        for &index in &self.graph.order {
            if self.status[index] == Status::Excluded {
                continue;
            }
            let node = &self.graph.nodes[index];
            let waits_for =
                node.deps.iter().copied().find(|&dep| matches!(self.status[dep], Status::Pending | Status::Blocked));
            let hashes = self.input_hashes(node);
            let reason = hashes.as_ref().map(|hashes| self.staleness(node, hashes));
            match (reason, waits_for) {
                (Some(None), None) => {
                    self.status[index] = Status::UpToDate;
                    self.output_hashes[index] = self.recorded_output_hashes(node);
                    self.summary.up_to_date += 1;
                }
                (Some(None), Some(dep)) | (None, Some(dep)) => {
                    let reason = format!("{} would run first", self.graph.nodes[dep].id);
                    self.status[index] = Status::Blocked;
                    self.output_hashes[index] = self.recorded_output_hashes(node);
                    self.summary.maybe += 1;
                    match self.options.mode {
                        Mode::Check => {
                            reporter.event(&Event::Stale { node: &node.id, reason: &format!("behind: {reason}") })
                        }
                        _ => reporter.event(&Event::Planned { node: &node.id, reason: &reason, certain: false }),
                    }
                }
                (Some(Some(reason)), _) => {
                    self.status[index] = Status::Pending;
                    self.output_hashes[index] = self.recorded_output_hashes(node);
                    self.summary.pending += 1;
                    let reason = reason.to_string();
                    match self.options.mode {
                        Mode::Check => reporter.event(&Event::Stale { node: &node.id, reason: &reason }),
                        _ => reporter.event(&Event::Planned { node: &node.id, reason: &reason, certain: true }),
                    }
                }
                (None, None) => {
                    // An input without a hash and no pending producer: its producer never built.
                    self.status[index] = Status::Pending;
                    self.summary.pending += 1;
                    let reason = "an input has never been built";
                    match self.options.mode {
                        Mode::Check => reporter.event(&Event::Stale { node: &node.id, reason }),
                        _ => reporter.event(&Event::Planned { node: &node.id, reason, certain: true }),
                    }
                }
            }
        }
    }

    fn build(&mut self, reporter: &Reporter) -> Result<()> {
        let graph = self.graph;
        let project = self.project;
        let pool = self.pool;
        let jobs = self.options.jobs.max(1);
        let heavy_jobs = self.options.heavy_jobs.max(1);
        let (sender, receiver) = mpsc::channel::<Message>();
        let helper = match self.options.jobserver.clone() {
            Some(client) => {
                let sender = sender.clone();
                Some(
                    client
                        .into_helper_thread(move |token| drop(sender.send(Message::Token(token))))
                        .context("cannot talk to make's jobserver")?,
                )
            }
            None => None,
        };
        let mut ready: VecDeque<usize> =
            graph.order.iter().copied().filter(|&index| self.status[index] == Status::Waiting(0)).collect();
        let mut queued: VecDeque<usize> = VecDeque::new();
        let mut running = 0usize;
        let mut heavy_running = 0usize;
        let mut tokens: Vec<jobserver::Acquired> = Vec::new();
        let mut tokens_requested = 0usize;
        let mut last_snapshot = Instant::now();
        let mut failure: Option<anyhow::Error> = None;

        pool.in_place_scope(|scope| {
            loop {
                while let Some(index) = ready.pop_front() {
                    self.decide(index, reporter, &mut ready, &mut queued);
                }
                // Start what fits: -j, the heavy pool, and a jobserver token per extra job.
                while running < jobs && failure.is_none() {
                    let Some(position) =
                        queued.iter().position(|&index| !graph.nodes[index].stage.heavy || heavy_running < heavy_jobs)
                    else {
                        break;
                    };
                    if let Some(helper) = &helper
                        && running > tokens.len()
                    {
                        if tokens_requested == 0 {
                            helper.request_token();
                            tokens_requested += 1;
                        }
                        break;
                    }
                    let Some(index) = queued.remove(position) else { break };
                    if !self.running_marker
                        && let Err(error) = self.mark_running()
                    {
                        failure = Some(error);
                        break;
                    }
                    let node = &graph.nodes[index];
                    self.status[index] = Status::Running;
                    running += 1;
                    if node.stage.heavy {
                        heavy_running += 1;
                    }
                    reporter.event(&Event::Started { node: &node.id });
                    let sender = sender.clone();
                    scope.spawn(move |_| {
                        let result = execute(project, node, WriteMode::Always);
                        drop(sender.send(Message::Finished(index, result)));
                    });
                }
                if running == 0 && ready.is_empty() && (queued.is_empty() || failure.is_some()) {
                    break;
                }
                let Ok(message) = receiver.recv() else { break };
                match message {
                    Message::Token(token) => {
                        tokens_requested = tokens_requested.saturating_sub(1);
                        match token {
                            // Keep it only while there is something to start with it.
                            Ok(token) if !queued.is_empty() => tokens.push(token),
                            Ok(_) => {}
                            Err(error) => failure = Some(anyhow!("make's jobserver failed: {error}")),
                        }
                    }
                    Message::Finished(index, result) => {
                        running -= 1;
                        if graph.nodes[index].stage.heavy {
                            heavy_running -= 1;
                        }
                        // Give back tokens beyond what the jobs still running hold, once nothing waits.
                        if queued.is_empty() {
                            tokens.truncate(running.saturating_sub(1));
                        }
                        self.complete(index, result, reporter, &mut ready);
                        if last_snapshot.elapsed() >= SNAPSHOT_EVERY {
                            if let Err(error) = self.save() {
                                failure = Some(error);
                            }
                            last_snapshot = Instant::now();
                        }
                    }
                }
            }
        });
        drop(tokens);
        drop(helper);
        match failure {
            Some(error) => Err(error),
            None => Ok(()),
        }
    }

    /// Decides a node whose dependencies are all done.
    fn decide(&mut self, index: usize, reporter: &Reporter, ready: &mut VecDeque<usize>, queued: &mut VecDeque<usize>) {
        let node = &self.graph.nodes[index];
        if let Some(dep) = self.blocked_by[index] {
            self.status[index] = Status::Blocked;
            self.summary.skipped += 1;
            let because = format!("{} failed", self.graph.nodes[dep].id);
            reporter.event(&Event::Skipped { node: &node.id, because: &because });
            reporter.advance(&node.id);
            self.release_dependents(index, Some(self.blocked_by[index].unwrap_or(index)), ready);
            return;
        }
        let reason = match self.input_hashes(node) {
            Some(hashes) => self.staleness(node, &hashes),
            None => Some(Reason::OutputUnusable("an input has no hash".into())),
        };
        match reason {
            None => {
                self.status[index] = Status::UpToDate;
                self.output_hashes[index] = self.recorded_output_hashes(node);
                self.summary.up_to_date += 1;
                reporter.advance(&node.id);
                self.release_dependents(index, None, ready);
            }
            Some(reason) => {
                self.status[index] = Status::Queued;
                reporter.event(&Event::Planned { node: &node.id, reason: &reason.to_string(), certain: true });
                queued.push_back(index);
            }
        }
    }

    fn release_dependents(&mut self, index: usize, failed: Option<usize>, ready: &mut VecDeque<usize>) {
        for &dependent in &self.graph.nodes[index].dependents {
            if let Status::Waiting(count) = self.status[dependent] {
                if let Some(failed) = failed {
                    self.blocked_by[dependent].get_or_insert(failed);
                }
                self.status[dependent] = Status::Waiting(count - 1);
                if count == 1 {
                    ready.push_back(dependent);
                }
            }
        }
    }

    fn complete(&mut self, index: usize, result: Result<Executed>, reporter: &Reporter, ready: &mut VecDeque<usize>) {
        let node = &self.graph.nodes[index];
        match result {
            Ok(executed) => {
                let mut hashes = Vec::with_capacity(node.inputs.len());
                for (input, read) in node.inputs.iter().zip(&executed.read_hashes) {
                    let hash = match (read, input.producer) {
                        (Some(hash), _) => Some(*hash),
                        (None, Some(producer)) => {
                            let position =
                                self.graph.nodes[producer].outputs.iter().position(|path| *path == input.path);
                            position.and_then(|position| {
                                self.output_hashes[producer].as_ref().map(|hashes| hashes[position])
                            })
                        }
                        (None, None) => self.files.get(&input.path).and_then(FileState::hash).copied(),
                    };
                    hashes.push(hash.unwrap_or([0; 32]));
                }
                let inputs: Vec<(&str, Hash)> =
                    node.inputs.iter().zip(&hashes).map(|(input, hash)| (input.path.as_str(), *hash)).collect();
                let output_paths: Vec<&str> = node.outputs.iter().map(ProjectPath::as_str).collect();
                let now = SystemTime::now();
                let mut outputs = Vec::with_capacity(node.outputs.len());
                for (path, (sig, hash)) in node.outputs.iter().zip(&executed.outputs) {
                    outputs.push((path.as_str().to_owned(), *hash));
                    // Trusted at once: sprig wrote these bytes itself a moment ago.
                    self.cache.record(path, *sig, *hash, now, true);
                    self.files.insert(path.clone(), FileState::Present { sig: *sig, hash: *hash });
                }
                // Discovered dependencies join the files this run looked at, so that the fast path
                // a build leaves checks them too (a change to one must not pass for a no-op).
                let mut extra_inputs = Vec::with_capacity(executed.extra_inputs.len());
                for (path, sig, hash) in executed.extra_inputs {
                    extra_inputs.push((path.as_str().to_owned(), hash));
                    let seen = match (sig, self.files.get(&path)) {
                        (Some(sig), None) => {
                            self.cache.record(&path, sig, hash, now, false);
                            FileState::Present { sig, hash }
                        }
                        (Some(sig), Some(FileState::Present { sig: earlier, hash: known }))
                            if *earlier == sig && *known == hash =>
                        {
                            continue;
                        }
                        // Read while it changed, or other bytes than this run saw before: no
                        // signature of it may vouch for the next run.
                        _ => FileState::Unusable(format!("{path} changed while the build ran")),
                    };
                    self.files.insert(path, seen);
                }
                let record = key_parts(node, &inputs, &output_paths).record(extra_inputs, outputs);
                self.state.insert(&node.id, record);
                self.output_hashes[index] = Some(executed.outputs.iter().map(|(_, hash)| *hash).collect());
                self.status[index] = Status::Built;
                self.summary.built += 1;
                self.summary.built_nodes.push(node.id.clone());
                let outputs = node
                    .outputs
                    .iter()
                    .zip(&executed.outputs)
                    .map(|(path, (_, hash))| OutputHash {
                        path: path.as_str().to_owned(),
                        hash: files::hash_text(hash),
                    })
                    .collect();
                reporter.event(&Event::Finished {
                    node: &node.id,
                    duration_ms: millis(executed.duration),
                    outputs,
                    warnings: &executed.warnings,
                });
                reporter.advance(&node.id);
                self.release_dependents(index, None, ready);
            }
            Err(error) => {
                self.status[index] = Status::Failed;
                self.summary.failed += 1;
                let message = format!("{error:#}");
                reporter.event(&Event::Failed {
                    node: &node.id,
                    stage: node.stage.name,
                    asset: &node.location,
                    error: &message,
                });
                reporter.advance(&node.id);
                self.release_dependents(index, Some(index), ready);
            }
        }
    }

    fn mark_running(&mut self) -> Result<()> {
        std::fs::create_dir_all(self.project.state_dir())?;
        crate::fsio::write_atomic(
            &self.project.state_dir().join(RUNNING_MARKER),
            format!("{}\n", std::process::id()).as_bytes(),
        )?;
        fault::step("running marker written");
        self.running_marker = true;
        Ok(())
    }

    fn save(&mut self) -> Result<()> {
        if self.state.is_changed() {
            self.state.save(self.project)?;
        }
        if self.cache.is_changed() {
            self.cache.save(self.project)?;
        }
        Ok(())
    }

    /// After the last node: forget what no node refers to any more, write `build-out/manifest.json`,
    /// save, and drop the marker.
    fn finish(&mut self) -> Result<()> {
        let graph = self.graph;
        let manifest_path = ProjectPath::new(Root::Output, paths::BUILD_MANIFEST);
        // Forgetting nodes and files the graph no longer has only matters once there are more of
        // them than the graph holds; checking the counts first keeps the common case cheap.
        if self.state.len() > graph.nodes.len() {
            let ids: HashSet<&str> = graph.nodes.iter().map(|node| node.id.as_str()).collect();
            self.state.retain(|id| ids.contains(id));
        }
        let file_count: usize = graph.nodes.iter().map(|node| node.inputs.len() + node.outputs.len()).sum();
        if self.cache.len() > file_count + 1 {
            let mut known: HashSet<&str> = HashSet::new();
            for node in &graph.nodes {
                known.extend(node.inputs.iter().map(|input| input.path.as_str()));
                known.extend(node.outputs.iter().map(ProjectPath::as_str));
            }
            let extra: Vec<String> = self
                .state
                .records()
                .flat_map(|(_, record)| record.extra_inputs.iter().map(|(path, _)| path.clone()))
                .collect();
            known.extend(extra.iter().map(String::as_str));
            known.insert(manifest_path.as_str());
            self.cache.retain(|path| known.contains(path.as_str()));
        }

        let needs_manifest = self.state.is_changed() || !self.manifest_is_current(&manifest_path);
        if needs_manifest && (self.project.output_dir().exists() || self.state.records().next().is_some()) {
            let bytes = outputs::build_manifest(graph, &self.state)?;
            let on_disk = self.project.path(&manifest_path);
            if std::fs::read(&on_disk).ok().as_deref() != Some(bytes.as_slice()) {
                std::fs::create_dir_all(self.project.output_dir())?;
                crate::fsio::write_atomic(&on_disk, &bytes)?;
                fault::step("build manifest written");
            }
            if let Ok(metadata) = std::fs::metadata(&on_disk) {
                self.cache.record(
                    &manifest_path,
                    FileSig::of(&metadata),
                    files::hash_bytes(&bytes),
                    SystemTime::now(),
                    true,
                );
            }
        }
        self.save()?;
        if self.running_marker {
            std::fs::remove_file(self.project.state_dir().join(RUNNING_MARKER))
                .context("cannot remove the running marker")?;
            self.running_marker = false;
        }
        Ok(())
    }

    /// Writes the fast path when every file the build looked at is present and none is a source
    /// changed so recently that its signature could hide a second change.
    fn write_fast_path(&self, key: &Hash, unused: &[String]) -> Result<()> {
        let now = SystemTime::now();
        let manifest_path = ProjectPath::new(Root::Output, paths::BUILD_MANIFEST);
        let manifest_sig =
            std::fs::symlink_metadata(self.project.path(&manifest_path)).ok().map(|metadata| FileSig::of(&metadata));
        let mut files: Vec<(&str, FileSig)> = Vec::with_capacity(self.files.len() + 1);
        for (path, state) in &self.files {
            match state {
                FileState::Present { sig, .. } if path.root() == Root::Output || !sig.is_racy(now) => {
                    files.push((path.as_str(), *sig))
                }
                _ => return Ok(()),
            }
        }
        let Some(manifest_sig) = manifest_sig else { return Ok(()) };
        files.push((manifest_path.as_str(), manifest_sig));
        fastpath::write(self.project, key, &files, (self.graph.nodes.len(), self.selected), unused)
    }

    fn manifest_is_current(&self, path: &ProjectPath) -> bool {
        let Ok(metadata) = std::fs::symlink_metadata(self.project.path(path)) else { return false };
        metadata.is_file() && self.cache.get(path).is_some_and(|(sig, _)| *sig == FileSig::of(&metadata))
    }
}

fn key_parts<'k>(node: &'k Node, inputs: &'k [(&'k str, Hash)], outputs: &'k [&'k str]) -> KeyParts<'k> {
    KeyParts {
        stage: node.stage.name,
        format_version: node.stage.format_version,
        platform: key::TARGET_PLATFORM,
        params_json: &node.params_json,
        inputs,
        outputs,
    }
}

/// How a job writes its outputs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WriteMode {
    Always,
    /// Leave a file whose bytes are already right untouched (its mtime too), as ninja's `restat`
    /// expects of the commands it runs.
    OnlyChanged,
}

/// Runs one node: read its inputs, run its stage, stage every output, then rename them all.
fn execute(project: &Project, node: &Node, write: WriteMode) -> Result<Executed> {
    let started = Instant::now();
    let mut contents: Vec<Option<Vec<u8>>> = Vec::with_capacity(node.inputs.len());
    for input in &node.inputs {
        contents.push(match input.use_ {
            InputUse::Read => {
                Some(std::fs::read(project.path(&input.path)).with_context(|| format!("{}: cannot read", input.path))?)
            }
            InputUse::KeyOnly => None,
        });
    }
    let read_hashes: Vec<Option<Hash>> = contents.iter().map(|bytes| bytes.as_deref().map(files::hash_bytes)).collect();
    let inputs = StageInputs::new(contents.iter().map(Option::as_deref).collect());
    let mut reads = SourceReads { project, folder: &node.folder, read: Vec::new() };
    let output = std::panic::catch_unwind(AssertUnwindSafe(|| node.stage.run(&node.params, &inputs, &mut reads)))
        .map_err(|panic| {
            let message = panic
                .downcast_ref::<&str>()
                .map(|s| (*s).to_owned())
                .or_else(|| panic.downcast_ref::<String>().cloned());
            anyhow!("stage {} panicked: {}", node.stage.name, message.unwrap_or_else(|| "(no message)".into()))
        })??;
    if output.files.len() != node.outputs.len() {
        return Err(anyhow!(
            "stage bug: {} returned {} files for {} declared outputs",
            node.stage.name,
            output.files.len(),
            node.outputs.len()
        ));
    }
    // Stage every file before renaming any, so a failure leaves the old outputs as they were.
    let mut staged = Vec::with_capacity(node.outputs.len());
    let mut hashes = Vec::with_capacity(node.outputs.len());
    for (path, bytes) in node.outputs.iter().zip(&output.files) {
        let hash = files::hash_bytes(bytes);
        hashes.push(hash);
        let on_disk = project.path(path);
        if write == WriteMode::OnlyChanged && files::hash_file(&on_disk).ok() == Some(hash) {
            staged.push(None);
            continue;
        }
        let mut one = StagedOutputs::new();
        one.stage(&on_disk, bytes)?;
        fault::step("output staged");
        staged.push(Some(one));
    }
    for one in staged.into_iter().flatten() {
        one.commit()?;
        fault::step("output renamed");
    }
    let mut outputs = Vec::with_capacity(node.outputs.len());
    for (path, hash) in node.outputs.iter().zip(hashes) {
        let metadata = std::fs::metadata(project.path(path)).with_context(|| format!("{path}: cannot read back"))?;
        outputs.push((FileSig::of(&metadata), hash));
    }
    Ok(Executed {
        read_hashes,
        extra_inputs: reads.read,
        outputs,
        warnings: output.warnings,
        duration: started.elapsed(),
    })
}

/// Extra source reads of a running stage: resolved like manifest paths, checked to stay inside
/// `assets-src/`, hashed and recorded.
struct SourceReads<'a> {
    project: &'a Project,
    folder: &'a str,
    read: Vec<(ProjectPath, Option<FileSig>, Hash)>,
}

impl ExtraReads for SourceReads<'_> {
    fn read_source(&mut self, written: &str) -> Result<Vec<u8>> {
        let relative = paths::normalise(self.folder, written).map_err(|error| anyhow!("{written:?}: {error}"))?;
        let path = ProjectPath::new(Root::Source, &relative);
        self.project.check_inside(&path).map_err(|problem| anyhow!(problem))?;
        let on_disk = self.project.path(&path);
        // The signature from before the read, and again after it: if they differ the file changed
        // while it was read, and no signature is trusted for it.
        let before = std::fs::metadata(&on_disk).with_context(|| format!("{path}: cannot read"))?;
        let bytes = std::fs::read(&on_disk).with_context(|| format!("{path}: cannot read"))?;
        let after = std::fs::metadata(&on_disk).with_context(|| format!("{path}: cannot read"))?;
        let sig = (FileSig::of(&before) == FileSig::of(&after)).then(|| FileSig::of(&before));
        if !self.read.iter().any(|(seen, _, _)| *seen == path) {
            self.read.push((path, sig, files::hash_bytes(&bytes)));
        }
        Ok(bytes)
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
    execute(project, node, WriteMode::OnlyChanged).with_context(|| format!("{} ({})", node.id, node.location))?;
    Ok(())
}
