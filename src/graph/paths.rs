//! The project layout (`assets-src/`, `build-out/`) and path safety: every path the graph reads or
//! writes is a normalised relative path inside one of the two trees, and nothing a manifest says
//! can lead outside them, whether by `..`, an absolute path or a symbolic link.

use std::collections::HashMap;
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::Result;

use super::disk::real::RealDisk;
use super::disk::{Disk, FileKind};

/// Folder of the artist-authored sources, relative to the project root.
pub const SOURCE_DIR: &str = "assets-src";
/// Folder of everything sprig builds, relative to the project root.
pub const OUTPUT_DIR: &str = "build-out";
/// sprig's own files inside `build-out/` (state, stat cache, lock); never an output.
pub const STATE_DIR: &str = ".sprig";
/// The build manifest for CI diffing, inside `build-out/`.
pub const BUILD_MANIFEST: &str = "manifest.json";
/// [`BUILD_MANIFEST`] as a project path.
pub const OUTPUT_DIR_MANIFEST: &str = "build-out/manifest.json";

/// Which tree a [`ProjectPath`] lies in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Root {
    Source,
    Output,
}

impl Root {
    pub fn dir_name(self) -> &'static str {
        match self {
            Root::Source => SOURCE_DIR,
            Root::Output => OUTPUT_DIR,
        }
    }
}

/// A file in `assets-src/` or `build-out/`, written as the project-relative path with `/`
/// separators (`assets-src/masks/terrain.tga`). This text is what keys, the state file, messages
/// and `build-out/manifest.json` use, so it never holds anything machine-specific.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ProjectPath(Box<str>);

impl ProjectPath {
    /// Joins a normalised path relative to `root` (see [`normalise`]).
    pub fn new(root: Root, relative: &str) -> Self {
        Self(format!("{}/{relative}", root.dir_name()).into_boxed_str())
    }

    /// Rebuilds a path from its text, as stored in the state file or a cache; `None` when the text
    /// is not a normalised path inside one of the two trees.
    pub fn parse(text: &str) -> Option<Self> {
        let (head, rest) = text.split_once('/')?;
        let root = match head {
            SOURCE_DIR => Root::Source,
            OUTPUT_DIR => Root::Output,
            _ => return None,
        };
        (normalise("", rest).ok()? == rest).then(|| Self::new(root, rest))
    }

    /// Rebuilds a path from sprig's own checksummed files, checking only the tree prefix (the text
    /// was a [`ProjectPath`] when it was written).
    pub fn from_stored(text: &str) -> Option<Self> {
        let ok = [SOURCE_DIR, OUTPUT_DIR]
            .iter()
            .any(|root| text.strip_prefix(root).is_some_and(|rest| rest.starts_with('/')));
        ok.then(|| Self(text.into()))
    }

    pub fn as_str(&self) -> &str {
        &self.0
    }

    pub fn root(&self) -> Root {
        if self.0.starts_with(SOURCE_DIR) { Root::Source } else { Root::Output }
    }

    /// The path inside its tree (`masks/terrain.tga`).
    pub fn relative(&self) -> &str {
        &self.0[self.root().dir_name().len() + 1..]
    }

    /// The folder part of [`Self::relative`], `""` at the top of the tree.
    pub fn relative_folder(&self) -> &str {
        self.relative().rsplit_once('/').map_or("", |(folder, _)| folder)
    }

    pub fn file_name(&self) -> &str {
        self.0.rsplit_once('/').map_or(&self.0, |(_, name)| name)
    }

    /// Where the file is on disk under the project root.
    pub fn on_disk(&self, project_root: &Path) -> PathBuf {
        project_root.join(&*self.0)
    }
}

// Hash and Eq of a ProjectPath are those of its text, so maps keyed by paths can be searched by &str.
impl std::borrow::Borrow<str> for ProjectPath {
    fn borrow(&self) -> &str {
        &self.0
    }
}

impl fmt::Display for ProjectPath {
    fn fmt(&self, formatter: &mut fmt::Formatter<'_>) -> fmt::Result {
        formatter.write_str(&self.0)
    }
}

