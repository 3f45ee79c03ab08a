//! The remote cache in a build (docs/remote-cache.md): once the local state says a node must run,
//! its entry is looked up on one of [`Remote::jobs`] request threads, beside the `-j` local jobs;
//! a hit is verified and written through the same staged renames as a local build, a miss goes
//! back to the local queue and, with `--remote-upload`, its outputs are uploaded on a request
//! thread after it converts. Any problem with the server is reported once, turns the remote off
//! for the rest of the build (requests waiting behind it fail at once, see [`Gate`]), and the node
//! converts locally: the cache can make a build faster, never fail it. A read-only build converts
//! without asking the nodes its cost model predicts cheaper than a download ([`remote::cost`]).
//!
//! Chains: a node whose inputs another node makes cannot know its key before those are built, so
//! asking for it then would cost a round trip per level. Instead, once a node is asked for, every
//! node below it is looked up at once by its chain key ([`KeyParts::chain_key`], from sources
//! alone), kept in memory verified but unwritten ([`Prefetched`]), and written only once its real
//! key is known and equals the key the entry was made for; else it is asked for by its real key as
//! before.
//!
//! [`KeyParts::chain_key`]: crate::graph::key::KeyParts::chain_key

use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

use anyhow::Result;

use super::node::Executed;
use super::session::{Session, key_files, key_parts};
use crate::graph::disk::FileSig;
use crate::graph::files::{self, FileState, Hash};
use crate::graph::paths::{Project, ProjectPath, Root};
use crate::graph::plan::Node;
use crate::graph::remote::cost::{Backlog, Choice, CostModel};
use crate::graph::remote::{self, BlobStore, Gate, Lookup, NodeMeta, Remote, StoreError, Uploads};

/// Where a job's outputs came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Origin {
    Built,
    /// Downloaded from the remote cache: this many bytes.
    Downloaded(u64),
}

/// What a job needs to ask the cache for its node: the node's key, and its inputs' size (the cost
/// model's measure of the work).
#[derive(Debug, Clone, Copy)]
pub(super) struct Ask {
    key: Hash,
    input_bytes: u64,
}

impl Ask {
    pub(super) fn key(&self) -> &Hash {
        &self.key
    }

    pub(super) fn input_bytes(&self) -> u64 {
        self.input_bytes
    }
}

/// Bytes of prefetched outputs a build keeps in memory at once, waiting for their inputs; a chain
/// entry beyond it is not kept (its node is asked for by its real key once its inputs are done).
pub const PREFETCH_BUDGET: u64 = 256 << 20;

/// A chain entry found before its node's inputs were built: verified against its digests, held
/// in memory, not written.
pub(super) struct Prefetched {
    files: Vec<Vec<u8>>,
    meta: NodeMeta,
    conversion: Option<Duration>,
    /// How long finding it took (part of the node's download time).
    took: Duration,
    _share: Share,
}

impl Prefetched {
    /// Whether the entry was made for this node key: only then may it be written.
    pub(super) fn made_for(&self, key: &Hash) -> bool {
        self.meta.key.as_deref() == Some(files::hash_text(key).as_str())
    }
}

/// A share of [`PREFETCH_BUDGET`], given back when dropped.
struct Share {
    held: Arc<AtomicU64>,
    bytes: u64,
}

impl Share {
    /// `None` when `bytes` more would pass the budget.
    fn reserve(held: &Arc<AtomicU64>, bytes: u64) -> Option<Self> {
        let before = held.fetch_add(bytes, Ordering::SeqCst);
        let share = Self { held: Arc::clone(held), bytes };
        (before + bytes <= PREFETCH_BUDGET).then_some(share)
    }
}

impl Drop for Share {
    fn drop(&mut self) {
        self.held.fetch_sub(self.bytes, Ordering::SeqCst);
    }
}

