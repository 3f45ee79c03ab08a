//! What a build leaves behind it. While a build may have files in flight, a marker says so in
//! `build-out/.sprig/`; a build that finds it sweeps the temporary files a killed one left. After
//! the last node: forget what no node refers to any more, write `build-out/manifest.json`, save the
//! state and the stat cache, drop the marker, and (when everything is up to date) write the fast
//! path for the next no-op.

use std::collections::{HashMap, HashSet};
use std::time::SystemTime;

use anyhow::{Context, Result};

use super::session::{Session, Status};
use crate::graph::disk::FileKind;
use crate::graph::fastpath::{self, Decided, Tracked};
use crate::graph::files::{self, FileState, Hash};
use crate::graph::outputs;
use crate::graph::paths::{self, Project, ProjectPath, Root};
use crate::graph::report::{Event, Reporter};

/// Name of the marker that exists while a build may have files in flight.
const RUNNING_MARKER: &str = "running";

/// After a killed build (its marker is still there, or a commit journal is): rolls back the
/// multi-file commits it left unfinished, then removes the temporary files it left in
/// `build-out/` (the backups of those commits among them). Safe because this run holds the
/// exclusive lock. Returns whether the previous build was interrupted.
pub(super) fn sweep_if_interrupted(project: &Project, reporter: &Reporter) -> Result<bool> {
    let disk = project.disk();
    let journals = project.commit_journals();
    let marker = disk.exists(&project.state_dir().join(RUNNING_MARKER));
    if !marker && !disk.exists(&journals) {
        return Ok(false);
    }
    let rolled_back = disk.recover_commits(&journals)?;
    if rolled_back > 0 {
        reporter.event(&Event::Note {
            message: &format!(
                "restored the previous version of {rolled_back} outputs whose replacement was interrupted"
            ),
        });
    }
    let removed = outputs::sweep_temporary_files(project)?;
    if marker {
        reporter.event(&Event::Note {
            message: &format!("the previous build was interrupted; removed {removed} temporary files it left"),
        });
    }
    Ok(marker || rolled_back > 0)
}

