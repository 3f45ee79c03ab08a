//! Running stale nodes on the pool: at most `-j` at a time, at most `--heavy-jobs` of the
//! memory-heavy ones and only while their estimated memory fits the budget, a jobserver token for every job beyond the first; then recording what each
//! job did, and saving the state every second while jobs run (a wake-up of its own, not only when
//! a job finishes), so a kill loses at most a second of finished work. With a remote cache, a
//! stale node is first looked up on the remote's request threads (up to `--remote-jobs` in flight,
//! not counted in `-j`: they wait on the network); a miss joins the local queue.

use std::collections::VecDeque;
use std::sync::mpsc;
use std::time::{Duration, Instant, SystemTime};

use anyhow::{Context, Result, anyhow};

use super::node::{self, Executed, WriteMode};
use super::remote_job::{Answer, Ask, Origin, Prefetched, RemoteRun};
use super::session::{Session, Status, key_files, key_parts};
use crate::graph::files::{self, FileState, Hash};
use crate::graph::jobs;
use crate::graph::paths::Project;
use crate::graph::plan::{Graph, Node};
use crate::graph::remote::cost::Choice;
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
    Finished(usize, Result<Executed>),
    Token(std::io::Result<jobserver::Acquired>),
    /// A request thread's answer for a node.
    Remote(usize, Answer),
}

/// A node's lookup by its chain key ([`RemoteRun::prefetch`]).
enum Chain {
    /// Not asked for by its chain key (yet).
    Unasked,
    /// In flight; `awaited`: the node is decided stale and waits for the answer.
    InFlight { awaited: bool },
    /// Found, verified, not written: waits for the node's key.
    Found(Box<Prefetched>),
    /// Being written.
    Committing,
    /// Missed, not made for the node's key, or used.
    Done,
}

/// What a node's chain lookup leaves for the node once its own key is known.
enum ByChain {
    /// Still in flight: the node waits for it.
    InFlight,
    /// Found and made for the node's key: written without asking again.
    Found(Box<Prefetched>),
    /// Nothing: the node goes to the cost model and the cache as any other.
    No,
}

/// Closes the request threads' queue when dropped.
struct CloseOnDrop<'a, 'b>(&'a RemoteRun<'b>);

impl Drop for CloseOnDrop<'_, '_> {
    fn drop(&mut self) {
        self.0.close();
    }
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
        let chain_actions = if self.options.remote.is_some() { self.chain_actions() } else { Vec::new() };
        let remote = RemoteRun::new(self.options.remote.as_ref(), jobs, chain_actions);
        let remote = &remote;
        let mut chains: Vec<Chain> = graph.nodes.iter().map(|_| Chain::Unasked).collect();
        // Per node: its key once asked for (the upload needs it), whether the cache was asked or
        // passed over, whether its start was announced, and why it converts without asking.
        let mut asks: Vec<Option<Ask>> = vec![None; graph.nodes.len()];
        let mut asked = vec![false; graph.nodes.len()];
        let mut announced = vec![false; graph.nodes.len()];
        let mut reasons: Vec<Option<String>> = vec![None; graph.nodes.len()];
        // Per node converted here without being asked for: its inputs' size (the cost model learns
        // from it). Per node asked for: when, until its answer (how long answers take).
        let mut raced_bytes: Vec<Option<u64>> = vec![None; graph.nodes.len()];
        let mut asked_at: Vec<Option<Instant>> = vec![None; graph.nodes.len()];
        // Tasks on the request threads not answered yet (lookups and uploads).
        let mut remote_pending = 0usize;

