//! Running stale nodes on the pool: at most `-j` at a time, at most `--heavy-jobs` of the
//! memory-heavy ones and only while their estimated memory fits the budget, a jobserver token for every job beyond the first; then recording what each
//! job did, and saving the state every second while jobs run (a wake-up of its own, not only when
//! a job finishes), so a kill loses at most a second of finished work.

use std::collections::VecDeque;
use std::sync::mpsc;
use std::time::{Duration, Instant, SystemTime};

use anyhow::{Context, Result, anyhow};

use super::node::Executed;
use super::remote_job::{Origin, RemoteRun};
use super::session::{Session, Status, key_files, key_parts};
use crate::graph::files::{self, FileState, Hash};
use crate::graph::jobs;
use crate::graph::paths::Project;
use crate::graph::plan::Node;
use crate::graph::report::{Event, OutputHash, Reporter, millis};

/// How often a long build saves its state, so a kill loses at most this much finished work.
const SNAPSHOT_EVERY: Duration = Duration::from_secs(1);

/// A heavy node's estimated peak memory, from the largest image among its inputs (its header's
/// pixel count); 0 when no input's header says, since such a node fails on reading it anyway.
fn heavy_estimate(project: &Project, node: &Node) -> u64 {
    const HEADER_BYTES: usize = 512;
    let pixels = node.inputs.iter().filter_map(|input| {
        let path = project.path(&input.path);
        let head = project.disk().read_at(&path, 0, HEADER_BYTES).ok()?;
        crate::image_io::header_pixels(&path, &head)
    });
    jobs::heavy_peak_bytes(pixels.max().unwrap_or(0))
}

/// What the main loop hears.
enum Message {
    Finished(usize, Result<Executed>, Origin),
    Token(std::io::Result<jobserver::Acquired>),
}

impl Session<'_> {
    /// Decides and runs every selected node.
    pub(super) fn build(&mut self, reporter: &Reporter) -> Result<()> {
        let graph = self.graph;
        let project = self.project;
        let pool = self.pool;
        let jobs = self.options.jobs.max(1);
        let heavy_jobs = self.options.heavy_jobs.max(1);
        let heavy_memory = self.options.heavy_memory;
        let mut heavy_estimates: Vec<Option<u64>> = vec![None; graph.nodes.len()];
        let mut heavy_reserved = 0u64;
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
        // Records completed since the last save.
        let mut unsaved = false;
        let mut failure: Option<anyhow::Error> = None;
        let remote = RemoteRun::new(self.options.remote.as_ref());
        let remote = &remote;

        pool.in_place_scope(|scope| {
            loop {
                while let Some(index) = ready.pop_front() {
                    self.decide(index, reporter, &mut ready, &mut queued);
                }
                // Start what fits: -j, the heavy pool, and a jobserver token per extra job.
                while running < jobs && failure.is_none() {
                    let Some(position) = queued.iter().position(|&index| {
                        !graph.nodes[index].stage.heavy
                            || jobs::heavy_fits(
                                heavy_running,
                                heavy_reserved,
                                *heavy_estimates[index]
                                    .get_or_insert_with(|| heavy_estimate(project, &graph.nodes[index])),
                                heavy_jobs,
                                heavy_memory,
                            )
                    }) else {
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
                        heavy_reserved = heavy_reserved.saturating_add(heavy_estimates[index].unwrap_or(0));
                    }
                    reporter.event(&Event::Started { node: &node.id });
                    let sender = sender.clone();
                    let key = if remote.wants_keys() { self.current_key(node) } else { None };
                    scope.spawn(move |_| {
                        let (result, origin) = remote.run(project, node, key);
                        drop(sender.send(Message::Finished(index, result, origin)));
                    });
                }
                if running == 0 && ready.is_empty() && (queued.is_empty() || failure.is_some()) {
                    break;
                }
                // While jobs run, records of finished ones are saved every second: a long node
                // must not hold back what the quick ones around it finished.
                let message = if unsaved && running > 0 {
                    match receiver.recv_timeout(SNAPSHOT_EVERY.saturating_sub(last_snapshot.elapsed())) {
                        Ok(message) => message,
                        Err(mpsc::RecvTimeoutError::Timeout) => {
                            if let Err(error) = self.save() {
                                failure.get_or_insert(error);
                            }
                            unsaved = false;
                            last_snapshot = Instant::now();
                            continue;
                        }
                        Err(mpsc::RecvTimeoutError::Disconnected) => break,
                    }
                } else {
                    let Ok(message) = receiver.recv() else { break };
                    message
                };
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
                    Message::Finished(index, result, origin) => {
                        if let Some(problem) = remote.take_problem() {
                            reporter.event(&Event::Note { message: &problem });
                        }
                        running -= 1;
                        if graph.nodes[index].stage.heavy {
                            heavy_running -= 1;
                            heavy_reserved = heavy_reserved.saturating_sub(heavy_estimates[index].unwrap_or(0));
                        }
                        // Give back tokens beyond what the jobs still running hold, once nothing waits.
                        if queued.is_empty() {
                            tokens.truncate(running.saturating_sub(1));
                        }
                        self.complete(index, result, origin, reporter, &mut ready);
                        unsaved = true;
                        if last_snapshot.elapsed() >= SNAPSHOT_EVERY {
                            if let Err(error) = self.save() {
                                failure.get_or_insert(error);
                            }
                            unsaved = false;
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

    /// Records what a job did: a built node enters the state (after its last rename), a failed one
    /// blocks its dependents.
    fn complete(
        &mut self,
        index: usize,
        result: Result<Executed>,
        origin: Origin,
        reporter: &Reporter,
        ready: &mut VecDeque<usize>,
    ) {
        let node = &self.graph.nodes[index];
        match result {
            Ok(executed) => {
                // The bytes the job read, or (for inputs it did not read) what the run knew.
                let hashes: Vec<Hash> = node
                    .inputs
                    .iter()
                    .zip(&executed.read_hashes)
                    .map(|(input, read)| read.or_else(|| self.input_hash(input)).unwrap_or([0; 32]))
                    .collect();
                let (inputs, output_paths) = key_files(node, &hashes);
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
                match origin {
                    Origin::Built => self.summary.built += 1,
                    Origin::Downloaded(_) => self.summary.downloaded += 1,
                }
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
                match origin {
                    Origin::Built => reporter.event(&Event::Finished {
                        node: &node.id,
                        duration_ms: millis(executed.duration),
                        outputs,
                        warnings: &executed.warnings,
                    }),
                    Origin::Downloaded(bytes) => reporter.event(&Event::Downloaded {
                        node: &node.id,
                        duration_ms: millis(executed.duration),
                        bytes,
                        outputs,
                        warnings: &executed.warnings,
                    }),
                }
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
}