/// Why a path written in a manifest was refused.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PathError {
    Empty,
    Absolute,
    Backslash,
    NulByte,
    /// `..` climbs above the top of the tree.
    Escapes,
}

impl fmt::Display for PathError {
    fn fmt(&self, formatter: &mut fmt::Formatter<'_>) -> fmt::Result {
        formatter.write_str(match self {
            PathError::Empty => "the path is empty",
            PathError::Absolute => "absolute paths are not allowed; write the path relative to the manifest's folder",
            PathError::Backslash => "use / to separate folders, not \\",
            PathError::NulByte => "the path contains a NUL byte",
            PathError::Escapes => "the path leaves assets-src/ through ..",
        })
    }
}

/// Resolves `written` (a path from a manifest, relative to the folder `base`, itself relative to the
/// tree's top) lexically into a normalised path relative to the tree's top: no `.`, no `..`, no empty
/// components. `..` may climb inside the tree but never above its top.
pub fn normalise(base: &str, written: &str) -> Result<String, PathError> {
    if written.is_empty() {
        return Err(PathError::Empty);
    }
    if written.contains('\0') {
        return Err(PathError::NulByte);
    }
    if written.contains('\\') {
        return Err(PathError::Backslash);
    }
    let looks_like_drive =
        written.len() >= 2 && written.as_bytes()[1] == b':' && written.as_bytes()[0].is_ascii_alphabetic();
    if written.starts_with('/') || looks_like_drive || Path::new(written).is_absolute() {
        return Err(PathError::Absolute);
    }
    let mut parts: Vec<&str> = base.split('/').filter(|part| !part.is_empty() && *part != ".").collect();
    for part in written.split('/') {
        match part {
            "" | "." => {}
            ".." => {
                parts.pop().ok_or(PathError::Escapes)?;
            }
            other => parts.push(other),
        }
    }
    if parts.is_empty() {
        return Err(PathError::Empty);
    }
    Ok(parts.join("/"))
}

/// The path of `to` relative to the folder of `from` (both in the same tree), as a built file
/// that names another one writes it: `scenes/meadow.json` to `sdf/hills.dds` is `../sdf/hills.dds`.
pub fn relative_from(from: &ProjectPath, to: &ProjectPath) -> String {
    let from_folder: Vec<&str> = from.relative_folder().split('/').filter(|part| !part.is_empty()).collect();
    let target: Vec<&str> = to.relative().split('/').collect();
    let common = from_folder.iter().zip(&target).take_while(|(a, b)| a == b).count().min(target.len() - 1);
    let mut parts: Vec<&str> = vec![".."; from_folder.len() - common];
    parts.extend(&target[common..]);
    parts.join("/")
}

/// The project: the folder holding `assets-src/` and `build-out/`, on the disk every file of the
/// run is read from and written to.
#[derive(Debug, Clone)]
pub struct Project {
    pub root: PathBuf,
    /// Canonical `assets-src/`: a file resolves inside the tree when its canonical path starts here.
    source_canonical: PathBuf,
    disk: Arc<dyn Disk>,
}

impl Project {
    /// Opens the project at `root` on the machine's file system (see [`Project::open_on`]).
    pub fn open(root: &Path) -> Result<Self> {
        Self::open_on(Arc::new(RealDisk), root)
    }

    /// Opens the project at `root` on `disk`; `assets-src/` must exist. `build-out/` may not exist
    /// yet; when it does, it must not lie inside `assets-src/` (sprig never writes there).
    pub fn open_on(disk: Arc<dyn Disk>, root: &Path) -> Result<Self> {
        let source = root.join(SOURCE_DIR);
        let source_canonical = disk.canonicalize(&source).map_err(|error| {
            crate::error::input_error(format!(
                "{}: cannot open the sources folder ({error}); run sprig in a project folder or pass -C DIR",
                source.display()
            ))
        })?;
        if !disk.stat(&source_canonical).is_ok_and(|stat| stat.kind == FileKind::Folder) {
            return Err(crate::error::input_error(format!("{}: not a folder", source.display())));
        }
        if let Ok(output) = disk.canonicalize(&root.join(OUTPUT_DIR))
            && output.starts_with(&source_canonical)
        {
            return Err(crate::error::input_error(format!(
                "{OUTPUT_DIR}/ resolves to {}, inside {SOURCE_DIR}/; sprig never writes into its sources",
                output.display()
            )));
        }
        Ok(Self { root: root.to_path_buf(), source_canonical, disk })
    }