/// Work for a request thread.
enum Task {
    /// Look node `index` up by its key and, on a hit, write its outputs.
    Lookup { index: usize, action: String, key: Hash },
    /// Look node `index` up by its chain key before its inputs are built, and keep what it finds.
    Prefetch { index: usize, action: String },
    /// Write what was prefetched for node `index`, its key now known to match.
    Commit { index: usize, found: Box<Prefetched> },
    /// Upload what node `index` converted (its outputs' hashes as written, and its metadata).
    Upload {
        index: usize,
        action: String,
        chain_action: Option<String>,
        hashes: Vec<Hash>,
        meta: NodeMeta,
        took: Duration,
    },
}

/// What a request thread hands back for a node.
pub(super) enum Answer {
    /// Written and verified: the bytes downloaded, and how long converting took where the entry
    /// was made, if it says.
    Hit(Executed, u64, Option<Duration>),
    /// No entry (or the remote is off): convert locally.
    Miss,
    Uploaded,
    /// A prefetch's answer: the chain entry, verified, if there is one that names its key.
    Prefetched(Option<Box<Prefetched>>),
}

#[derive(Default)]
struct Tasks {
    queue: VecDeque<Task>,
    closed: bool,
}

/// When the build had lookups overlapping (for the cost of a lookup with many in flight). Only time
/// with two or more tasks in flight counts, and only the lookups answered in it: a probe asked
/// alone costs its whole latency, which says nothing of what many overlapping cost.
#[derive(Default)]
struct Busy {
    in_flight: usize,
    last: Option<Instant>,
    overlapped: Duration,
    lookups: u64,
}

impl Busy {
    /// The count of tasks in flight changes now; returns whether the time since the last change
    /// had others overlapping.
    fn change(&mut self, now: Instant) -> bool {
        let overlapping = self.in_flight >= 2;
        if overlapping && let Some(last) = self.last {
            self.overlapped += now - last;
        }
        self.last = Some(now);
        overlapping
    }
}

/// The remote cache for one build: off after its first problem, which is kept to be reported once.
pub(super) struct RemoteRun<'a> {
    remote: Option<&'a Remote>,
    gate: Option<Gate<'a>>,
    /// Per node with an input another node makes: its [`remote::chain_action_hash`].
    chain_actions: Vec<Option<String>>,
    /// Bytes held by [`Prefetched`] entries.
    held: Arc<AtomicU64>,
    problem: Mutex<Option<String>>,
    cost: Mutex<CostModel>,
    uploads: Uploads,
    tasks: Mutex<Tasks>,
    posted: Condvar,
    busy: Mutex<Busy>,
}

impl<'a> RemoteRun<'a> {
    /// `chain_actions`: per node, where its entry is found by its chain key, if it can be.
    pub(super) fn new(remote: Option<&'a Remote>, local_jobs: usize, chain_actions: Vec<Option<String>>) -> Self {
        Self {
            remote,
            gate: remote.map(|remote| Gate::new(remote.store.as_ref(), remote.jobs)),
            chain_actions,
            held: Arc::default(),
            problem: Mutex::new(None),
            cost: Mutex::new(CostModel::new(local_jobs, remote.map_or(1, |remote| remote.jobs))),
            uploads: Uploads::default(),
            tasks: Mutex::new(Tasks::default()),
            posted: Condvar::new(),
            busy: Mutex::new(Busy::default()),
        }
    }

    fn with_cost<T>(&self, use_model: impl FnOnce(&mut CostModel) -> T) -> Option<T> {
        self.cost.lock().ok().map(|mut model| use_model(&mut model))
    }

    /// Whether jobs should be handed their node's key (the remote is configured and still on).
    pub(super) fn wants_keys(&self) -> bool {
        self.gate.as_ref().is_some_and(|gate| !gate.is_off())
    }

    /// Request threads to start: [`Remote::jobs`], or none without a remote.
    pub(super) fn threads(&self) -> usize {
        self.remote.map_or(0, |remote| remote.jobs)
    }

    /// Whether nodes may be converted without asking the cache: a read-only build with the cost
    /// model on (an uploading build asks for every node: what it skipped would stay missing for
    /// everyone).
    pub(super) fn models_cost(&self) -> bool {
        self.remote.is_some_and(|remote| !remote.upload && remote.cost_model)
    }

