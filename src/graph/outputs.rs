//! The output tree as a whole: `build-out/manifest.json` and the sweep of temporary files a
//! killed build left (`sprig clean` is in [`super::clean`]).

use std::path::Path;

use anyhow::{Context, Result};
use sprig_runtime::format::ContentHash;
use sprig_runtime::format::build_manifest::{
    BUILD_MANIFEST_FORMAT, BUILD_MANIFEST_VERSION, BuildManifest, BuiltOutput,
};

use super::disk::{Disk, FileKind, cannot};
use super::paths::{self, Project, ProjectPath};
use super::plan::Graph;
use super::state::State;
use crate::fsio;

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

/// The line of `build-out/manifest.json` for one output (a path inside `build-out/`), without
/// the comma that separates lines.
pub fn manifest_line(path: &ProjectPath, hash: &super::files::Hash, node: &str) -> Result<Vec<u8>> {
    let output = BuiltOutput {
        path: path.relative().to_owned(),
        hash: ContentHash(super::files::hash_text(hash)),
        node: node.to_owned(),
    };
    Ok(serde_json::to_vec(&output)?)
}

/// `build-out/manifest.json` as [`build_manifest`] wrote it, with the lines of some outputs
/// replaced, added or (`None`) removed: the bytes [`build_manifest`] gives for the records after
/// the change, without going through every record. `None` when `old` is not laid out as
/// [`build_manifest`] writes.
pub fn patch_manifest(old: &[u8], edits: Vec<(ProjectPath, Option<Vec<u8>>)>) -> Option<Vec<u8>> {
    #[derive(serde::Deserialize)]
    struct PathOnly {
        path: String,
    }
    let lines: Vec<&[u8]> = old.split(|&byte| byte == b'\n').collect();
    let count = lines.len();
    if count < 3 || !lines[count - 1].is_empty() || lines[count - 2] != b"]}" {
        return None;
    }
    let mut body: Vec<std::borrow::Cow<'_, [u8]>> = lines[1..count - 2]
        .iter()
        .map(|line| std::borrow::Cow::Borrowed(line.strip_suffix(b",").unwrap_or(line)))
        .collect();
    let path_of = |line: &[u8]| serde_json::from_slice::<PathOnly>(line).ok().map(|found| found.path);
    for (path, line) in edits {
        let wanted = path.relative();
        // Lines are sorted by path: a binary search, parsing only the lines it visits.
        let (mut low, mut high) = (0, body.len());
        let mut found = None;
        while low < high {
            let middle = (low + high) / 2;
            let at = path_of(&body[middle])?;
            match at.as_str().cmp(wanted) {
                std::cmp::Ordering::Less => low = middle + 1,
                std::cmp::Ordering::Greater => high = middle,
                std::cmp::Ordering::Equal => {
                    found = Some(middle);
                    break;
                }
            }
        }
        match (found, line) {
            (Some(at), Some(line)) => body[at] = std::borrow::Cow::Owned(line),
            (Some(at), None) => {
                body.remove(at);
            }
            (None, Some(line)) => body.insert(low, std::borrow::Cow::Owned(line)),
            (None, None) => {}
        }
    }
    let mut bytes = Vec::with_capacity(old.len() + 256);
    bytes.extend_from_slice(lines[0]);
    bytes.push(b'\n');
    for (index, line) in body.iter().enumerate() {
        bytes.extend_from_slice(line);
        bytes.extend_from_slice(if index + 1 < body.len() { b",\n" } else { b"\n" });
    }
    bytes.extend_from_slice(b"]}\n");
    Some(bytes)
}

/// Where each output's line starts in `build-out/manifest.json` as [`build_manifest`] writes it,
/// by path inside `build-out/`.
pub fn manifest_line_starts(bytes: &[u8]) -> std::collections::HashMap<&str, u64> {
    const START: &[u8] = b"{\"path\":\"";
    let mut lines = std::collections::HashMap::new();
    let mut at = 0;
    for line in bytes.split_inclusive(|&byte| byte == b'\n') {
        if let Some(rest) = line.strip_prefix(START) {
            // A path without escapes ends at the next quote; one with escapes is parsed.
            let end = rest.iter().position(|&byte| byte == b'"' || byte == b'\\');
            if let Some(end) = end.filter(|&end| rest[end] == b'"')
                && let Ok(path) = std::str::from_utf8(&rest[..end])
            {
                lines.insert(path, at as u64);
            }
        }
        at += line.len();
    }
    lines
}

/// Rewrites lines of `build-out/manifest.json` in place: each edit is where a line starts and the
/// line it must become, of the same length and differing only in the hash. Every line is first
/// checked to be there (the same path and node, a line of its own); `Ok(false)`, with nothing
/// written, when one is not, so the caller patches the whole file instead.
pub fn patch_manifest_in_place(disk: &dyn Disk, path: &Path, edits: &[(u64, Vec<u8>)]) -> Result<bool> {
    const HASH: &[u8] = b",\"hash\":\"";
    let mut writes = Vec::new();
    for (at, line) in edits {
        let Some(hash_at) = line.windows(HASH.len()).position(|window| window == HASH) else { return Ok(false) };
        let hash_end = hash_at + HASH.len() + ContentHash::PREFIX.len() + 64;
        let start = at.saturating_sub(1);
        let old = disk.read_at(path, start, line.len() + 1 + (*at - start) as usize)?;
        let (before, old) = old.split_at((*at - start) as usize);
        let is_line_start = *at == 0 || before == b"\n";
        if !is_line_start
            || old.len() != line.len() + 1
            || !matches!(old[line.len()], b',' | b'\n')
            || old[..hash_at + HASH.len()] != line[..hash_at + HASH.len()]
            || line.len() < hash_end
            || old[hash_end..line.len()] != line[hash_end..]
        {
            return Ok(false);
        }
        if old[..line.len()] != line[..] {
            writes.push((*at, line));
        }
    }
    for (at, line) in writes {
        disk.write_at(path, at, line)?;
    }
    Ok(true)
}

/// Removes the temporary files a killed build left anywhere in `build-out/`; returns how many.
pub fn sweep_temporary_files(project: &Project) -> Result<usize> {
    let mut removed = 0;
    sweep(project.disk(), &project.output_dir(), &mut removed)?;
    Ok(removed)
}

fn sweep(disk: &dyn Disk, folder: &Path, removed: &mut usize) -> Result<()> {
    let Ok(entries) = disk.list(folder) else { return Ok(()) };
    for entry in entries {
        let path = folder.join(&entry.name);
        if entry.kind == FileKind::Folder {
            sweep(disk, &path, removed)?;
        } else if fsio::is_temporary(&entry.name.to_string_lossy()) {
            disk.remove_file(&path).with_context(cannot("remove", &path))?;
            *removed += 1;
        }
    }
    Ok(())
}