    /// The disk the project is on.
    pub fn disk(&self) -> &dyn Disk {
        &*self.disk
    }

    pub fn source_dir(&self) -> PathBuf {
        self.root.join(SOURCE_DIR)
    }

    pub fn output_dir(&self) -> PathBuf {
        self.root.join(OUTPUT_DIR)
    }

    /// The bytes of `path`, read from one open of it that is checked to be a regular file inside
    /// its tree (see [`Disk::read_inside`]): what a node reads, so that a source swapped for a link
    /// after planning cannot bring in a file from outside.
    pub fn read_inside(&self, path: &ProjectPath) -> anyhow::Result<Vec<u8>> {
        let tree = match path.root() {
            Root::Source => self.source_canonical.clone(),
            Root::Output => self.disk.canonicalize(&self.output_dir())?,
        };
        self.disk.read_inside(&self.path(path), &tree).map_err(|error| {
            if error.kind() == std::io::ErrorKind::PermissionDenied {
                anyhow::anyhow!("{path}: refused: {error}")
            } else {
                anyhow::anyhow!("{path}: cannot read: {error}")
            }
        })
    }

    /// `Ok` when `path` resolves (through any link) to a file inside its tree.
    pub fn check_inside(&self, path: &ProjectPath) -> Result<(), String> {
        let canonical = self.disk.canonicalize(&self.path(path)).map_err(|error| format!("{path}: {error}"))?;
        let inside = match path.root() {
            Root::Source => canonical.starts_with(&self.source_canonical),
            Root::Output => self.disk.canonicalize(&self.output_dir()).is_ok_and(|root| canonical.starts_with(root)),
        };
        if inside {
            Ok(())
        } else {
            Err(format!("{path} resolves to {}, outside {}/", canonical.display(), path.root().dir_name()))
        }
    }

    pub fn state_dir(&self) -> PathBuf {
        self.output_dir().join(STATE_DIR)
    }

    /// Where unfinished multi-file commits keep their journals (see [`super::disk::Disk::write_together`]).
    pub fn commit_journals(&self) -> PathBuf {
        self.state_dir().join("commits")
    }

    pub fn path(&self, path: &ProjectPath) -> PathBuf {
        path.on_disk(&self.root)
    }
}

/// Checks that folders resolve inside their tree, remembering each folder's answer: symbolic links
/// are allowed only while they stay inside `assets-src/` (for sources) or `build-out/` (for outputs).
#[derive(Debug)]
pub struct ContainmentCheck {
    disk: Arc<dyn Disk>,
    project_root: PathBuf,
    source_root: PathBuf,
    output_root: Option<PathBuf>,
    folders: HashMap<(Root, String), Result<(), String>>,
}

impl ContainmentCheck {
    pub fn new(project: &Project) -> Self {
        let output_root = project.disk.canonicalize(&project.output_dir()).ok();
        Self {
            disk: project.disk.clone(),
            project_root: project.root.clone(),
            source_root: project.source_canonical.clone(),
            output_root,
            folders: HashMap::new(),
        }
    }

    /// `Ok` when the folder of `path` (if it exists) resolves inside `path`'s tree.
    pub fn folder_of(&mut self, path: &ProjectPath) -> Result<(), String> {
        let key = (path.root(), path.relative_folder().to_owned());
        if let Some(answer) = self.folders.get(&key) {
            return answer.clone();
        }
        let folder = self.project_root.join(path.root().dir_name()).join(&key.1);
        let answer = match self.disk.canonicalize(&folder) {
            Ok(canonical) => self.inside(path.root(), &canonical).then_some(()).ok_or_else(|| {
                format!(
                    "{}/{}/ resolves to {}, outside {}/",
                    path.root().dir_name(),
                    key.1,
                    canonical.display(),
                    path.root().dir_name()
                )
            }),
            // A folder that does not exist yet is created by sprig inside the tree.
            Err(_) => Ok(()),
        };
        self.folders.insert(key, answer.clone());
        answer
    }

