//! `sprig clean`: everything sprig wrote, or with `--dead` the files no node produces any more
//! (like ninja's `-t cleandead`); only files the state or `build-out/manifest.json` records as
//! sprig's own, never a file sprig did not write.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use sprig_runtime::format::build_manifest::BuildManifest;

use super::disk::{Disk, FileKind, cannot};
use super::kind::DynKind;
use super::lock::{self, Contention};
use super::paths::{self, Project, ProjectPath, Root};
use super::plan::Graph;
use super::report::Reporter;
use super::state::State;
use crate::fsio;

/// What `sprig clean` removed (or would remove), and the files it left because sprig did not
/// write them.
#[derive(Debug, Default)]
pub struct Cleaned {
    pub files: Vec<String>,
    pub kept: Vec<String>,
}

/// Removes every file sprig wrote (the outputs its state or `build-out/manifest.json` records,
/// its temporary files, its own files in `.sprig/` but the lock this run holds), and the folders
/// left empty. Files sprig did not write stay, and are listed in [`Cleaned::kept`].
pub fn clean_all(project: &Project, contention: Contention, reporter: &Reporter, dry_run: bool) -> Result<Cleaned> {
    let output = project.output_dir();
    if !output_present(project)? {
        return Ok(Cleaned::default());
    }
    let _lock = lock::exclusive(project, contention, reporter)?;
    let owned = recorded_outputs(project);
    super::fastpath::remove(project);
    let mut cleaned = Cleaned::default();
    let state_dir = project.state_dir();
    let lock_file = state_dir.join("lock");
    remove_tree(
        project.disk(),
        &output,
        &output,
        &mut |path| path != lock_file && (path.starts_with(&state_dir) || owned.contains(path)),
        dry_run,
        &mut cleaned,
    )?;
    cleaned.kept.retain(|shown| project.root.join(shown) != lock_file);
    Ok(cleaned)
}

/// Removes the files sprig wrote (recorded as [`clean_all`] says) that no node of the current
/// manifest produces any more, temporary files a killed build left, and folders left empty.
/// sprig's own files and every file sprig did not write stay.
pub fn clean_dead(
    project: &Project,
    kinds: &[&'static dyn DynKind],
    contention: Contention,
    reporter: &Reporter,
    dry_run: bool,
) -> Result<Cleaned> {
    let graph = Graph::load(project, kinds)?;
    let output = project.output_dir();
    if !output_present(project)? {
        return Ok(Cleaned::default());
    }
    let _lock = lock::exclusive(project, contention, reporter)?;
    if !dry_run {
        super::fastpath::remove(project);
    }
    let live: HashSet<PathBuf> = graph
        .nodes
        .iter()
        .flat_map(|node| node.outputs.iter())
        .chain(std::iter::once(&ProjectPath::new(Root::Output, paths::BUILD_MANIFEST)))
        .map(|path| project.path(path))
        .collect();
    let owned = recorded_outputs(project);
    let state_dir = project.state_dir();
    let mut cleaned = Cleaned::default();
    remove_tree(
        project.disk(),
        &output,
        &output,
        &mut |path| !path.starts_with(&state_dir) && owned.contains(path) && !live.contains(path),
        dry_run,
        &mut cleaned,
    )?;
    // sprig's own live files are not news; only what it never wrote is reported as kept.
    cleaned.kept.retain(|shown| {
        let path = project.root.join(shown);
        !live.contains(&path) && !owned.contains(&path) && !path.starts_with(&state_dir)
    });
    Ok(cleaned)
}

/// Whether `build-out/` exists; refused when it is a symbolic link (cleaning through it would
/// delete in the link's target).
fn output_present(project: &Project) -> Result<bool> {
    let output = project.output_dir();
    match project.disk().lstat(&output) {
        Err(_) => Ok(false),
        Ok(stat) if stat.kind == FileKind::Link => Err(crate::error::input_error(format!(
            "{}: is a symbolic link; sprig clean removes nothing through a link (remove the link, or clean the \
             project whose {} it is)",
            output.display(),
            paths::OUTPUT_DIR
        ))),
        Ok(_) => Ok(true),
    }
}

/// Every file sprig records as its own output: the outputs of the state's records and of
/// `build-out/manifest.json` (either may be missing or unreadable; the union is used), and the
/// manifest itself.
fn recorded_outputs(project: &Project) -> HashSet<PathBuf> {
    let output = project.output_dir();
    let mut owned: HashSet<PathBuf> = State::load(project)
        .0
        .records()
        .flat_map(|(_, record)| record.outputs.iter())
        .filter_map(|(path, _)| ProjectPath::from_stored(path))
        .filter(|path| path.root() == Root::Output)
        .map(|path| project.path(&path))
        .collect();
    let manifest = output.join(paths::BUILD_MANIFEST);
    if let Ok(bytes) = project.disk().read(&manifest)
        && let Ok(built) = serde_json::from_slice::<BuildManifest>(&bytes)
    {
        // Paths as the manifest lists them; one that is not a plain relative path is ignored.
        owned.extend(
            built
                .outputs
                .iter()
                .filter_map(|output| paths::normalise("", &output.path).ok())
                .map(|relative| output.join(relative)),
        );
        owned.insert(manifest);
    }
    owned
}

/// Removes files under `folder` for which `remove` says yes, then the folders that became empty
/// (never `top`). Symbolic links are removed as links, never followed.
fn remove_tree(
    disk: &dyn Disk,
    top: &Path,
    folder: &Path,
    remove: &mut dyn FnMut(&Path) -> bool,
    dry_run: bool,
    cleaned: &mut Cleaned,
) -> Result<bool> {
    let mut entries = disk.list(folder).with_context(cannot("list", folder))?;
    entries.sort_by(|a, b| a.name.cmp(&b.name));
    let mut empty = true;
    for entry in entries {
        let path = folder.join(&entry.name);
        if entry.kind == FileKind::Folder {
            if remove_tree(disk, top, &path, remove, dry_run, cleaned)? && path != top {
                if !dry_run {
                    disk.remove_dir(&path).with_context(cannot("remove", &path))?;
                }
            } else {
                empty = false;
            }
        } else {
            let shown = path.strip_prefix(top.parent().unwrap_or(top)).unwrap_or(&path);
            let shown = shown.to_string_lossy().replace('\\', "/");
            if remove(&path) || fsio::is_temporary(&entry.name.to_string_lossy()) {
                if !dry_run {
                    disk.remove_file(&path).with_context(cannot("remove", &path))?;
                }
                cleaned.files.push(shown);
            } else {
                cleaned.kept.push(shown);
                empty = false;
            }
        }
    }
    Ok(empty)
}