        // Request threads start with the first lookup (a build with nothing to ask starts none).
        let mut threads_started = false;
        std::thread::scope(|threads| {
            let start_threads = || {
                for _ in 0..remote.threads() {
                    let sender = sender.clone();
                    threads.spawn(move || {
                        remote.work(project, &graph.nodes, |index, answer| {
                            drop(sender.send(Message::Remote(index, answer)));
                        });
                    });
                }
            };
            // Request threads stop when the loop is done, also if it unwinds.
            let _close = CloseOnDrop(remote);
            pool.in_place_scope(|scope| {
                loop {
                    while let Some(index) = ready.pop_front() {
                        self.decide(index, reporter, &mut ready, &mut queued);
                    }
                    // Ask the cache for queued nodes while lookups are below --remote-jobs; the nodes
                    // the cost model passes over stay queued to convert here. Nodes are decided
                    // only while fewer than 2 x -j wait here ahead of them: a later choice knows
                    // more of what a lookup costs with many in flight.
                    let remote_jobs = remote.threads();
                    let mut position = 0;
                    // Queued nodes not asked for yet (the cost model's end game needs how many).
                    let mut left = if remote.models_cost() { unasked(&queued, &asked) } else { 0 };
                    while remote.wants_keys()
                        && failure.is_none()
                        && remote_pending < remote_jobs
                        && position < queued.len().min(2 * jobs)
                    {
                        let index = queued[position];
                        if asked[index] {
                            position += 1;
                            continue;
                        }
                        asked[index] = true;
                        left = left.saturating_sub(1);
                        let node = &graph.nodes[index];
                        // The cost model needs only the inputs' size: the key is hashed only for
                        // the nodes the cache is asked for.
                        let by_chain_possible = !matches!(chains[index], Chain::Unasked | Chain::Done);
                        let choose = |input_bytes: u64| remote.choose(node, input_bytes, left + 1);
                        if !by_chain_possible {
                            let input_bytes = self.input_bytes(node);
                            let choice = choose(input_bytes);
                            if choice != Choice::Ask {
                                reasons[index] = choice.reason();
                                raced_bytes[index] = Some(input_bytes);
                                position += 1;
                                continue;
                            }
                        }
                        let Some(ask) = self.current_key(node) else {
                            position += 1;
                            continue;
                        };
                        asks[index] = Some(ask);
                        // A node looked up by its chain key is paid for already: written if the
                        // entry was made for its key, else asked for by that key as any other.
                        let by_chain = match std::mem::replace(&mut chains[index], Chain::Done) {
                            Chain::InFlight { .. } => ByChain::InFlight,
                            Chain::Found(found) if found.made_for(ask.key()) => ByChain::Found(found),
                            _ => ByChain::No,
                        };
                        // A chain entry made for another key: the node is one like any other.
                        if by_chain_possible && matches!(by_chain, ByChain::No) {
                            let choice = choose(ask.input_bytes());
                            if choice != Choice::Ask {
                                reasons[index] = choice.reason();
                                position += 1;
                                continue;
                            }
                        }
                        if !self.running_marker
                            && let Err(error) = self.mark_running()
                        {
                            failure = Some(error);
                            break;
                        }
                        queued.remove(position);
                        self.status[index] = Status::Running;
                        announced[index] = true;
                        reporter.event(&Event::Started { node: &node.id });
                        if !threads_started {
                            threads_started = true;
                            start_threads();
                        }
                        match by_chain {
                            ByChain::InFlight => chains[index] = Chain::InFlight { awaited: true },
                            ByChain::Found(found) => {
                                chains[index] = Chain::Committing;
                                remote.commit(index, found);
                                remote_pending += 1;
                            }
                            ByChain::No => {
                                remote.look_up(index, &ask);
                                asked_at[index] = Some(Instant::now());
                                remote_pending += 1;
                                remote_pending +=
                                    prefetch_below(index, graph, &self.status, &mut chains, &mut asked_at, remote);
                            }
                        }
                    }
                    // Start what fits: -j, the heavy pool, and a jobserver token per extra job. While
                    // the cache is on, a node starts here once the cache was asked or passed over,
                    // or, when nothing else can start, a node from the back of the queue that this
                    // job would be done with before the cache could answer for it.
                    let remote_on = remote.wants_keys();
                    while running < jobs && failure.is_none() {
                        let fits = |index: usize, estimates: &mut [Option<u64>]| {
                            let node = &graph.nodes[index];
                            !node.stage.heavy
                                || jobs::heavy_fits(
                                    heavy_running,
                                    heavy_reserved,
                                    *estimates[index].get_or_insert_with(|| heavy_estimate(project, node)),
                                    heavy_jobs,
                                    heavy_memory,
                                )
                        };
                        let found = queued
                            .iter()
                            .position(|&index| (asked[index] || !remote_on) && fits(index, &mut heavy_estimates));
                        let position = match found {
                            Some(position) => position,
                            None if remote_on && remote.models_cost() => {
                                let Some((position, ahead)) =
                                    last_unasked(&queued, &asked, &chains, |index| fits(index, &mut heavy_estimates))
                                else {
                                    break;
                                };
                                let index = queued[position];
                                let input_bytes = self.input_bytes(&graph.nodes[index]);
                                let node = &graph.nodes[index];
                                let Some(choice) = remote.race(node, input_bytes, ahead, remote_pending, running)
                                else {
                                    break;
                                };
                                asked[index] = true;
                                reasons[index] = choice.reason();
                                raced_bytes[index] = Some(input_bytes);
                                position
                            }
                            None => break,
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
                        if !announced[index] {
                            announced[index] = true;
                            reporter.event(&Event::Started { node: &node.id });
                        }
                        let sender = sender.clone();
                        scope.spawn(move |_| {
                            let result = node::execute(project, node, WriteMode::Always);
                            drop(sender.send(Message::Finished(index, result)));
                        });
                    }
                    if running == 0
                        && remote_pending == 0
                        && ready.is_empty()
                        && (queued.is_empty() || failure.is_some())
                    {
                        break;
                    }
                    // While jobs run, records of finished ones are saved every second: a long node
                    // must not hold back what the quick ones around it finished.
                    let message = if unsaved && (running > 0 || remote_pending > 0) {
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
                    if let Some(problem) = remote.take_problem() {
                        reporter.event(&Event::Note { message: &problem });
                    }
                    let finished = match message {
                        Message::Token(token) => {
                            tokens_requested = tokens_requested.saturating_sub(1);
                            match token {
                                // Keep it only while there is something to start with it.
                                Ok(token) if !queued.is_empty() => tokens.push(token),
                                Ok(_) => {}
                                Err(error) => failure = Some(anyhow!("make's jobserver failed: {error}")),
                            }
                            None
                        }
                        Message::Remote(index, answer) => {
                            remote_pending -= 1;
                            let committed = matches!(chains[index], Chain::Committing);
                            // A lookup's, not an upload's or a commit's.
                            let waited = asked_at[index].take().filter(|_| !matches!(answer, Answer::Uploaded));
                            remote.answered(
                                &graph.nodes[index],
                                asks[index].as_ref(),
                                &answer,
                                committed,
                                waited.map(|asked| asked.elapsed()),
                            );
                            if committed {
                                chains[index] = Chain::Done;
                            }
                            match answer {
                                Answer::Hit(executed, bytes, _) => {
                                    Some((index, Ok(executed), Origin::Downloaded(bytes)))
                                }
                                Answer::Prefetched(found) => {
                                    let awaited = matches!(chains[index], Chain::InFlight { awaited: true });
                                    chains[index] = Chain::Done;
                                    match (found, asks[index].as_ref()) {
                                        (Some(found), Some(ask)) if awaited && found.made_for(ask.key()) => {
                                            chains[index] = Chain::Committing;
                                            remote.commit(index, found);
                                            remote_pending += 1;
                                        }
                                        (Some(found), _) if !awaited => chains[index] = Chain::Found(found),
                                        _ if awaited => {
                                            // Asked for by its own key next, as any node.
                                            self.status[index] = Status::Queued;
                                            asked[index] = false;
                                            queued.push_front(index);
                                        }
                                        _ => {}
                                    }
                                    None
                                }
                                Answer::Miss => {
                                    // To the front: it was ready before the nodes queued behind it.
                                    self.status[index] = Status::Queued;
                                    queued.push_front(index);
                                    None
                                }
                                Answer::Uploaded => None,
                            }
                        }
                        Message::Finished(index, result) => {
                            running -= 1;
                            if graph.nodes[index].stage.heavy {
                                heavy_running -= 1;
                                heavy_reserved = heavy_reserved.saturating_sub(heavy_estimates[index].unwrap_or(0));
                            }
                            // Give back tokens beyond what the jobs still running hold, once nothing waits.
                            if queued.is_empty() {
                                tokens.truncate(running.saturating_sub(1));
                            }
                            if let Ok(executed) = &result
                                && remote.converted(
                                    index,
                                    &graph.nodes[index],
                                    asks[index].as_ref(),
                                    raced_bytes[index],
                                    executed,
                                )
                            {
                                remote_pending += 1;
                            }
                            Some((index, result, Origin::Built))
                        }
                    };
                    if let Some((index, result, origin)) = finished {
                        self.complete(index, result, origin, reasons[index].take(), reporter, &mut ready);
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
            });
        });
        if let Some(problem) = remote.take_problem() {
            reporter.event(&Event::Note { message: &problem });
        }
        self.summary.peak_remote_requests = remote.peak_requests();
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
        converted_locally: Option<String>,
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
                        converted_locally: converted_locally.as_deref(),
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

/// Once node `index` is asked for, every node below it still waiting for its inputs is looked up
/// by its chain key at once, so that a chain costs one round trip rather than one per level;
/// returns how many lookups that queued.
fn prefetch_below(
    index: usize,
    graph: &Graph,
    status: &[Status],
    chains: &mut [Chain],
    asked_at: &mut [Option<Instant>],
    remote: &RemoteRun<'_>,
) -> usize {
    let mut queued = 0;
    let mut below: Vec<usize> = graph.nodes[index].dependents.clone();
    while let Some(node) = below.pop() {
        if !matches!(status[node], Status::Waiting(_)) || !matches!(chains[node], Chain::Unasked) {
            continue;
        }
        chains[node] = if remote.prefetch(node) {
            asked_at[node] = Some(Instant::now());
            queued += 1;
            Chain::InFlight { awaited: false }
        } else {
            Chain::Done
        };
        below.extend_from_slice(&graph.nodes[node].dependents);
    }
    queued
}

/// How many queued nodes the cache was neither asked for nor passed over for.
fn unasked(queued: &VecDeque<usize>, asked: &[bool]) -> usize {
    queued.iter().filter(|&&index| !asked[index]).count()
}

/// The last queued node the cache was not asked for, that no chain lookup is finding, and that
/// `fits` a job now: its place in the queue, and how many such nodes are ahead of it.
fn last_unasked(
    queued: &VecDeque<usize>,
    asked: &[bool],
    chains: &[Chain],
    mut fits: impl FnMut(usize) -> bool,
) -> Option<(usize, usize)> {
    let mut ahead = unasked(queued, asked);
    for (position, &index) in queued.iter().enumerate().rev() {
        if asked[index] {
            continue;
        }
        ahead -= 1;
        if matches!(chains[index], Chain::Unasked | Chain::Done) && fits(index) {
            return Some((position, ahead));
        }
    }
    None
}
