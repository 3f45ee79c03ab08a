//! References between build outputs, resolved and kept inside the build folder.

use std::path::{Component, Path, PathBuf};

use super::error::LoadError;

/// Resolves references between build outputs. A reference is a relative path from the folder of
/// the file that holds it; it may use `..` but must stay inside the root (the build folder), so
/// that a scene can never make the runtime read outside what the pipeline wrote.
///
/// The check is made twice: lexically on the reference, and on the file actually opened
/// ([`Resolver::read`]), so that a symbolic link inside the build folder cannot lead outside it.
#[derive(Debug, Clone)]
pub struct Resolver {
    root: PathBuf,
    /// The root with every link resolved (the lexical root when it does not exist yet).
    canonical_root: PathBuf,
}

impl Resolver {
    /// A resolver for files below `root`. The root is made absolute so that every resolved path
    /// can be compared with it lexically.
    pub fn new(root: &Path) -> Result<Self, LoadError> {
        let root = normalise(&absolute(root)?);
        let canonical_root = std::fs::canonicalize(&root).unwrap_or_else(|_| root.clone());
        Ok(Self { root, canonical_root })
    }

    /// Reads the whole file `path`, refusing it unless the file opened lies inside the root once
    /// every link is followed: the opened file's identity (device and inode) must be that of the
    /// canonical path, so a link swapped between the check and the read is caught too.
    pub fn read(&self, path: &Path) -> Result<Vec<u8>, LoadError> {
        use std::io::Read;
        let mut file = std::fs::File::open(path).map_err(LoadError::io(path))?;
        let canonical = std::fs::canonicalize(path).map_err(LoadError::io(path))?;
        let leaves = || {
            LoadError::invalid(
                path,
                format!("resolves to {}, outside the build folder {}", canonical.display(), self.root.display()),
            )
        };
        if !canonical.starts_with(&self.canonical_root) {
            return Err(leaves());
        }
        if !same_file(&file.metadata().map_err(LoadError::io(path))?, &canonical) {
            return Err(LoadError::invalid(path, "changed while it was opened; not read"));
        }
        let mut bytes = Vec::new();
        file.read_to_end(&mut bytes).map_err(LoadError::io(path))?;
        Ok(bytes)
    }

    /// [`Resolver::read`], then parsed as [`crate::load::parse_json`] does.
    pub fn read_json<T: serde::de::DeserializeOwned>(
        &self,
        path: &Path,
        expected_format: &'static str,
        supported_version: u32,
    ) -> Result<T, LoadError> {
        super::json::parse_json(path, &self.read(path)?, expected_format, supported_version)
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

/// Whether the open file `opened` is the file at `canonical` now.
#[cfg(unix)]
fn same_file(opened: &std::fs::Metadata, canonical: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    std::fs::metadata(canonical).is_ok_and(|now| (now.dev(), now.ino()) == (opened.dev(), opened.ino()))
}

/// Elsewhere only the canonical path is checked.
#[cfg(not(unix))]
fn same_file(_opened: &std::fs::Metadata, _canonical: &Path) -> bool {
    true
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

#[cfg(all(test, unix))]
mod tests {
    use super::*;

    #[test]
    fn a_file_inside_reads_and_a_link_leading_outside_is_refused_though_its_name_is_inside() {
        let folder = tempfile::tempdir().expect("folder");
        let root = folder.path().join("build-out");
        std::fs::create_dir_all(root.join("sdf")).expect("root");
        std::fs::write(folder.path().join("secret.txt"), b"outside").expect("outside");
        std::fs::write(root.join("sdf/inside.json"), b"inside").expect("inside");
        std::os::unix::fs::symlink(folder.path().join("secret.txt"), root.join("sdf/leak.json")).expect("link");
        std::os::unix::fs::symlink("inside.json", root.join("sdf/alias.json")).expect("link inside");
        let resolver = Resolver::new(&root).expect("resolver");
        let from = root.join("scenes/a.scene.json");
        assert_eq!(
            resolver.read(&resolver.resolve(&from, "../sdf/inside.json").expect("inside")).expect("read"),
            b"inside"
        );
        assert_eq!(
            resolver.read(&resolver.resolve(&from, "../sdf/alias.json").expect("alias")).expect("read"),
            b"inside"
        );
        let leak = resolver.resolve(&from, "../sdf/leak.json").expect("lexically inside");
        let error = resolver.read(&leak).expect_err("the link leads outside").to_string();
        assert!(error.contains("outside the build folder"), "{error}");
        assert!(error.contains("secret.txt"), "{error}");
    }

    #[test]
    fn a_root_that_is_itself_a_link_still_reads_its_own_files() {
        let folder = tempfile::tempdir().expect("folder");
        std::fs::create_dir_all(folder.path().join("real")).expect("real");
        std::fs::write(folder.path().join("real/a.json"), b"a").expect("file");
        std::os::unix::fs::symlink(folder.path().join("real"), folder.path().join("build-out")).expect("link");
        let resolver = Resolver::new(&folder.path().join("build-out")).expect("resolver");
        assert_eq!(resolver.read(&folder.path().join("build-out/a.json")).expect("read"), b"a");
    }
}