    /// Whether the cost model would ask for the node, or convert it; `left`: the queued nodes not
    /// yet asked for, this one among them.
    pub(super) fn choose(&self, node: &Node, input_bytes: u64, left: usize) -> Choice {
        if !self.models_cost() {
            return Choice::Ask;
        }
        self.with_cost(|model| model.choose(node.stage.name, input_bytes, left)).unwrap_or(Choice::Ask)
    }

    /// Whether a local job that would otherwise wait converts this queued node, which the cache
    /// was not asked for, with `ahead` such nodes before it, `in_flight` tasks on the request
    /// threads and `running` local jobs ([`CostModel::race`]); `None`: it waits.
    pub(super) fn race(
        &self,
        node: &Node,
        input_bytes: u64,
        ahead: usize,
        in_flight: usize,
        running: usize,
    ) -> Option<Choice> {
        if !self.models_cost() {
            return None;
        }
        let backlog = Backlog { ahead, in_flight, remote_jobs: self.threads(), running };
        self.with_cost(|model| model.race(node.stage.name, input_bytes, backlog)).flatten()
    }

    /// Queues the lookup of node `index` for a request thread.
    pub(super) fn look_up(&self, index: usize, ask: &Ask) {
        self.post(Task::Lookup { index, action: remote::action_hash(&ask.key), key: ask.key });
    }

    /// Queues the lookup of node `index` by its chain key, if it has one; returns whether it did.
    pub(super) fn prefetch(&self, index: usize) -> bool {
        let Some(action) = self.chain_actions.get(index).cloned().flatten() else { return false };
        if !self.wants_keys() {
            return false;
        }
        self.post(Task::Prefetch { index, action });
        true
    }

    /// Queues the write of what was prefetched for node `index` (whose key it was made for), ahead
    /// of the lookups waiting: it needs no request unless its blobs were left on the server.
    pub(super) fn commit(&self, index: usize, found: Box<Prefetched>) {
        self.post_front(Task::Commit { index, found });
    }

    /// After node `index` converted here: teaches the cost model, and queues its upload if this
    /// build uploads; returns whether it did. `ask`: what the cache was asked for it, if it was;
    /// `raced_bytes`: its inputs' size, if it converted without being asked for.
    pub(super) fn converted(
        &self,
        index: usize,
        node: &Node,
        ask: Option<&Ask>,
        raced_bytes: Option<u64>,
        executed: &Executed,
    ) -> bool {
        if let Some(input_bytes) = ask.map(|ask| ask.input_bytes).or(raced_bytes) {
            self.with_cost(|model| model.converted_here(node.stage.name, input_bytes, executed.duration));
        }
        let Some(ask) = ask else { return false };
        if !self.remote.is_some_and(|remote| remote.upload) || !self.wants_keys() {
            return false;
        }
        let meta = NodeMeta {
            warnings: executed.warnings.clone(),
            extra_inputs: executed
                .extra_inputs
                .iter()
                .map(|(path, _, hash)| (path.as_str().to_owned(), files::hash_text(hash)))
                .collect(),
            key: Some(files::hash_text(&ask.key)),
        };
        let hashes = executed.outputs.iter().map(|(_, hash)| *hash).collect();
        let chain_action = self.chain_actions.get(index).cloned().flatten();
        let action = remote::action_hash(&ask.key);
        self.post(Task::Upload { index, action, chain_action, hashes, meta, took: executed.duration });
        true
    }

    fn post(&self, task: Task) {
        self.enqueue(task, false);
    }

    fn post_front(&self, task: Task) {
        self.enqueue(task, true);
    }

    fn enqueue(&self, task: Task, front: bool) {
        if let Ok(mut busy) = self.busy.lock() {
            busy.change(Instant::now());
            busy.in_flight += 1;
        }
        if let Ok(mut tasks) = self.tasks.lock() {
            if front {
                tasks.queue.push_front(task);
            } else {
                tasks.queue.push_back(task);
            }
        }
        self.posted.notify_one();
    }

