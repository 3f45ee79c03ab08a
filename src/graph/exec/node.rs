//! One node's run: read its inputs, run its stage (a panic is a failure of that node), write every
//! output through the disk all-or-nothing (all staged, then all renamed with the old files kept
//! aside until the last rename, so a failure or a kill leaves the old set or the new one), and keep
//! the signatures of what it wrote.

use std::panic::AssertUnwindSafe;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, anyhow};

use crate::graph::disk::FileSig;
use crate::graph::files::{self, Hash};
use crate::graph::kind::InputUse;
use crate::graph::paths::{self, Project, ProjectPath, Root};
use crate::graph::plan::Node;
use crate::graph::stage::{ExtraReads, StageInputs};

/// What a job hands back.
pub(super) struct Executed {
    pub(super) read_hashes: Vec<Option<Hash>>,
    /// Files the stage read beyond its inputs: each with the signature it had before it was read.
    pub(super) extra_inputs: Vec<(ProjectPath, Option<FileSig>, Hash)>,
    pub(super) outputs: Vec<(FileSig, Hash)>,
    pub(super) warnings: Vec<String>,
    pub(super) duration: Duration,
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
pub(super) fn execute(project: &Project, node: &Node, write: WriteMode) -> Result<Executed> {
    let started = Instant::now();
    let disk = project.disk();
    let mut contents: Vec<Option<Vec<u8>>> = Vec::with_capacity(node.inputs.len());
    for input in &node.inputs {
        contents.push(match input.use_ {
            InputUse::Read => Some(project.read_inside(&input.path)?),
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
    let mut writes: Vec<(PathBuf, &[u8])> = Vec::with_capacity(node.outputs.len());
    let mut hashes = Vec::with_capacity(node.outputs.len());
    // Per output: its place among the writes, or `None` when its bytes were already right.
    let mut written: Vec<Option<usize>> = Vec::with_capacity(node.outputs.len());
    for (path, bytes) in node.outputs.iter().zip(&output.files) {
        let hash = files::hash_bytes(bytes);
        hashes.push(hash);
        let on_disk = project.path(path);
        if write == WriteMode::OnlyChanged && files::hash_file(disk, &on_disk).ok() == Some(hash) {
            written.push(None);
            continue;
        }
        written.push(Some(writes.len()));
        writes.push((on_disk, bytes));
    }
    let sigs = disk.write_together(&writes, &project.commit_journals())?;
    let mut outputs = Vec::with_capacity(node.outputs.len());
    for ((path, hash), written) in node.outputs.iter().zip(hashes).zip(written) {
        let sig = match written {
            Some(index) => sigs[index],
            None => disk.stat(&project.path(path)).with_context(|| format!("{path}: cannot read back"))?.sig,
        };
        outputs.push((sig, hash));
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
        let disk = self.project.disk();
        let on_disk = self.project.path(&path);
        let cannot_read = || format!("{path}: cannot read");
        // The signature from before the read, and again after it: if they differ the file changed
        // while it was read, and no signature is trusted for it.
        let before = disk.stat(&on_disk).with_context(cannot_read)?.sig;
        let bytes = self.project.read_inside(&path)?;
        let after = disk.stat(&on_disk).with_context(cannot_read)?.sig;
        let sig = (before == after).then_some(before);
        if !self.read.iter().any(|(seen, _, _)| *seen == path) {
            self.read.push((path, sig, files::hash_bytes(&bytes)));
        }
        Ok(bytes)
    }
}