    /// `Ok` when the symbolic link at `path` resolves to a file inside `path`'s tree.
    pub fn link(&self, path: &ProjectPath) -> Result<(), String> {
        let on_disk = path.on_disk(&self.project_root);
        match self.disk.canonicalize(&on_disk) {
            Ok(target) if self.inside(path.root(), &target) => Ok(()),
            Ok(target) => Err(format!(
                "{path} is a symbolic link to {}, outside {}/; sprig reads and writes only inside its two folders",
                target.display(),
                path.root().dir_name()
            )),
            Err(error) => Err(format!("{path} is a symbolic link that does not resolve ({error})")),
        }
    }

    fn inside(&self, root: Root, canonical: &Path) -> bool {
        match root {
            Root::Source => canonical.starts_with(&self.source_root),
            Root::Output => self.output_root.as_ref().is_some_and(|output| canonical.starts_with(output)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normalise_resolves_dots_inside_the_tree() {
        assert_eq!(normalise("plants/fern", "stem.tga"), Ok("plants/fern/stem.tga".into()));
        assert_eq!(normalise("plants/fern", "../shared/./bark.tga"), Ok("plants/shared/bark.tga".into()));
        assert_eq!(normalise("", "masks//terrain.tga"), Ok("masks/terrain.tga".into()));
    }

    #[test]
    fn normalise_refuses_every_way_out() {
        assert_eq!(normalise("plants", "../../etc/passwd"), Err(PathError::Escapes));
        assert_eq!(normalise("", ".."), Err(PathError::Escapes));
        assert_eq!(normalise("", "/etc/passwd"), Err(PathError::Absolute));
        assert_eq!(normalise("", "C:/Windows"), Err(PathError::Absolute));
        assert_eq!(normalise("", "masks\\a.tga"), Err(PathError::Backslash));
        assert_eq!(normalise("", ""), Err(PathError::Empty));
        assert_eq!(normalise("masks", "."), Ok("masks".into()));
        assert_eq!(normalise("", "a\0b"), Err(PathError::NulByte));
    }

    #[test]
    fn relative_paths_climb_to_the_common_folder() {
        let scene = ProjectPath::new(Root::Output, "scenes/meadow.json");
        assert_eq!(relative_from(&scene, &ProjectPath::new(Root::Output, "sdf/hills.dds")), "../sdf/hills.dds");
        assert_eq!(relative_from(&scene, &ProjectPath::new(Root::Output, "scenes/other.json")), "other.json");
        let top = ProjectPath::new(Root::Output, "a.json");
        assert_eq!(relative_from(&top, &ProjectPath::new(Root::Output, "x/y.json")), "x/y.json");
        let deep = ProjectPath::new(Root::Output, "plants/fern/fern.json");
        assert_eq!(
            relative_from(&deep, &ProjectPath::new(Root::Output, "plants/parts/stem.json")),
            "../parts/stem.json"
        );
    }

    #[test]
    fn project_paths_round_trip_through_their_text() {
        let path = ProjectPath::new(Root::Output, "sdf/terrain.tga");
        assert_eq!(path.as_str(), "build-out/sdf/terrain.tga");
        assert_eq!(path.root(), Root::Output);
        assert_eq!(path.relative(), "sdf/terrain.tga");
        assert_eq!(path.relative_folder(), "sdf");
        assert_eq!(path.file_name(), "terrain.tga");
        assert_eq!(ProjectPath::parse(path.as_str()), Some(path));
        assert_eq!(ProjectPath::parse("build-out/../x"), None);
        assert_eq!(ProjectPath::parse("elsewhere/x"), None);
    }
}