    /// The main loop heard back about a task; a lookup's answer (`Hit`, `Miss` or `Prefetched`)
    /// teaches the cost model what a lookup costs with the others in flight. `committed`: the
    /// answer is the write of a prefetched entry, which was no lookup of its own. `waited`: how
    /// long since the lookup was asked for (`None` for what was no lookup).
    pub(super) fn answered(
        &self,
        node: &Node,
        ask: Option<&Ask>,
        answer: &Answer,
        committed: bool,
        waited: Option<Duration>,
    ) {
        let Ok(mut busy) = self.busy.lock() else { return };
        let overlapping = busy.change(Instant::now());
        busy.in_flight = busy.in_flight.saturating_sub(1);
        if matches!(answer, Answer::Uploaded) {
            return;
        }
        if overlapping && !committed {
            busy.lookups += 1;
        }
        let (spent, lookups) = (busy.overlapped, busy.lookups);
        drop(busy);
        self.with_cost(|model| {
            model.overlapped(spent, lookups);
            if let Some(waited) = waited {
                model.answered_in(waited);
            }
            if let Answer::Hit(executed, _, conversion) = answer {
                if !committed {
                    model.downloaded(executed.duration);
                }
                if let (Some(conversion), Some(ask)) = (conversion, ask) {
                    model.reported(node.stage.name, ask.input_bytes, *conversion);
                }
            }
        });
    }

    /// A request thread: runs tasks until [`RemoteRun::close`], handing each answer to `answer`.
    pub(super) fn work(&self, project: &Project, nodes: &[Node], answer: impl Fn(usize, Answer)) {
        let Some(gate) = &self.gate else { return };
        let Some(remote) = self.remote else { return };
        loop {
            let task = {
                let Ok(mut tasks) = self.tasks.lock() else { return };
                loop {
                    if let Some(task) = tasks.queue.pop_front() {
                        break task;
                    }
                    if tasks.closed {
                        return;
                    }
                    let Ok(next) = self.posted.wait(tasks) else { return };
                    tasks = next;
                }
            };
            match task {
                Task::Lookup { index, action, key } => {
                    let node = &nodes[index];
                    // An uploading build found by node key what its chain key did not find (an
                    // older cache's entry): it stores the entry under the chain key too.
                    let backfill = self.chain_actions.get(index).cloned().flatten().filter(|_| remote.upload);
                    let cpu = thread_cpu();
                    let found = if gate.is_off() {
                        Ok(None)
                    } else {
                        download(project, node, gate, &action, &key, backfill.as_deref())
                    };
                    self.with_cost(|model| model.lookup_cpu(thread_cpu().saturating_sub(cpu)));
                    self.hand_back(remote, index, found, &answer);
                }
                Task::Prefetch { index, action } => {
                    let found =
                        if gate.is_off() { Ok(None) } else { self.find_chain_entry(&nodes[index], gate, &action) };
                    match found {
                        Ok(found) => answer(index, Answer::Prefetched(found.map(Box::new))),
                        Err(problem) => {
                            self.turn_off(remote, &problem);
                            answer(index, Answer::Prefetched(None));
                        }
                    }
                }
                Task::Commit { index, found } => {
                    let started = Instant::now();
                    let Prefetched { files, meta, conversion, took, .. } = &*found;
                    let written = write_hit(project, &nodes[index], files, meta.clone(), *took + started.elapsed())
                        .map(|hit| hit.map(|(executed, bytes)| (executed, bytes, *conversion)));
                    drop(found);
                    self.hand_back(remote, index, written, &answer);
                }
                Task::Upload { index, action, chain_action, hashes, meta, took } => {
                    let entry = remote::EntryOptions {
                        meta: &meta,
                        conversion: took,
                        inline_bytes: remote.inline_bytes,
                        chain_action: chain_action.as_deref(),
                    };
                    if !gate.is_off()
                        && let Err(problem) =
                            upload(project, &nodes[index], gate, &action, &hashes, entry, &self.uploads)
                    {
                        self.turn_off(remote, &problem);
                    }
                    answer(index, Answer::Uploaded);
                }
            }
        }
    }

