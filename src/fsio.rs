//! The one place stage outputs are written: every file goes to a temporary file in its destination
//! folder and is renamed into place, so a reader (or a later build) never sees a half-written file.

use std::fs;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

/// Temporary files are named `.NAME.RANDOM.tmp~`: hidden, and never a name sprig gives an output.
const TEMPORARY_SUFFIX: &str = ".tmp~";

/// Whether `name` is one of the temporary files [`StagedOutputs`] writes (a killed build may
/// leave some behind).
pub fn is_temporary(name: &str) -> bool {
    name.starts_with('.') && name.ends_with(TEMPORARY_SUFFIX)
}

/// A set of outputs written to temporary files first and renamed into place together by
/// [`StagedOutputs::commit`]. Dropping it without committing deletes the temporary files.
#[derive(Debug, Default)]
pub struct StagedOutputs {
    staged: Vec<(tempfile::TempPath, PathBuf)>,
}

impl StagedOutputs {
    pub fn new() -> Self {
        Self::default()
    }

    /// Writes `bytes` to a temporary file beside `destination`.
    pub fn stage(&mut self, destination: &Path, bytes: &[u8]) -> Result<()> {
        let folder = destination.parent().filter(|parent| !parent.as_os_str().is_empty()).unwrap_or(Path::new("."));
        fs::create_dir_all(folder).with_context(|| format!("{}: cannot create the folder", folder.display()))?;
        let file_name = destination.file_name().map(|name| name.to_string_lossy().into_owned()).unwrap_or_default();
        let prefix = format!(".{file_name}.");
        let mut builder = tempfile::Builder::new();
        builder.prefix(&prefix).suffix(TEMPORARY_SUFFIX);
        #[cfg(unix)]
        builder.permissions(output_permissions());
        let mut file = builder
            .tempfile_in(folder)
            .with_context(|| format!("{}: cannot create a temporary file", folder.display()))?;
        file.write_all(bytes).with_context(|| format!("{}: cannot write", destination.display()))?;
        self.staged.push((file.into_temp_path(), destination.to_path_buf()));
        Ok(())
    }

    /// Renames every staged file into place, in the order they were staged.
    pub fn commit(self) -> Result<Vec<PathBuf>> {
        let mut written = Vec::with_capacity(self.staged.len());
        self.commit_each(|destination| written.push(destination.to_path_buf()))?;
        Ok(written)
    }

    /// The staged files (each deleted when dropped unless persisted) with their destinations, in
    /// the order they were staged, for a caller that renames them itself.
    pub fn into_parts(self) -> Vec<(tempfile::TempPath, PathBuf)> {
        self.staged
    }

    /// [`Self::commit`], calling `renamed` after each file is in place.
    pub fn commit_each(self, mut renamed: impl FnMut(&Path)) -> Result<()> {
        for (temporary, destination) in self.staged {
            temporary
                .persist(&destination)
                .with_context(|| format!("{}: cannot move the finished file into place", destination.display()))?;
            renamed(&destination);
        }
        Ok(())
    }
}

/// The whole of the file at `path`, in one read into a buffer of its size, on huge pages when it
/// is large ([`crate::huge_pages`]: a 16 MiB source costs 8 page faults instead of 4,096). A file
/// that changes size while it is read is read again as `fs::read` does.
pub fn read_whole(path: &Path) -> std::io::Result<Vec<u8>> {
    let mut file = fs::File::open(path)?;
    if let Ok(size) = usize::try_from(file.metadata()?.len()) {
        let mut buffer = crate::huge_pages::zeroed(size);
        if file.read_exact(&mut buffer).is_ok() && file.read(&mut [0; 1])? == 0 {
            return Ok(buffer);
        }
    }
    fs::read(path)
}

/// Outputs are ordinary files (tempfile would make them owner-only).
#[cfg(unix)]
fn output_permissions() -> fs::Permissions {
    use std::os::unix::fs::PermissionsExt;
    fs::Permissions::from_mode(0o644)
}

/// Writes one file atomically.
pub fn write_atomic(destination: &Path, bytes: &[u8]) -> Result<()> {
    let mut staged = StagedOutputs::new();
    staged.stage(destination, bytes)?;
    staged.commit().map(drop)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uncommitted_outputs_leave_nothing_behind() {
        let folder = tempfile::tempdir().expect("temp dir");
        let destination = folder.path().join("field.tga");
        {
            let mut staged = StagedOutputs::new();
            staged.stage(&destination, b"half").expect("stage");
        }
        assert_eq!(fs::read_dir(folder.path()).expect("list").count(), 0);
    }

    #[test]
    fn a_whole_file_reads_back_as_written_at_every_size() {
        let folder = tempfile::tempdir().expect("temp dir");
        let path = folder.path().join("source.bin");
        for size in [0, 1, 4095, 4096, 5 << 20] {
            let bytes: Vec<u8> = (0..size).map(|index| (index * 7 % 253) as u8).collect();
            fs::write(&path, &bytes).expect("write");
            assert!(*read_whole(&path).expect("read") == *bytes, "{size} bytes");
        }
        assert!(read_whole(&folder.path().join("missing")).is_err());
    }

    #[test]
    fn committed_outputs_replace_old_files() {
        let folder = tempfile::tempdir().expect("temp dir");
        let destination = folder.path().join("a.bin");
        fs::write(&destination, b"old").expect("write");
        write_atomic(&destination, b"new").expect("atomic write");
        assert_eq!(fs::read(&destination).expect("read"), b"new");
        assert_eq!(fs::read_dir(folder.path()).expect("list").count(), 1);
    }
}
