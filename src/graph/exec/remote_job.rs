//! The remote cache in a build (docs/remote-cache.md): once the local state says a node must run,
//! its entry is looked up on one of [`Remote::jobs`] request threads, beside the `-j` local jobs;
//! a hit is verified and written through the same staged renames as a local build, a miss goes
//! back to the local queue and, with `--remote-upload`, its outputs are uploaded on a request
//! thread after it converts. Any problem with the server is reported once, turns the remote off
//! for the rest of the build (requests waiting behind it fail at once, see [`Gate`]), and the node
//! converts locally: the cache can make a build faster, never fail it. A read-only build converts
//! without asking the nodes its cost model predicts cheaper than a download ([`remote::cost`]).

use std::collections::VecDeque;
use std::sync::{Condvar, Mutex};
use std::time::{Duration, Instant};

use anyhow::Result;

use super::node::Executed;
use super::session::{Session, key_files, key_parts};
use crate::graph::files::{self, FileState, Hash};
use crate::graph::paths::{Project, ProjectPath, Root};
use crate::graph::plan::Node;
use crate::graph::remote::cost::{Choice, CostModel};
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

/// Work for a request thread.
enum Task {
    /// Look node `index` up and, on a hit, write its outputs.
    Lookup { index: usize, action: String },
    /// Upload what node `index` converted (its outputs' hashes as written, and its metadata).
    Upload { index: usize, action: String, hashes: Vec<Hash>, meta: NodeMeta, took: Duration },
}

/// What a request thread hands back for a node.
pub(super) enum Answer {
    /// Written and verified: the bytes downloaded, and how long converting took where the entry
    /// was made, if it says.
    Hit(Executed, u64, Option<Duration>),
    /// No entry (or the remote is off): convert locally.
    Miss,
    Uploaded,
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
    problem: Mutex<Option<String>>,
    cost: Mutex<CostModel>,
    uploads: Uploads,
    tasks: Mutex<Tasks>,
    posted: Condvar,
    busy: Mutex<Busy>,
}

impl<'a> RemoteRun<'a> {
    pub(super) fn new(remote: Option<&'a Remote>, local_jobs: usize) -> Self {
        Self {
            remote,
            gate: remote.map(|remote| Gate::new(remote.store.as_ref(), remote.jobs)),
            problem: Mutex::new(None),
            cost: Mutex::new(CostModel::new(local_jobs)),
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

    /// Whether the cost model would ask for the node, or convert it (an uploading build asks for
    /// every node: what it skipped would stay missing for everyone).
    pub(super) fn choose(&self, node: &Node, ask: &Ask) -> Choice {
        match self.remote {
            Some(remote) if !remote.upload && remote.cost_model => {
                self.with_cost(|model| model.choose(node.stage.name, ask.input_bytes)).unwrap_or(Choice::Ask)
            }
            _ => Choice::Ask,
        }
    }

    /// Queues the lookup of node `index` for a request thread.
    pub(super) fn look_up(&self, index: usize, ask: &Ask) {
        self.post(Task::Lookup { index, action: remote::action_hash(&ask.key) });
    }

    /// After node `index` converted here: teaches the cost model, and queues its upload if this
    /// build uploads; returns whether it did.
    pub(super) fn converted(&self, index: usize, node: &Node, ask: &Ask, executed: &Executed) -> bool {
        self.with_cost(|model| model.converted_here(node.stage.name, ask.input_bytes, executed.duration));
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
        };
        let hashes = executed.outputs.iter().map(|(_, hash)| *hash).collect();
        self.post(Task::Upload { index, action: remote::action_hash(&ask.key), hashes, meta, took: executed.duration });
        true
    }

    fn post(&self, task: Task) {
        if let Ok(mut busy) = self.busy.lock() {
            busy.change(Instant::now());
            busy.in_flight += 1;
        }
        if let Ok(mut tasks) = self.tasks.lock() {
            tasks.queue.push_back(task);
        }
        self.posted.notify_one();
    }

    /// The main loop heard back about a task; a lookup's answer (`Hit` or `Miss`) teaches the cost
    /// model what a lookup costs with the others in flight.
    pub(super) fn answered(&self, node: &Node, ask: Option<&Ask>, answer: &Answer) {
        let Ok(mut busy) = self.busy.lock() else { return };
        let overlapping = busy.change(Instant::now());
        busy.in_flight = busy.in_flight.saturating_sub(1);
        if matches!(answer, Answer::Uploaded) {
            return;
        }
        if overlapping {
            busy.lookups += 1;
        }
        let (spent, lookups) = (busy.overlapped, busy.lookups);
        drop(busy);
        self.with_cost(|model| {
            model.overlapped(spent, lookups);
            if let Answer::Hit(executed, _, conversion) = answer {
                model.downloaded(executed.duration);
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
                Task::Lookup { index, action } => {
                    let node = &nodes[index];
                    let found = if gate.is_off() { Ok(None) } else { download(project, node, gate, &action) };
                    match found {
                        Ok(Some((executed, bytes, conversion))) => {
                            answer(index, Answer::Hit(executed, bytes, conversion))
                        }
                        Ok(None) => answer(index, Answer::Miss),
                        Err(problem) => {
                            self.turn_off(remote, &problem);
                            answer(index, Answer::Miss);
                        }
                    }
                }
                Task::Upload { index, action, hashes, meta, took } => {
                    let entry =
                        remote::EntryOptions { meta: &meta, conversion: took, inline_bytes: remote.inline_bytes };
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
    /// The node's key from its inputs' hashes now (what deciding it compared with its record),
    /// and their size.
    pub(super) fn current_key(&self, node: &Node) -> Option<Ask> {
        let hashes = self.input_hashes(node)?;
        let (inputs, outputs) = key_files(node, &hashes);
        let input_bytes = node
            .inputs
            .iter()
            .filter_map(|input| match self.files.get(&input.path) {
                Some(FileState::Present { sig, .. }) => Some(sig.size),
                _ => None,
            })
            .sum();
        Some(Ask { key: key_parts(node, &inputs, &outputs).key(), input_bytes })
    }
}

/// A hit, verified and written, with its size and the conversion time its entry reports; `None`
/// on a miss (also when a source the node read beyond its inputs now has other bytes than when the
/// entry was made).
fn download(
    project: &Project,
    node: &Node,
    store: &dyn BlobStore,
    action: &str,
) -> Result<Option<(Executed, u64, Option<Duration>)>, StoreError> {
    let started = Instant::now();
    let paths: Vec<&str> = node.outputs.iter().map(ProjectPath::as_str).collect();
    let Lookup::Hit { files: blobs, meta, conversion } = remote::lookup(store, action, &paths)? else {
        return Ok(None);
    };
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
    let writes: Vec<(std::path::PathBuf, &[u8])> =
        node.outputs.iter().zip(&blobs).map(|(path, bytes)| (project.path(path), bytes.as_slice())).collect();
    // A local problem writing turns the node to a local build, which reports it as its own.
    let written = disk.write_together(&writes, &project.commit_journals()).map(|sigs| {
        sigs.into_iter().zip(&blobs).map(|(sig, bytes)| (sig, files::hash_bytes(bytes))).collect::<Vec<_>>()
    });
    let outputs = written.map_err(|error| StoreError(format!("cannot write {}: {error:#}", node.id)))?;
    let bytes = blobs.iter().map(|blob| blob.len() as u64).sum();
    let executed = Executed {
        read_hashes: vec![None; node.inputs.len()],
        extra_inputs,
        outputs,
        warnings: meta.warnings,
        duration: started.elapsed(),
    };
    Ok(Some((executed, bytes, conversion)))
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
