//! The graph's file system behind one seam, as ninja keeps its own behind `DiskInterface`: every
//! read, stat, listing, write, rename, removal and lock a build makes goes through a [`Disk`].
//! [`real::RealDisk`] is the machine's file system (outputs are written atomically through
//! [`crate::fsio`], and the crash tests' fault injection counts its durable steps);
//! [`memory::MemoryDisk`] is a tree in memory, so the engine's unit tests run without temporary folders. The disk knows
//! nothing of projects: it takes and gives plain paths, and [`super::paths::Project`] holds the one
//! a run uses.

mod commit;
mod fault;
pub mod memory;
pub mod real;

use std::ffi::OsString;
use std::fmt;
use std::io;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

use serde::{Deserialize, Serialize};

/// The file system a run reads and writes.
pub trait Disk: Send + Sync + fmt::Debug {
    /// A file's bytes.
    fn read(&self, path: &Path) -> io::Result<Vec<u8>>;

    /// A file's bytes from one open of `path` that is checked before reading: it must be a
    /// regular file, and its canonical path must lie under `tree` (a canonical folder) and name
    /// the very file that was opened, so a link swapped in after any earlier check cannot make
    /// the read leave the tree. An error of kind `PermissionDenied` says which check failed.
    fn read_inside(&self, path: &Path, tree: &Path) -> io::Result<Vec<u8>>;

    /// A file's bytes, handed to `each` in pieces (for hashing large files without holding them).
    fn read_chunks(&self, path: &Path, each: &mut dyn FnMut(&[u8])) -> io::Result<()>;

    /// What `path` is, following symbolic links.
    fn stat(&self, path: &Path) -> io::Result<Stat>;

    /// What `path` is, a symbolic link itself included (lstat).
    fn lstat(&self, path: &Path) -> io::Result<Stat>;

    /// Whether a folder's signature moves whenever an entry is created, removed or renamed in it,
    /// as on every real file system ([`super::discovery`] relies on it); the memory disk's
    /// folders carry no stamps.
    fn stamps_folders(&self) -> bool {
        false
    }

    /// [`Disk::lstat`] of each of `names` inside `folder`, in order. The real disk opens the
    /// folder once and stats each name from it, which saves the kernel walking the whole path
    /// for every file (a third of a no-op's time).
    fn lstat_in(&self, folder: &Path, names: &[&str]) -> Vec<io::Result<Stat>> {
        names.iter().map(|name| self.lstat(&folder.join(name))).collect()
    }

    /// The absolute path with every link and `.`/`..` resolved; the file must exist.
    fn canonicalize(&self, path: &Path) -> io::Result<PathBuf>;

    /// The entries of a folder, in no particular order; links are listed as links.
    fn list(&self, folder: &Path) -> io::Result<Vec<DirEntry>>;

    fn create_dir_all(&self, folder: &Path) -> io::Result<()>;

    /// Replaces one file atomically (a temporary file beside it, renamed into place), creating its
    /// folder. One durable step.
    fn write_atomic(&self, path: &Path, bytes: &[u8]) -> anyhow::Result<()>;

    /// Replaces every file or none: each is staged to a temporary file beside it, then all are
    /// renamed into place with the old files kept aside until the last rename succeeded; a
    /// failure midway puts the old files back. `journal` is the folder where a commit of several
    /// files records what a killed run must roll back ([`Disk::recover_commits`]); files that had
    /// no old version need none (nothing vouches for a node's outputs before its record is saved).
    /// Returns the signature of each file as placed, in order. A durable step per file staged,
    /// the journal, per old file set aside, per file renamed, and the commit.
    fn write_together(&self, files: &[(PathBuf, &[u8])], journal: &Path) -> anyhow::Result<Vec<FileSig>>;

    /// [`Disk::write_together`] of files whose bytes `fill` writes (`fill(index, writer)` for
    /// file `index` of `paths`, possibly on threads of their own), so that a download goes to its
    /// file as it arrives rather than through memory. When `fill` fails on any file, none is
    /// placed and the first failure (in order) is returned; bytes it did not finish are never
    /// under a name (the real disk fills a new file before it has one, and a replacing one in
    /// memory first).
    fn write_together_from(&self, paths: &[PathBuf], fill: &Fill<'_>, journal: &Path) -> anyhow::Result<Vec<FileSig>> {
        let mut contents = Vec::with_capacity(paths.len());
        for index in 0..paths.len() {
            let mut bytes = Vec::new();
            fill(index, &mut bytes)?;
            contents.push(bytes);
        }
        let files: Vec<(PathBuf, &[u8])> = paths.iter().cloned().zip(contents.iter().map(Vec::as_slice)).collect();
        self.write_together(&files, journal)
    }

    /// Rolls back the commits of [`Disk::write_together`] that a killed run left unfinished, from
    /// their journals in `journal`: every destination gets its old file back. Returns how many
    /// destinations were rolled back. Run before temporary files are swept (the backups are
    /// temporary files).
    fn recover_commits(&self, journal: &Path) -> anyhow::Result<usize>;