    /// A lookup's or commit's outcome to the main loop: a problem turns the remote off.
    fn hand_back(
        &self,
        remote: &Remote,
        index: usize,
        found: Result<Option<(Executed, u64, Option<Duration>)>, StoreError>,
        answer: &impl Fn(usize, Answer),
    ) {
        match found {
            Ok(Some((executed, bytes, conversion))) => answer(index, Answer::Hit(executed, bytes, conversion)),
            Ok(None) => answer(index, Answer::Miss),
            Err(problem) => {
                self.turn_off(remote, &problem);
                answer(index, Answer::Miss);
            }
        }
    }

    /// The entry of a node by its chain key, its blobs fetched and everything verified; `None`
    /// when there is none, when it names no node key to check it against, or when keeping it
    /// would pass [`PREFETCH_BUDGET`].
    fn find_chain_entry(
        &self,
        node: &Node,
        store: &dyn BlobStore,
        action: &str,
    ) -> Result<Option<Prefetched>, StoreError> {
        let started = Instant::now();
        let paths: Vec<&str> = node.outputs.iter().map(ProjectPath::as_str).collect();
        let Some(entry) = remote::read_entry(store, action, &paths)? else { return Ok(None) };
        if entry.meta.key.is_none() {
            return Ok(None);
        }
        let Some(share) = Share::reserve(&self.held, entry.size()) else { return Ok(None) };
        let Lookup::Hit { files, meta, conversion } = entry.complete(store)? else { return Ok(None) };
        Ok(Some(Prefetched { files, meta, conversion, took: started.elapsed(), _share: share }))
    }

    /// No more tasks: request threads finish what is queued and return.
    pub(super) fn close(&self) {
        if let Ok(mut tasks) = self.tasks.lock() {
            tasks.closed = true;
        }
        self.posted.notify_all();
    }

    fn turn_off(&self, remote: &Remote, problem: &StoreError) {
        if self.gate.as_ref().is_some_and(Gate::give_up)
            && let Ok(mut slot) = self.problem.lock()
        {
            *slot = Some(format!(
                "warning: remote cache {}: {problem}; converting locally for the rest of this build",
                remote.display
            ));
        }
    }

    /// The first problem, once (the main loop reports it).
    pub(super) fn take_problem(&self) -> Option<String> {
        self.problem.lock().ok().and_then(|mut slot| slot.take())
    }

    /// The most requests that were in flight at once in this build.
    pub(super) fn peak_requests(&self) -> usize {
        self.gate.as_ref().map_or(0, Gate::peak)
    }
}

