//! References between build outputs, resolved and kept inside the build folder.

use std::path::{Component, Path, PathBuf};

use super::error::LoadError;

/// Resolves references between build outputs. A reference is a relative path from the folder of
/// the file that holds it; it may use `..` but must stay inside the root (the build folder), so
/// that a scene can never make the runtime read outside what the pipeline wrote.
#[derive(Debug, Clone)]
pub struct Resolver {
    root: PathBuf,
}

impl Resolver {
    /// A resolver for files below `root`. The root is made absolute so that every resolved path
    /// can be compared with it lexically.
    pub fn new(root: &Path) -> Result<Self, LoadError> {
        let root = absolute(root)?;
        Ok(Self { root: normalise(&root) })
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    /// `reference` relative to the folder of `from`.
    pub fn resolve(&self, from: &Path, reference: &str) -> Result<PathBuf, LoadError> {
        let relative = Path::new(reference);
        if reference.is_empty() || relative.components().any(|c| matches!(c, Component::RootDir | Component::Prefix(_)))
        {
            return Err(LoadError::invalid(from, format!("{reference:?} must be a relative path")));
        }
        let folder = from.parent().unwrap_or(Path::new(""));
        let joined = std::path::absolute(folder.join(relative)).map_err(LoadError::io(from))?;
        let resolved = normalise(&joined);
        if !resolved.starts_with(&self.root) {
            return Err(LoadError::invalid(
                from,
                format!("{reference:?} leaves the build folder {}", self.root.display()),
            ));
        }
        Ok(resolved)
    }
}

/// Removes `.` and resolves `..` lexically (a `..` at the root stays at the root).
fn normalise(path: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for component in path.components() {
        match component {
            Component::CurDir => {}
            Component::ParentDir => {
                out.pop();
            }
            other => out.push(other),
        }
    }
    out
}

/// The folder a file's references are relative to (`.` for a bare file name).
pub(super) fn folder_of(path: &Path) -> &Path {
    path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."))
}

/// `path` made absolute, lexically (without touching the file system beyond the working folder).
pub(super) fn absolute(path: &Path) -> Result<PathBuf, LoadError> {
    std::path::absolute(path).map_err(LoadError::io(path))
}
