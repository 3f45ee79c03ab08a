//! The machine's file system: `std::fs`, atomic writes through [`crate::fsio`], advisory locks on
//! files, and the durable steps that fault injection counts.

use std::fs::{File, Metadata, OpenOptions, TryLockError};
use std::io::{self, Read, Seek, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use super::{DirEntry, Disk, FileKind, FileSig, Held, Stat, cannot, commit, fault};
use crate::fsio;

/// The machine's file system.
#[derive(Debug, Clone, Copy, Default)]
pub struct RealDisk;

impl Disk for RealDisk {
    fn read(&self, path: &Path) -> io::Result<Vec<u8>> {
        std::fs::read(path)
    }

    fn read_inside(&self, path: &Path, tree: &Path) -> io::Result<Vec<u8>> {
        let refused = |why: String| io::Error::new(io::ErrorKind::PermissionDenied, why);
        // Opened once, following links as any reader would; everything below checks the file
        // this handle holds, and the bytes read are that file's.
        let mut file = File::open(path)?;
        let opened = file.metadata()?;
        if !opened.is_file() {
            return Err(refused("not a regular file".into()));
        }
        let canonical = std::fs::canonicalize(path)?;
        if !canonical.starts_with(tree) {
            return Err(refused(format!("resolves to {}, outside {}", canonical.display(), tree.display())));
        }
        if !same_file(&opened, &std::fs::metadata(&canonical)?) {
            return Err(refused("was replaced while it was opened (a link swapped in?)".into()));
        }
        let mut bytes = Vec::with_capacity(opened.len() as usize);
        file.read_to_end(&mut bytes)?;
        Ok(bytes)
    }

    fn read_chunks(&self, path: &Path, each: &mut dyn FnMut(&[u8])) -> io::Result<()> {
        let mut file = File::open(path)?;
        let mut buffer = [0u8; 64 * 1024];
        loop {
            let read = file.read(&mut buffer)?;
            if read == 0 {
                return Ok(());
            }
            each(&buffer[..read]);
        }
    }

    fn stat(&self, path: &Path) -> io::Result<Stat> {
        std::fs::metadata(path).map(|metadata| stat(&metadata))
    }

    fn lstat(&self, path: &Path) -> io::Result<Stat> {
        std::fs::symlink_metadata(path).map(|metadata| stat(&metadata))
    }

    fn stamps_folders(&self) -> bool {
        true
    }

    fn lstat_in(&self, folder: &Path, names: &[&str]) -> Vec<io::Result<Stat>> {
        use rustix::fs::{AtFlags, FileType, Mode, OFlags};
        let opened = rustix::fs::open(folder, OFlags::PATH | OFlags::DIRECTORY | OFlags::CLOEXEC, Mode::empty());
        let folder_fd = match opened {
            Ok(fd) => fd,
            // Not a folder one can open (missing, a link to one, a file): path by path.
            Err(_) => return names.iter().map(|name| self.lstat(&folder.join(name))).collect(),
        };
        names
            .iter()
            .map(|name| {
                let stat = rustix::fs::statat(&folder_fd, *name, AtFlags::SYMLINK_NOFOLLOW)?;
                let kind = match FileType::from_raw_mode(stat.st_mode as _) {
                    FileType::Symlink => FileKind::Link,
                    FileType::Directory => FileKind::Folder,
                    FileType::RegularFile => FileKind::File,
                    _ => FileKind::Other,
                };
                // The same fields std's metadata reads (statx), so the signatures are equal.
                #[allow(clippy::unnecessary_cast)]
                let sig = FileSig {
                    size: stat.st_size as u64,
                    mtime_ns: (stat.st_mtime as i64)
                        .saturating_mul(1_000_000_000)
                        .saturating_add(stat.st_mtime_nsec as i64),
                    ctime_ns: (stat.st_ctime as i64)
                        .saturating_mul(1_000_000_000)
                        .saturating_add(stat.st_ctime_nsec as i64),
                    inode: stat.st_ino as u64,
                };
                Ok(Stat { kind, sig })
            })
            .collect()
    }

    fn canonicalize(&self, path: &Path) -> io::Result<PathBuf> {
        std::fs::canonicalize(path)
    }

    fn list(&self, folder: &Path) -> io::Result<Vec<DirEntry>> {
        let mut entries = Vec::new();
        for entry in std::fs::read_dir(folder)? {
            let entry = entry?;
            let file_type = entry.file_type()?;
            entries.push(DirEntry { name: entry.file_name(), kind: kind(&file_type) });
        }
        Ok(entries)
    }

    fn create_dir_all(&self, folder: &Path) -> io::Result<()> {
        std::fs::create_dir_all(folder)
    }

    fn write_atomic(&self, path: &Path, bytes: &[u8]) -> Result<()> {
        fsio::write_atomic(path, bytes)?;
        fault::step(format_args!("saved {}", path.display()));
        Ok(())
    }

    fn write_together(&self, files: &[(PathBuf, &[u8])], journal: &Path) -> Result<Vec<FileSig>> {
        Ok(commit::write_together(files, journal)?.iter().map(signature).collect())
    }

    fn write_together_from(&self, paths: &[PathBuf], fill: &super::Fill<'_>, journal: &Path) -> Result<Vec<FileSig>> {
        Ok(commit::write_together_from(paths, fill, journal)?.iter().map(signature).collect())
    }

    fn recover_commits(&self, journal: &Path) -> Result<usize> {
        commit::recover(journal)
    }

    fn append(&self, path: &Path, at: u64, bytes: &[u8]) -> Result<()> {
        let mut file = OpenOptions::new()
            .write(true)
            .create(true)
            .truncate(false)
            .open(path)
            .with_context(cannot("open", path))?;
        file.set_len(at).with_context(cannot("cut the torn end of", path))?;
        file.seek(io::SeekFrom::Start(at))?;
        let (first, second) = bytes.split_at(bytes.len() / 2);
        file.write_all(first).with_context(cannot("append to", path))?;
        fault::step(format_args!("half appended to {}", path.display()));
        file.write_all(second).with_context(cannot("append to", path))?;
        fault::step(format_args!("appended to {}", path.display()));
        Ok(())
    }

    #[cfg(unix)]
    fn write_at(&self, path: &Path, at: u64, bytes: &[u8]) -> Result<()> {
        use std::os::unix::fs::FileExt;
        let file = OpenOptions::new().write(true).open(path).with_context(cannot("open", path))?;
        let len = file.metadata().with_context(cannot("read the metadata of", path))?.len();
        if at.checked_add(bytes.len() as u64).is_none_or(|end| end > len) {
            anyhow::bail!("{}: cannot write {} bytes at {at}: the file has {len}", path.display(), bytes.len());
        }
        file.write_all_at(bytes, at).with_context(cannot("write to", path))?;
        fault::step(format_args!("patched {}", path.display()));
        Ok(())
    }

    fn read_at(&self, path: &Path, at: u64, len: usize) -> io::Result<Vec<u8>> {
        use std::os::unix::fs::FileExt;
        let file = File::open(path)?;
        let mut bytes = vec![0u8; len];
        let mut filled = 0;
        while filled < len {
            match file.read_at(&mut bytes[filled..], at + filled as u64)? {
                0 => break,
                read => filled += read,
            }
        }
        bytes.truncate(filled);
        Ok(bytes)
    }

    fn remove_file(&self, path: &Path) -> io::Result<()> {
        std::fs::remove_file(path)
    }

    fn remove_dir(&self, path: &Path) -> io::Result<()> {
        std::fs::remove_dir(path)
    }

    fn lock_exclusive(&self, path: &Path, wait: &mut dyn FnMut(Option<u32>) -> Result<()>) -> Result<Held> {
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(path)
            .with_context(cannot("open the build lock", path))?;
        take(&file, path, true, wait)?;
        file.set_len(0)?;
        file.rewind()?;
        writeln!(file, "{}", std::process::id())?;
        fault::step(format_args!("lock taken"));
        Ok(Held { _lock: Box::new(file) })
    }

    fn lock_shared(&self, path: &Path, wait: &mut dyn FnMut(Option<u32>) -> Result<()>) -> Result<Option<Held>> {
        let file = match File::open(path) {
            Ok(file) => file,
            Err(error) if error.kind() == io::ErrorKind::NotFound => return Ok(None),
            Err(error) => return Err(error).with_context(cannot("open the build lock", path)),
        };
        take(&file, path, false, wait)?;
        Ok(Some(Held { _lock: Box::new(file) }))
    }
}

/// Takes the lock on an open lock file; when another process holds it, asks `wait` first.
fn take(file: &File, path: &Path, exclusive: bool, wait: &mut dyn FnMut(Option<u32>) -> Result<()>) -> Result<()> {
    let attempt = if exclusive { file.try_lock() } else { file.try_lock_shared() };
    match attempt {
        Ok(()) => Ok(()),
        Err(TryLockError::WouldBlock) => {
            wait(holder_pid(path))?;
            let locked = if exclusive { file.lock() } else { file.lock_shared() };
            locked.with_context(cannot("take the build lock", path))
        }
        Err(TryLockError::Error(error)) => Err(error).with_context(cannot("take the build lock", path)),
    }
}

/// The pid the current holder wrote, if it is readable.
fn holder_pid(path: &Path) -> Option<u32> {
    let mut text = String::new();
    File::open(path).ok()?.read_to_string(&mut text).ok()?;
    text.trim().parse().ok()
}

#[cfg(unix)]
fn same_file(a: &Metadata, b: &Metadata) -> bool {
    use std::os::unix::fs::MetadataExt;
    (a.dev(), a.ino()) == (b.dev(), b.ino())
}

/// Without device and inode numbers in std, the canonical path's check has to do.
#[cfg(not(unix))]
fn same_file(a: &Metadata, b: &Metadata) -> bool {
    a.len() == b.len() && a.modified().ok() == b.modified().ok()
}

fn stat(metadata: &Metadata) -> Stat {
    Stat { kind: kind(&metadata.file_type()), sig: signature(metadata) }
}

fn kind(file_type: &std::fs::FileType) -> FileKind {
    if file_type.is_symlink() {
        FileKind::Link
    } else if file_type.is_dir() {
        FileKind::Folder
    } else if file_type.is_file() {
        FileKind::File
    } else {
        FileKind::Other
    }
}

#[cfg(unix)]
pub(super) fn signature(metadata: &Metadata) -> FileSig {
    use std::os::unix::fs::MetadataExt;
    FileSig {
        size: metadata.size(),
        mtime_ns: metadata.mtime().saturating_mul(1_000_000_000).saturating_add(metadata.mtime_nsec()),
        ctime_ns: metadata.ctime().saturating_mul(1_000_000_000).saturating_add(metadata.ctime_nsec()),
        inode: metadata.ino(),
    }
}

#[cfg(not(unix))]
pub(super) fn signature(metadata: &Metadata) -> FileSig {
    use std::time::SystemTime;
    let nanos = |time: io::Result<SystemTime>| {
        time.ok().and_then(|time| time.duration_since(SystemTime::UNIX_EPOCH).ok()).map_or(0, |d| d.as_nanos() as i64)
    };
    FileSig {
        size: metadata.len(),
        mtime_ns: nanos(metadata.modified()),
        ctime_ns: nanos(metadata.created()),
        inode: 0,
    }
}