impl Session<'_> {
    /// Per node with an input another node makes, the action under which its entry is found by
    /// its chain key; `None` for the others, and where a source below it has no hash.
    pub(super) fn chain_actions(&self) -> Vec<Option<String>> {
        let nodes = &self.graph.nodes;
        let made_by_others = |node: &Node| node.inputs.iter().any(|input| input.producer.is_some());
        // Only the nodes with a produced input, and those below which one is, need a chain key
        // (a project of sources alone needs none: hashing a key per node would be wasted).
        let mut needed = vec![false; nodes.len()];
        for &index in self.graph.order.iter().rev() {
            let node = &nodes[index];
            if needed[index] || made_by_others(node) {
                needed[index] = true;
                for producer in node.inputs.iter().filter_map(|input| input.producer) {
                    needed[producer] = true;
                }
            }
        }
        let mut chain_keys: Vec<Option<Hash>> = vec![None; nodes.len()];
        for &index in self.graph.order.iter().filter(|&&index| needed[index]) {
            let node = &nodes[index];
            let hashes: Option<Vec<Hash>> = node
                .inputs
                .iter()
                .map(|input| match input.producer {
                    Some(producer) => chain_keys[producer],
                    None => self.files.get(&input.path).and_then(FileState::hash).copied(),
                })
                .collect();
            if let Some(hashes) = hashes {
                let (inputs, outputs) = key_files(node, &hashes);
                chain_keys[index] = Some(key_parts(node, &inputs, &outputs).chain_key());
            }
        }
        nodes
            .iter()
            .zip(chain_keys)
            .map(|(node, chain_key)| {
                chain_key.filter(|_| made_by_others(node)).map(|chain_key| remote::chain_action_hash(&chain_key))
            })
            .collect()
    }

    /// The node's key from its inputs' hashes now (what deciding it compared with its record),
    /// and their size.
    pub(super) fn current_key(&self, node: &Node) -> Option<Ask> {
        let hashes = self.input_hashes(node)?;
        let (inputs, outputs) = key_files(node, &hashes);
        Some(Ask { key: key_parts(node, &inputs, &outputs).key(), input_bytes: self.input_bytes(node) })
    }

    /// The size of the node's inputs as this run knows them (the cost model's measure of its work).
    pub(super) fn input_bytes(&self, node: &Node) -> u64 {
        node.inputs
            .iter()
            .filter_map(|input| match self.files.get(&input.path) {
                Some(FileState::Present { sig, .. }) => Some(sig.size),
                _ => None,
            })
            .sum()
    }
}

/// The processor time this thread has used.
fn thread_cpu() -> Duration {
    let time = rustix::time::clock_gettime(rustix::time::ClockId::ThreadCPUTime);
    Duration::new(u64::try_from(time.tv_sec).unwrap_or(0), u32::try_from(time.tv_nsec).unwrap_or(0))
}

/// A hit, verified and written, with its size and the conversion time its entry reports; `None`
/// on a miss (also when a source the node read beyond its inputs now has other bytes than when the
/// entry was made). Blobs the entry does not inline go from the network straight into their
/// unnamed files, verified and hashed on the way ([`remote::Verifying`]), and are placed only
/// once every one matched its digest. `backfill`: a chain action to store the entry under too,
/// once it is written.
fn download(
    project: &Project,
    node: &Node,
    store: &dyn BlobStore,
    action: &str,
    key: &Hash,
    backfill: Option<&str>,
) -> Result<Option<(Executed, u64, Option<Duration>)>, StoreError> {
    let started = Instant::now();
    let paths: Vec<&str> = node.outputs.iter().map(ProjectPath::as_str).collect();
    let Some(entry) = remote::read_entry(store, action, &paths)? else { return Ok(None) };
    // Entries since chain keys name the key they were made for: another one is the server's mix-up.
    if entry.meta.key.as_ref().is_some_and(|made_for| *made_for != files::hash_text(key)) {
        return Err(StoreError(format!("the entry of {} was made for another node key", node.id)));
    }
    let Some(extra_inputs) = extra_inputs_of(project, node, &entry.meta)? else { return Ok(None) };
    let Some(outputs) = write_streamed(project, node, store, &entry)? else { return Ok(None) };
    if let Some(chain_action) = backfill {
        store.put(remote::Space::Ac, chain_action, &entry.encode_for(&files::hash_text(key))?)?;
    }
    let bytes = entry.size();
    let conversion = entry.conversion;
    let executed = Executed {
        read_hashes: vec![None; node.inputs.len()],
        extra_inputs,
        outputs,
        warnings: entry.meta.warnings,
        duration: started.elapsed(),
    };
    Ok(Some((executed, bytes, conversion)))
}

/// How one output of a streamed download ended.
enum Filled {
    /// Verified and written: its blake3.
    Hash(Hash),
    /// The server no longer has the blob (evicted): the node is a miss.
    Miss,
    /// The server's problem (or its bytes' mismatch).
    Failed(StoreError),
    /// Writing here failed.
    Unwritten(String),
}