impl Session<'_> {
    /// Marks the build as having files in flight (before its first job starts).
    pub(super) fn mark_running(&mut self) -> Result<()> {
        let disk = self.project.disk();
        disk.create_dir_all(&self.project.state_dir())?;
        disk.write_atomic(
            &self.project.state_dir().join(RUNNING_MARKER),
            format!("{}\n", std::process::id()).as_bytes(),
        )?;
        self.running_marker = true;
        Ok(())
    }

    /// Saves the state and the stat cache, each only if it changed (both are tried).
    pub(super) fn save(&mut self) -> Result<()> {
        let state_saved = self.save_state();
        self.save_cache().and(state_saved)
    }

    fn save_state(&mut self) -> Result<()> {
        if self.state.is_changed() {
            let path = self.project.state_dir().join(crate::graph::state::FILE_NAME);
            self.state
                .save(self.project)
                .with_context(|| format!("{}: cannot save the build state", path.display()))?;
        }
        Ok(())
    }

    fn save_cache(&mut self) -> Result<()> {
        if self.cache.is_changed() {
            let path = self.project.state_dir().join(crate::graph::files::CACHE_FILE_NAME);
            self.cache.save(self.project).with_context(|| format!("{}: cannot save the stat cache", path.display()))?;
        }
        Ok(())
    }

    /// After the last node: forget what no node refers to any more, write `build-out/manifest.json`,
    /// save, and drop the marker.
    pub(super) fn finish(&mut self) -> Result<()> {
        let graph = self.graph;
        let disk = self.project.disk();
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

        // The state first, on its own: a manifest that cannot be written must not cost the
        // records (everything would rebuild). The stat cache after the manifest, whose signature
        // it records. Every write is tried; the first failure is returned, and the marker stays
        // so that the next build writes the manifest again.
        let state_saved = self.save_state();
        let needs_manifest =
            self.state.is_touched() || self.previous_interrupted || !self.manifest_is_current(&manifest_path);
        let mut manifest_written = Ok(());
        if needs_manifest && (disk.exists(&self.project.output_dir()) || self.state.records().next().is_some()) {
            manifest_written = self.write_manifest(&manifest_path);
        }
        let cache_saved = self.save_cache();
        state_saved.and(manifest_written).and(cache_saved)?;
        self.drop_running_marker()
    }

    /// Writes `build-out/manifest.json` if its bytes change, and records its signature.
    fn write_manifest(&mut self, manifest_path: &ProjectPath) -> Result<()> {
        let disk = self.project.disk();
        let bytes = outputs::build_manifest(self.graph, &self.state)?;
        let on_disk = self.project.path(manifest_path);
        if disk.read(&on_disk).ok().as_deref() != Some(bytes.as_slice()) {
            disk.create_dir_all(&self.project.output_dir())?;
            disk.write_atomic(&on_disk, &bytes).with_context(|| format!("{manifest_path}: cannot write"))?;
        }
        if let Ok(stat) = disk.stat(&on_disk) {
            self.cache.record(manifest_path, stat.sig, files::hash_bytes(&bytes), SystemTime::now(), true);
        }
        Ok(())
    }

    /// Writes the fast path (the decided graph of this build) when every file the build looked at
    /// is present.
    pub(super) fn write_fast_path(&self, key: &Hash, unused: &[String]) -> Result<()> {
        let graph = self.graph;
        let Some(mut files) = self.tracked_files() else { return Ok(()) };
        files.sort_unstable_by(|a, b| a.path.cmp(b.path));
        let mut users_of: HashMap<&str, Vec<u32>> = HashMap::with_capacity(files.len());
        let mut excluded = Vec::new();
        for (index, node) in graph.nodes.iter().enumerate() {
            if self.status[index] == Status::Excluded {
                excluded.push(index as u32);
                continue;
            }
            let sources = node.inputs.iter().filter(|input| input.producer.is_none()).map(|input| input.path.as_str());
            let outputs = node.outputs.iter().map(ProjectPath::as_str);
            let extra = self.state.get(&node.id).into_iter().flat_map(|record| record.extra_inputs.iter());
            for path in sources.chain(outputs).chain(extra.map(|(path, _)| path.as_str())) {
                users_of.entry(path).or_default().push(index as u32);
            }
        }
        let mut ends = Vec::with_capacity(files.len());
        let mut users = Vec::with_capacity(files.len() + files.len() / 2);
        for file in &files {
            if let Some(list) = users_of.get_mut(file.path) {
                list.sort_unstable();
                list.dedup();
                users.extend_from_slice(list);
            }
            ends.push(users.len() as u32);
        }
        let records =
            graph.nodes.iter().map(|node| self.state.offset(&node.id).unwrap_or(fastpath::NO_RECORD)).collect();
        let decided = Decided {
            key: *key,
            nodes: graph.nodes.len() as u64,
            selected: self.selected as u64,
            unused: unused.iter().map(String::as_str).collect(),
            excluded,
            files,
            ends,
            users,
            records,
            log: self.state.log(),
            live: self.state.len() as u64,
        };
        fastpath::write(self.project, &decided)
    }

    /// Every file the build looked at, with its signature and hash; `None` when one is not
    /// present (or changed while the build ran). A source changed so recently that its signature
    /// could hide a second change is marked racy; outputs sprig wrote itself are trusted.
    pub(super) fn tracked_files(&self) -> Option<Vec<Tracked<'_>>> {
        let now = SystemTime::now();
        let mut files = Vec::with_capacity(self.files.len());
        for (path, state) in &self.files {
            match state {
                FileState::Present { sig, hash } => files.push(Tracked {
                    path: path.as_str(),
                    sig: *sig,
                    hash: *hash,
                    racy: path.root() == Root::Source && sig.is_racy(now),
                }),
                _ => return None,
            }
        }
        Some(files)
    }

    /// After the last node of a partial run: patch `build-out/manifest.json` where the records
    /// of these nodes changed it (in place when `line_of` says where each output's line starts
    /// and only hashes changed), append the records, and drop the marker.
    pub(super) fn finish_partial(&mut self, line_of: &dyn Fn(&ProjectPath) -> Option<u64>) -> Result<()> {
        let disk = self.project.disk();
        let manifest_path = ProjectPath::new(Root::Output, paths::BUILD_MANIFEST);
        if self.state.is_touched() {
            let mut edits = Vec::new();
            for (index, node) in self.graph.nodes.iter().enumerate() {
                if self.status[index] == Status::Excluded {
                    continue;
                }
                let record = self.state.get(&node.id);
                for output in &node.outputs {
                    let hash = record
                        .and_then(|record| record.outputs.iter().find(|(path, _)| path == output.as_str()))
                        .map(|(_, hash)| hash);
                    let line = hash.map(|hash| outputs::manifest_line(output, hash, &node.id)).transpose()?;
                    edits.push((output.clone(), line));
                }
            }
            let on_disk = self.project.path(&manifest_path);
            // As in `finish`: the records are saved first, whatever becomes of the manifest.
            let state_saved = self.save_state();
            let in_place: Option<Vec<(u64, Vec<u8>)>> =
                edits.iter().map(|(output, line)| Some((line_of(output)?, line.clone()?))).collect();
            let patched = match in_place {
                Some(in_place) => outputs::patch_manifest_in_place(disk, &on_disk, &in_place)
                    .with_context(|| format!("{manifest_path}: cannot write")),
                None => Ok(false),
            }
            .and_then(|done| {
                if done {
                    return Ok(());
                }
                let old = disk.read(&on_disk).with_context(|| format!("{manifest_path}: cannot read"))?;
                let bytes = outputs::patch_manifest(&old, edits).ok_or_else(|| {
                    anyhow::anyhow!("{manifest_path} is not laid out as sprig writes it; `sprig clean` starts over")
                })?;
                if bytes != old {
                    disk.write_atomic(&on_disk, &bytes).with_context(|| format!("{manifest_path}: cannot write"))?;
                }
                Ok(())
            });
            let cache_saved = self.save_cache();
            state_saved.and(patched).and(cache_saved)?;
        } else {
            self.save()?;
        }
        self.drop_running_marker()
    }

    fn drop_running_marker(&mut self) -> Result<()> {
        if self.running_marker {
            self.project
                .disk()
                .remove_file(&self.project.state_dir().join(RUNNING_MARKER))
                .context("cannot remove the running marker")?;
            self.running_marker = false;
        }
        Ok(())
    }

    fn manifest_is_current(&self, path: &ProjectPath) -> bool {
        let Ok(stat) = self.project.disk().lstat(&self.project.path(path)) else { return false };
        stat.kind == FileKind::File && self.cache.get(path).is_some_and(|(sig, _)| *sig == stat.sig)
    }
}