    /// Writes `bytes` at offset `at` of the file (created if missing), cutting off whatever came
    /// after `at` first (the torn tail of an append a kill interrupted). Not atomic: readers must
    /// recognise a torn write, as the state log's checksummed records do. Two durable steps: half
    /// of the bytes written, all of them written.
    fn append(&self, path: &Path, at: u64, bytes: &[u8]) -> anyhow::Result<()>;

    /// Overwrites bytes of an existing file from offset `at` (which with `bytes` must lie inside
    /// it), in place: the inode stays. Not atomic: readers must not trust the file while it may
    /// be half patched, as the fast path's seal arranges. One durable step.
    fn write_at(&self, path: &Path, at: u64, bytes: &[u8]) -> anyhow::Result<()>;

    /// `len` bytes of a file from offset `at` (fewer at its end).
    fn read_at(&self, path: &Path, at: u64, len: usize) -> io::Result<Vec<u8>> {
        let bytes = self.read(path)?;
        let start = (at as usize).min(bytes.len());
        Ok(bytes[start..(start + len).min(bytes.len())].to_vec())
    }

    fn remove_file(&self, path: &Path) -> io::Result<()>;

    /// Removes an empty folder.
    fn remove_dir(&self, path: &Path) -> io::Result<()>;

    /// Takes the exclusive advisory lock on the file `path` (created if needed; its folder must
    /// exist) and writes this process's id into it. When another process holds the lock, `wait`
    /// gets that holder's pid (when the file says it) before this blocks; an error from `wait`
    /// is returned instead of blocking. A durable step.
    fn lock_exclusive(
        &self,
        path: &Path,
        wait: &mut dyn FnMut(Option<u32>) -> anyhow::Result<()>,
    ) -> anyhow::Result<Held>;

    /// Takes a shared lock on `path` like [`Disk::lock_exclusive`], if the file exists (`None`
    /// when it does not: nothing is created).
    fn lock_shared(
        &self,
        path: &Path,
        wait: &mut dyn FnMut(Option<u32>) -> anyhow::Result<()>,
    ) -> anyhow::Result<Option<Held>>;

    /// Whether something is at `path` (following links, as [`Path::exists`] does).
    fn exists(&self, path: &Path) -> bool {
        self.stat(path).is_ok()
    }

    /// A file's bytes as UTF-8 text.
    fn read_to_string(&self, path: &Path) -> io::Result<String> {
        String::from_utf8(self.read(path)?)
            .map_err(|_| io::Error::new(io::ErrorKind::InvalidData, "stream did not contain valid UTF-8"))
    }
}

/// Writes the bytes of file `index` of a [`Disk::write_together_from`] to the writer given.
pub type Fill<'a> = dyn Fn(usize, &mut dyn io::Write) -> anyhow::Result<()> + Sync + 'a;

/// The context of a failed operation on `path`: `cannot("list", folder)` says
/// `build-out/x: cannot list`.
pub fn cannot<'a>(what: &'a str, path: &'a Path) -> impl FnOnce() -> String + 'a {
    move || format!("{}: cannot {what}", path.display())
}

/// A lock a [`Disk`] gave; dropping it releases the lock.
pub struct Held {
    _lock: Box<dyn Send + Sync>,
}

impl fmt::Debug for Held {
    fn fmt(&self, formatter: &mut fmt::Formatter<'_>) -> fmt::Result {
        formatter.write_str("Held")
    }
}

/// What is at a path.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FileKind {
    File,
    Folder,
    /// Only from [`Disk::lstat`] and [`Disk::list`].
    Link,
    /// A device, a socket, a pipe.
    Other,
}

/// What [`Disk::stat`] and [`Disk::lstat`] say about a path.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stat {
    pub kind: FileKind,
    pub sig: FileSig,
}

/// One entry of [`Disk::list`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DirEntry {
    pub name: OsString,
    pub kind: FileKind,
}

/// What identifies a file's content cheaply.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileSig {
    pub size: u64,
    pub mtime_ns: i64,
    pub ctime_ns: i64,
    pub inode: u64,
}

impl FileSig {
    /// True when the file was changed so shortly before `seen` that another change within the
    /// same timestamp tick would leave the signature as it is (git's "racy clean" problem). Such
    /// signatures are not kept, so the next run hashes the file again. File systems with
    /// sub-second timestamps stamp files from the kernel's coarse clock (a tick is at most 10 ms),
    /// so 100 ms is a wide margin; timestamps in whole seconds (FAT keeps two) get three seconds.
    /// A file stamped after `seen` (clock skew) is always racy.
    pub fn is_racy(&self, seen: SystemTime) -> bool {
        const FINE: Duration = Duration::from_millis(100);
        const COARSE: Duration = Duration::from_secs(3);
        let whole_seconds =
            self.mtime_ns.rem_euclid(1_000_000_000) == 0 && self.ctime_ns.rem_euclid(1_000_000_000) == 0;
        let margin = if whole_seconds { COARSE } else { FINE };
        let seen_ns = seen.duration_since(SystemTime::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as i64);
        let newest = self.mtime_ns.max(self.ctime_ns);
        seen_ns.saturating_sub(newest) < margin.as_nanos() as i64
    }
}

#[cfg(test)]
mod tests;