/// Writes a node's outputs from its entry: inlined bytes as they are, the others fetched into
/// their files as they arrive, each checked against its digest. `None` when a blob is gone.
#[allow(clippy::type_complexity)]
fn write_streamed(
    project: &Project,
    node: &Node,
    store: &dyn BlobStore,
    entry: &remote::Entry,
) -> Result<Option<Vec<(FileSig, Hash)>>, StoreError> {
    let outputs: Vec<_> = entry.outputs().collect();
    if let Some(inlined) = outputs.iter().map(|(_, inlined)| *inlined).collect::<Option<Vec<&[u8]>>>() {
        // Every output is in the entry (verified already): nothing to wait for, so no thread per
        // output (three thread starts cost more than the download of a small node's entry).
        return write_bytes(project, node, &inlined).map(Some);
    }
    let filled: Vec<Mutex<Option<Filled>>> = outputs.iter().map(|_| Mutex::new(None)).collect();
    let fill = |index: usize, out: &mut dyn std::io::Write| -> anyhow::Result<()> {
        let (digest, inlined) = outputs[index];
        let outcome = fill_output(store, node.outputs[index].as_str(), digest, inlined, out);
        let done = matches!(outcome, Filled::Hash(_));
        if let Ok(mut slot) = filled[index].lock() {
            *slot = Some(outcome);
        }
        anyhow::ensure!(done, "not downloaded");
        Ok(())
    };
    let destinations: Vec<std::path::PathBuf> = node.outputs.iter().map(|path| project.path(path)).collect();
    let written = project.disk().write_together_from(&destinations, &fill, &project.commit_journals());
    let filled: Vec<Option<Filled>> = filled.into_iter().map(|slot| slot.into_inner().ok().flatten()).collect();
    let sigs = match written {
        Ok(sigs) => sigs,
        Err(error) => {
            // The first output that did not arrive whole, in declared order, says why.
            for outcome in filled.into_iter().flatten() {
                match outcome {
                    Filled::Hash(_) => {}
                    Filled::Miss => return Ok(None),
                    Filled::Failed(problem) => return Err(problem),
                    Filled::Unwritten(problem) => {
                        return Err(StoreError(format!("cannot write {}: {problem}", node.id)));
                    }
                }
            }
            // A local problem writing turns the node to a local build, which reports it as its own.
            return Err(StoreError(format!("cannot write {}: {error:#}", node.id)));
        }
    };
    let hashes = filled.into_iter().map(|outcome| match outcome {
        Some(Filled::Hash(hash)) => Ok(hash),
        _ => Err(StoreError(format!("cannot write {}: an output was not filled", node.id))),
    });
    sigs.into_iter().zip(hashes).map(|(sig, hash)| hash.map(|hash| (sig, hash))).collect::<Result<_, _>>().map(Some)
}

/// Writes one output to `out`: its inlined bytes (verified already), or its blob as it arrives.
fn fill_output(
    store: &dyn BlobStore,
    path: &str,
    digest: &remote::proto::Digest,
    inlined: Option<&[u8]>,
    out: &mut dyn std::io::Write,
) -> Filled {
    if let Some(bytes) = inlined {
        return match out.write_all(bytes) {
            Ok(()) => Filled::Hash(files::hash_bytes(bytes)),
            Err(error) => Filled::Unwritten(error.to_string()),
        };
    }
    let mut verifying = remote::Verifying::new(out, digest, path);
    let fetched = store.get_to(remote::Space::Cas, &digest.hash, digest.size_bytes as u64, &mut verifying);
    if let Some(problem) = verifying.unwritten() {
        return Filled::Unwritten(problem.to_owned());
    }
    match fetched {
        Ok(false) => Filled::Miss,
        // Bytes beyond the digest's size stopped the request: a mismatch, said as one.
        Err(problem) if verifying.received() <= digest.size_bytes as u64 => Filled::Failed(problem),
        _ => match verifying.finish("blob") {
            Ok(hash) => Filled::Hash(hash),
            Err(problem) => Filled::Failed(problem),
        },
    }
}

