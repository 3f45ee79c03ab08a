//! What one run knows and changes: the status of every node, the state and stat cache, and every
//! file the selection may look at, all of them looked at (in parallel, hashing only what changed)
//! before any work, so that missing sources and outputs that would leave the tree stop the build
//! before anything is written.

use std::collections::{HashMap, HashSet};
use std::time::SystemTime;

use anyhow::Result;
use rayon::prelude::*;

use super::options::BuildOptions;
use crate::graph::files::{self, FileState, Hash, StatCache};
use crate::graph::key::{self, KeyParts};
use crate::graph::paths::{ContainmentCheck, Project, ProjectPath};
use crate::graph::plan::{Graph, Node, NodeInput, Selection};
use crate::graph::report::Summary;
use crate::graph::state::State;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Status {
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
pub(super) struct Session<'a> {
    pub(super) project: &'a Project,
    pub(super) graph: &'a Graph,
    pub(super) options: &'a BuildOptions,
    pub(super) pool: &'a rayon::ThreadPool,
    pub(super) state: State,
    pub(super) cache: StatCache,
    pub(super) files: HashMap<ProjectPath, FileState>,
    pub(super) status: Vec<Status>,
    /// Per node, once decided or built: the hash of each output, in declared order.
    pub(super) output_hashes: Vec<Option<Vec<Hash>>>,
    /// Per node: a dependency failed (or, in a dry run, is pending).
    pub(super) blocked_by: Vec<Option<usize>>,
    pub(super) selected: usize,
    pub(super) summary: Summary,
    pub(super) running_marker: bool,
    /// The graph is the part of the whole that a change concerns (see `incremental`).
    pub(super) partial: bool,
    /// The previous build was interrupted: its state may be newer than `build-out/manifest.json`
    /// (saved while nodes ran), so the manifest is written again.
    pub(super) previous_interrupted: bool,
}

impl<'a> Session<'a> {
    pub(super) fn new(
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
                let waits_for = node.deps.iter().filter(|&&dep| selection.included[dep]).count();
                status[index] = Status::Waiting(waits_for);
                selected += 1;
            }
        }

        let wanted = wanted_files(graph, selection, &state);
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

        let problems = problems_before_work(graph, selection, &files, &mut containment);
        if !problems.is_empty() {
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
            partial: false,
            previous_interrupted: false,
        })
    }

    /// A node outside the selection that is known to be up to date: what depends on it reads its
    /// recorded outputs' hashes.
    pub(super) fn assume_up_to_date(&mut self, index: usize) {
        self.output_hashes[index] = self.recorded_output_hashes(&self.graph.nodes[index]);
    }

    /// The hash an input has now: a source's from disk, another node's output from that node.
    pub(super) fn input_hash(&self, input: &NodeInput) -> Option<Hash> {
        match input.producer {
            Some(producer) => {
                let position = self.graph.nodes[producer].outputs.iter().position(|path| *path == input.path)?;
                self.output_hashes[producer].as_ref().map(|hashes| hashes[position])
            }
            None => self.files.get(&input.path).and_then(FileState::hash).copied(),
        }
    }

    /// [`Self::input_hash`] of every input, in declared order; `None` if one has none.
    pub(super) fn input_hashes(&self, node: &Node) -> Option<Vec<Hash>> {
        node.inputs.iter().map(|input| self.input_hash(input)).collect()
    }

    /// The outputs' hashes the node's record holds, in declared order.
    pub(super) fn recorded_output_hashes(&self, node: &Node) -> Option<Vec<Hash>> {
        let record = self.state.get(&node.id)?;
        node.outputs
            .iter()
            .map(|path| record.outputs.iter().find(|(recorded, _)| recorded == path.as_str()).map(|(_, hash)| *hash))
            .collect()
    }
}

/// Every file the selection may look at: sources, outputs, and the dependencies its nodes
/// discovered when they last ran.
fn wanted_files(graph: &Graph, selection: &Selection, state: &State) -> Vec<ProjectPath> {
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
    wanted
}

/// Sources must all be there, and output folders must not lead outside: the problems, sorted.
fn problems_before_work(
    graph: &Graph,
    selection: &Selection,
    files: &HashMap<ProjectPath, FileState>,
    containment: &mut ContainmentCheck,
) -> Vec<String> {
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
    problems.sort();
    problems.dedup();
    problems
}

/// The key's inputs (path and hash, in declared order) and outputs of `node`.
pub(super) fn key_files<'n>(node: &'n Node, hashes: &[Hash]) -> (Vec<(&'n str, Hash)>, Vec<&'n str>) {
    let inputs = node.inputs.iter().zip(hashes).map(|(input, hash)| (input.path.as_str(), *hash)).collect();
    let outputs = node.outputs.iter().map(ProjectPath::as_str).collect();
    (inputs, outputs)
}

pub(super) fn key_parts<'k>(node: &'k Node, inputs: &'k [(&'k str, Hash)], outputs: &'k [&'k str]) -> KeyParts<'k> {
    KeyParts {
        stage: node.stage.name,
        format_version: node.stage.format_version,
        platform: key::TARGET_PLATFORM,
        params_json: &node.params_json,
        inputs,
        outputs,
    }
}
