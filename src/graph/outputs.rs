//! The output tree as a whole: `build-out/manifest.json`, and `sprig clean` (everything, or with
//! `--dead` the files no node produces any more, like ninja's `-t cleandead`).

use std::collections::HashSet;
use std::path::Path;

use anyhow::{Context, Result};
use sprig_runtime::format::ContentHash;
use sprig_runtime::format::build_manifest::{
    BUILD_MANIFEST_FORMAT, BUILD_MANIFEST_VERSION, BuildManifest, BuiltOutput,
};

use super::exec::is_temporary;
use super::kind::DynKind;
use super::lock::{self, Contention};
use super::paths::{self, Project, ProjectPath, Root};
use super::plan::Graph;
use super::state::State;

/// The bytes of `build-out/manifest.json` for the records of the graph's nodes.
pub fn build_manifest(graph: &Graph, state: &State) -> Result<Vec<u8>> {
    let mut outputs = Vec::new();
    for node in &graph.nodes {
        let Some(record) = state.get(&node.id) else { continue };
        for (path, hash) in &record.outputs {
            let Some(relative) = path.strip_prefix(paths::OUTPUT_DIR).and_then(|rest| rest.strip_prefix('/')) else {
                continue;
            };
            outputs.push(BuiltOutput {
                path: relative.to_owned(),
                hash: ContentHash(super::files::hash_text(hash)),
                node: node.id.clone(),
            });
        }
    }
    outputs.sort_by(|a, b| a.path.cmp(&b.path));
    let manifest =
        BuildManifest { format: BUILD_MANIFEST_FORMAT.into(), format_version: BUILD_MANIFEST_VERSION, outputs };
    // One output per line: small diffs between builds, and far cheaper than pretty-printing.
    let mut bytes = format!(
        "{{\"format\":{},\"format_version\":{},\"outputs\":[\n",
        serde_json::to_string(&manifest.format)?,
        manifest.format_version
    )
    .into_bytes();
    for (index, output) in manifest.outputs.iter().enumerate() {
        serde_json::to_writer(&mut bytes, output)?;
        bytes.extend_from_slice(if index + 1 < manifest.outputs.len() { b",\n" } else { b"\n" });
    }
    bytes.extend_from_slice(b"]}\n");
    Ok(bytes)
}

/// What `sprig clean` removed (or would remove).
#[derive(Debug, Default)]
pub struct Cleaned {
    pub files: Vec<String>,
}

/// Removes every output and sprig's state (the lock file stays: this run holds it).
pub fn clean_all(project: &Project, contention: Contention, dry_run: bool) -> Result<Cleaned> {
    let output = project.output_dir();
    if !output.exists() {
        return Ok(Cleaned::default());
    }
    let _lock = lock::exclusive(&project.state_dir(), contention, waiting)?;
    super::fastpath::remove(&project.state_dir());
    let mut cleaned = Cleaned::default();
    let lock_file = project.state_dir().join("lock");
    remove_tree(&output, &output, &mut |path| path != lock_file, dry_run, &mut cleaned)?;
    Ok(cleaned)
}

/// Removes files in `build-out/` that no node of the current manifest produces (temporary files
/// a killed build left included), and folders left empty. sprig's own files stay.
pub fn clean_dead(
    project: &Project,
    kinds: &[&'static dyn DynKind],
    contention: Contention,
    dry_run: bool,
) -> Result<Cleaned> {
    let graph = Graph::load(project, kinds)?;
    let output = project.output_dir();
    if !output.exists() {
        return Ok(Cleaned::default());
    }
    let _lock = lock::exclusive(&project.state_dir(), contention, waiting)?;
    if !dry_run {
        super::fastpath::remove(&project.state_dir());
    }
    let live: HashSet<std::path::PathBuf> = graph
        .nodes
        .iter()
        .flat_map(|node| node.outputs.iter())
        .chain(std::iter::once(&ProjectPath::new(Root::Output, paths::BUILD_MANIFEST)))
        .map(|path| project.path(path))
        .collect();
    let state_dir = project.state_dir();
    let mut cleaned = Cleaned::default();
    remove_tree(
        &output,
        &output,
        &mut |path| !path.starts_with(&state_dir) && !live.contains(path),
        dry_run,
        &mut cleaned,
    )?;
    Ok(cleaned)
}

fn waiting(pid: Option<u32>) {
    let who = pid.map_or_else(|| "another sprig run".to_owned(), |pid| format!("another sprig run (pid {pid})"));
    eprintln!("sprig: waiting for {who} to finish with build-out/ ...");
}

/// Removes files under `folder` for which `remove` says yes, then the folders that became empty
/// (never `top`). Symbolic links are removed as links, never followed.
fn remove_tree(
    top: &Path,
    folder: &Path,
    remove: &mut dyn FnMut(&Path) -> bool,
    dry_run: bool,
    cleaned: &mut Cleaned,
) -> Result<bool> {
    let mut entries: Vec<_> = std::fs::read_dir(folder)
        .with_context(|| format!("{}: cannot list", folder.display()))?
        .collect::<std::io::Result<_>>()
        .with_context(|| format!("{}: cannot list", folder.display()))?;
    entries.sort_by_key(|entry| entry.file_name());
    let mut empty = true;
    for entry in entries {
        let path = entry.path();
        let file_type = entry.file_type()?;
        if file_type.is_dir() {
            if remove_tree(top, &path, remove, dry_run, cleaned)? && path != top {
                if !dry_run {
                    std::fs::remove_dir(&path).with_context(|| format!("{}: cannot remove", path.display()))?;
                }
            } else {
                empty = false;
            }
        } else if remove(&path) || is_temporary(&entry.file_name().to_string_lossy()) {
            if !dry_run {
                std::fs::remove_file(&path).with_context(|| format!("{}: cannot remove", path.display()))?;
            }
            let shown = path.strip_prefix(top.parent().unwrap_or(top)).unwrap_or(&path);
            cleaned.files.push(shown.to_string_lossy().replace('\\', "/"));
        } else {
            empty = false;
        }
    }
    Ok(empty)
}