/// The sources an entry says its node read beyond its inputs, as they are here; `None` when one
/// now has other bytes than when the entry was made (or is outside the sources' folder).
#[allow(clippy::type_complexity)]
fn extra_inputs_of(
    project: &Project,
    node: &Node,
    meta: &NodeMeta,
) -> Result<Option<Vec<(ProjectPath, Option<FileSig>, Hash)>>, StoreError> {
    let disk = project.disk();
    let mut extra_inputs = Vec::with_capacity(meta.extra_inputs.len());
    for (stored, hash_hex) in &meta.extra_inputs {
        let Some(path) = ProjectPath::from_stored(stored).filter(|path| path.root() == Root::Source) else {
            return Err(StoreError(format!("the entry of {} names {stored:?}, which is not a source", node.id)));
        };
        if project.check_inside(&path).is_err() {
            return Ok(None);
        }
        let on_disk = project.path(&path);
        let Ok(stat) = disk.stat(&on_disk) else { return Ok(None) };
        let Ok(bytes) = project.read_inside(&path) else { return Ok(None) };
        let hash = files::hash_bytes(&bytes);
        if files::hash_text(&hash) != *hash_hex {
            return Ok(None);
        }
        extra_inputs.push((path, Some(stat.sig), hash));
    }
    Ok(Some(extra_inputs))
}

/// Writes a prefetched hit's verified outputs through the same staged renames as a local build,
/// with its size; `None` when a source the node read beyond its inputs now has other bytes than
/// when the entry was made. `took`: the download's time so far.
fn write_hit(
    project: &Project,
    node: &Node,
    blobs: &[Vec<u8>],
    meta: NodeMeta,
    took: Duration,
) -> Result<Option<(Executed, u64)>, StoreError> {
    let started = Instant::now();
    let Some(extra_inputs) = extra_inputs_of(project, node, &meta)? else { return Ok(None) };
    let outputs = write_bytes(project, node, &blobs.iter().map(Vec::as_slice).collect::<Vec<_>>())?;
    let bytes = blobs.iter().map(|blob| blob.len() as u64).sum();
    let executed = Executed {
        read_hashes: vec![None; node.inputs.len()],
        extra_inputs,
        outputs,
        warnings: meta.warnings,
        duration: took + started.elapsed(),
    };
    Ok(Some((executed, bytes)))
}

/// Writes a node's verified outputs through the same staged renames as a local build: their
/// signatures and hashes. A local problem writing turns the node to a local build, which reports
/// it as its own.
fn write_bytes(project: &Project, node: &Node, blobs: &[&[u8]]) -> Result<Vec<(FileSig, Hash)>, StoreError> {
    let writes: Vec<(std::path::PathBuf, &[u8])> =
        node.outputs.iter().zip(blobs).map(|(path, bytes)| (project.path(path), *bytes)).collect();
    let sigs = project
        .disk()
        .write_together(&writes, &project.commit_journals())
        .map_err(|error| StoreError(format!("cannot write {}: {error:#}", node.id)))?;
    Ok(sigs.into_iter().zip(blobs).map(|(sig, bytes)| (sig, files::hash_bytes(bytes))).collect())
}

/// Uploads what a local build wrote, read back and checked against what it wrote.
fn upload(
    project: &Project,
    node: &Node,
    store: &dyn BlobStore,
    action: &str,
    hashes: &[Hash],
    entry: remote::EntryOptions<'_>,
    uploads: &Uploads,
) -> Result<(), StoreError> {
    let mut contents = Vec::with_capacity(node.outputs.len());
    for (path, hash) in node.outputs.iter().zip(hashes) {
        let bytes = project.disk().read(&project.path(path)).map_err(|error| StoreError(format!("{path}: {error}")))?;
        if files::hash_bytes(&bytes) != *hash {
            // Changed since the build wrote it: not this build's output to share.
            return Ok(());
        }
        contents.push(bytes);
    }
    let outputs: Vec<(&str, &[u8])> =
        node.outputs.iter().zip(&contents).map(|(path, bytes)| (path.as_str(), bytes.as_slice())).collect();
    remote::store(store, action, &outputs, entry, uploads)
}
