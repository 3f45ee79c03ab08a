//! The remote cache in a node's run (docs/remote-cache.md): once the local state says a node must
//! run, its entry is looked up; a hit is verified and written through the same staged renames as a
//! local build, a miss converts locally and, with `--remote-upload`, uploads. Any problem with the
//! server is reported once, turns the remote off for the rest of the build, and the node converts
//! locally: the cache can make a build faster, never fail it. A read-only build converts without
//! asking the nodes its cost model predicts cheaper than a download ([`remote::cost`]).

use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::Result;

use super::node::{self, Executed, WriteMode};
use super::session::{Session, key_files, key_parts};
use crate::graph::files::{self, FileState, Hash};
use crate::graph::paths::{Project, ProjectPath, Root};
use crate::graph::plan::Node;
use crate::graph::remote::cost::{Choice, CostModel, HeadPolicy};
use crate::graph::remote::{self, Lookup, NodeMeta, Remote, StoreError};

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

/// The remote cache for one build: off after its first problem, which is kept to be reported once.
pub(super) struct RemoteRun<'a> {
    remote: Option<&'a Remote>,
    off: AtomicBool,
    problem: Mutex<Option<String>>,
    cost: Mutex<CostModel>,
    heads: Mutex<HeadPolicy>,
}

impl<'a> RemoteRun<'a> {
    pub(super) fn new(remote: Option<&'a Remote>) -> Self {
        Self {
            remote,
            off: AtomicBool::new(false),
            problem: Mutex::new(None),
            cost: Mutex::new(CostModel::default()),
            heads: Mutex::new(HeadPolicy::default()),
        }
    }

    fn with_cost<T>(&self, use_model: impl FnOnce(&mut CostModel) -> T) -> Option<T> {
        self.cost.lock().ok().map(|mut model| use_model(&mut model))
    }

    /// Whether jobs should be handed their node's key (the remote is configured and still on).
    pub(super) fn wants_keys(&self) -> bool {
        self.remote.is_some() && !self.off.load(Ordering::Relaxed)
    }

    /// Runs one node: from the cache when `ask`'s key has an entry there, else locally (then
    /// uploads); locally without asking when the cost model predicts that cheaper.
    pub(super) fn run(&self, project: &Project, node: &Node, ask: Option<Ask>) -> (Result<Executed>, Origin) {
        let (Some(remote), Some(ask)) = (self.remote, ask) else {
            return (node::execute(project, node, WriteMode::Always), Origin::Built);
        };
        let stage = node.stage.name;
        let action = remote::action_hash(&ask.key);
        // An uploading build asks for every node: what it skipped would stay missing for everyone.
        let choice = if remote.upload || !remote.cost_model {
            Choice::Ask
        } else {
            self.with_cost(|model| model.choose(stage, ask.input_bytes)).unwrap_or(Choice::Ask)
        };
        if choice == Choice::Ask && self.wants_keys() {
            match download(project, node, remote, &action) {
                Ok(Some((executed, bytes, conversion))) => {
                    self.with_cost(|model| {
                        model.downloaded(executed.duration);
                        if let Some(conversion) = conversion {
                            model.reported(stage, ask.input_bytes, conversion);
                        }
                    });
                    return (Ok(executed), Origin::Downloaded(bytes));
                }
                Ok(None) => {}
                Err(problem) => self.turn_off(remote, &problem),
            }
        }
        let executed = node::execute(project, node, WriteMode::Always);
        if let Ok(executed) = &executed {
            self.with_cost(|model| model.converted_here(stage, ask.input_bytes, executed.duration));
        }
        if remote.upload
            && self.wants_keys()
            && let Ok(executed) = &executed
            && let Err(problem) = upload(project, node, remote, &action, executed, &self.heads)
        {
            self.turn_off(remote, &problem);
        }
        (executed, Origin::Built)
    }

    fn turn_off(&self, remote: &Remote, problem: &StoreError) {
        if !self.off.swap(true, Ordering::Relaxed)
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
    remote: &Remote,
    action: &str,
) -> Result<Option<(Executed, u64, Option<Duration>)>, StoreError> {
    let started = Instant::now();
    let paths: Vec<&str> = node.outputs.iter().map(ProjectPath::as_str).collect();
    let Lookup::Hit { files: blobs, meta, conversion } = remote::lookup(remote.store.as_ref(), action, &paths)? else {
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
    let written = disk.write_together(&writes, &project.commit_journals()).and_then(|()| {
        node.outputs
            .iter()
            .zip(&blobs)
            .map(|(path, bytes)| Ok((disk.stat(&project.path(path))?.sig, files::hash_bytes(bytes))))
            .collect::<Result<Vec<_>>>()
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
    remote: &Remote,
    action: &str,
    executed: &Executed,
    heads: &Mutex<HeadPolicy>,
) -> Result<(), StoreError> {
    let mut contents = Vec::with_capacity(node.outputs.len());
    for (path, (_, hash)) in node.outputs.iter().zip(&executed.outputs) {
        let bytes = project.disk().read(&project.path(path)).map_err(|error| StoreError(format!("{path}: {error}")))?;
        if files::hash_bytes(&bytes) != *hash {
            // Changed since the build wrote it: not this build's output to share.
            return Ok(());
        }
        contents.push(bytes);
    }
    let outputs: Vec<(&str, &[u8])> =
        node.outputs.iter().zip(&contents).map(|(path, bytes)| (path.as_str(), bytes.as_slice())).collect();
    let meta = NodeMeta {
        warnings: executed.warnings.clone(),
        extra_inputs: executed
            .extra_inputs
            .iter()
            .map(|(path, _, hash)| (path.as_str().to_owned(), files::hash_text(hash)))
            .collect(),
    };
    let entry = remote::EntryOptions { meta: &meta, conversion: executed.duration, inline_bytes: remote.inline_bytes };
    remote::store(remote.store.as_ref(), action, &outputs, entry, heads)
}
