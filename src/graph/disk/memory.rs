//! A file system in memory, for the engine's unit tests: folders and files (no links) under
//! absolute paths, with signatures from a clock of its own. Every write stamps the file with the
//! next tick, long before any real `now`, so no signature is ever racy and a changed file always
//! changes its signature; an atomic write gives the file a new inode, as a rename does. Locks are
//! taken at once: one run uses a memory disk at a time.

use std::collections::BTreeMap;
use std::io;
use std::path::{Component, Path, PathBuf};
use std::sync::{Mutex, MutexGuard, PoisonError};

use anyhow::Result;

use super::{DirEntry, Disk, FileKind, FileSig, Held, Stat};

/// A file system in memory.
#[derive(Debug, Default)]
pub struct MemoryDisk {
    tree: Mutex<Tree>,
}

#[derive(Debug, Default, Clone)]
struct Tree {
    /// Every folder and file by normalised absolute path; `/` always exists.
    entries: BTreeMap<PathBuf, Entry>,
    ticks: i64,
    inodes: u64,
}

#[derive(Debug, Clone)]
enum Entry {
    Folder,
    File { bytes: Vec<u8>, sig: FileSig },
}

/// The first tick: 2001-09-09, in nanoseconds; a tick is a millisecond.
const EPOCH_NS: i64 = 1_000_000_000_000_000_000;
const TICK_NS: i64 = 1_000_000;

impl MemoryDisk {
    pub fn new() -> Self {
        Self::default()
    }

    /// Writes a file in place (as an editor saving over it does: the inode stays), creating its
    /// folders.
    pub fn write(&self, path: &Path, bytes: &[u8]) {
        let path = normalise(path);
        let mut tree = self.tree();
        if let Some(parent) = path.parent() {
            tree.create_dir_all(parent).unwrap_or_else(|error| panic!("{}: {error}", parent.display()));
        }
        let inode = match tree.entries.get(&path) {
            Some(Entry::File { sig, .. }) => sig.inode,
            _ => tree.next_inode(),
        };
        tree.put(path, bytes, inode);
    }

    /// A copy of the whole disk, as it is now.
    pub fn duplicate(&self) -> Self {
        Self { tree: Mutex::new(self.tree().clone()) }
    }

    /// Every file under `folder`, by path relative to it.
    pub fn files_under(&self, folder: &Path) -> BTreeMap<String, Vec<u8>> {
        let folder = normalise(folder);
        let tree = self.tree();
        tree.entries
            .range(folder.clone()..)
            .take_while(|(path, _)| path.starts_with(&folder))
            .filter_map(|(path, entry)| match entry {
                Entry::File { bytes, .. } => {
                    Some((path.strip_prefix(&folder).ok()?.to_string_lossy().replace('\\', "/"), bytes.clone()))
                }
                Entry::Folder => None,
            })
            .collect()
    }

    fn tree(&self) -> MutexGuard<'_, Tree> {
        self.tree.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

impl Tree {
    fn next_inode(&mut self) -> u64 {
        self.inodes += 1;
        self.inodes
    }

    fn put(&mut self, path: PathBuf, bytes: &[u8], inode: u64) {
        self.ticks += 1;
        let time = EPOCH_NS + self.ticks * TICK_NS;
        let sig = FileSig { size: bytes.len() as u64, mtime_ns: time, ctime_ns: time, inode };
        self.entries.insert(path, Entry::File { bytes: bytes.to_vec(), sig });
    }

    fn is_folder(&self, path: &Path) -> bool {
        path.parent().is_none() || matches!(self.entries.get(path), Some(Entry::Folder))
    }

    fn create_dir_all(&mut self, folder: &Path) -> io::Result<()> {
        for ancestor in folder.ancestors().collect::<Vec<_>>().into_iter().rev() {
            match self.entries.get(ancestor) {
                _ if ancestor.parent().is_none() => {}
                None => {
                    self.entries.insert(ancestor.to_path_buf(), Entry::Folder);
                }
                Some(Entry::Folder) => {}
                Some(Entry::File { .. }) => return Err(error(io::ErrorKind::NotADirectory, ancestor)),
            }
        }
        Ok(())
    }

    /// Writes a new file (a new inode), creating its folders.
    fn replace(&mut self, path: &Path, bytes: &[u8]) -> io::Result<()> {
        let path = normalise(path);
        if let Some(parent) = path.parent() {
            self.create_dir_all(parent)?;
        }
        if self.is_folder(&path) {
            return Err(error(io::ErrorKind::IsADirectory, &path));
        }
        let inode = self.next_inode();
        self.put(path, bytes, inode);
        Ok(())
    }

    fn stat(&self, path: &Path) -> io::Result<Stat> {
        let path = normalise(path);
        if self.is_folder(&path) {
            let sig = FileSig { size: 0, mtime_ns: EPOCH_NS, ctime_ns: EPOCH_NS, inode: 0 };
            return Ok(Stat { kind: FileKind::Folder, sig });
        }
        match self.entries.get(&path) {
            Some(Entry::File { sig, .. }) => Ok(Stat { kind: FileKind::File, sig: *sig }),
            _ => Err(error(io::ErrorKind::NotFound, &path)),
        }
    }
}

/// `path` made absolute from `/`, without `.` and `..` (there are no links to resolve).
fn normalise(path: &Path) -> PathBuf {
    let mut normal = PathBuf::from("/");
    for component in path.components() {
        match component {
            Component::ParentDir => {
                normal.pop();
            }
            Component::Normal(name) => normal.push(name),
            Component::RootDir | Component::CurDir | Component::Prefix(_) => {}
        }
    }
    normal
}

fn error(kind: io::ErrorKind, path: &Path) -> io::Error {
    io::Error::new(kind, format!("{} (in memory)", path.display()))
}

impl Disk for MemoryDisk {
    fn read_at(&self, path: &Path, at: u64, len: usize) -> io::Result<Vec<u8>> {
        let path = normalise(path);
        let tree = self.tree();
        match tree.entries.get(&path) {
            Some(Entry::File { bytes, .. }) => {
                let start = (at as usize).min(bytes.len());
                Ok(bytes[start..start.saturating_add(len).min(bytes.len())].to_vec())
            }
            _ if tree.is_folder(&path) => Err(error(io::ErrorKind::IsADirectory, &path)),
            _ => Err(error(io::ErrorKind::NotFound, &path)),
        }
    }

    fn read(&self, path: &Path) -> io::Result<Vec<u8>> {
        let path = normalise(path);
        let tree = self.tree();
        match tree.entries.get(&path) {
            Some(Entry::File { bytes, .. }) => Ok(bytes.clone()),
            _ if tree.is_folder(&path) => Err(error(io::ErrorKind::IsADirectory, &path)),
            _ => Err(error(io::ErrorKind::NotFound, &path)),
        }
    }

    fn read_chunks(&self, path: &Path, each: &mut dyn FnMut(&[u8])) -> io::Result<()> {
        each(&self.read(path)?);
        Ok(())
    }

    fn stat(&self, path: &Path) -> io::Result<Stat> {
        self.tree().stat(path)
    }

    fn lstat(&self, path: &Path) -> io::Result<Stat> {
        self.tree().stat(path)
    }

    fn canonicalize(&self, path: &Path) -> io::Result<PathBuf> {
        self.tree().stat(path).map(|_| normalise(path))
    }

    fn list(&self, folder: &Path) -> io::Result<Vec<DirEntry>> {
        let folder = normalise(folder);
        let tree = self.tree();
        if !tree.is_folder(&folder) {
            let kind =
                if tree.entries.contains_key(&folder) { io::ErrorKind::NotADirectory } else { io::ErrorKind::NotFound };
            return Err(error(kind, &folder));
        }
        let entries = tree
            .entries
            .range(folder.clone()..)
            .skip_while(|(path, _)| **path == folder)
            .take_while(|(path, _)| path.starts_with(&folder))
            .filter(|(path, _)| path.parent() == Some(folder.as_path()))
            .filter_map(|(path, entry)| {
                let kind = match entry {
                    Entry::Folder => FileKind::Folder,
                    Entry::File { .. } => FileKind::File,
                };
                Some(DirEntry { name: path.file_name()?.to_os_string(), kind })
            })
            .collect();
        Ok(entries)
    }

    fn create_dir_all(&self, folder: &Path) -> io::Result<()> {
        self.tree().create_dir_all(&normalise(folder))
    }

    fn write_atomic(&self, path: &Path, bytes: &[u8]) -> Result<()> {
        Ok(self.tree().replace(path, bytes)?)
    }

    fn read_inside(&self, path: &Path, tree: &Path) -> io::Result<Vec<u8>> {
        // The tree in memory has no links: its canonical path is the path made normal.
        if !normalise(path).starts_with(normalise(tree)) {
            return Err(io::Error::new(
                io::ErrorKind::PermissionDenied,
                format!("resolves to {}, outside {}", normalise(path).display(), tree.display()),
            ));
        }
        self.read(path)
    }

    fn write_together(&self, files: &[(PathBuf, &[u8])], _journal: &Path) -> Result<Vec<FileSig>> {
        // The tree is locked for the whole commit, so checking every destination first makes it
        // all-or-nothing; nothing is ever left to recover.
        let mut tree = self.tree();
        for (path, _) in files {
            let path = normalise(path);
            if let Some(parent) = path.parent() {
                tree.create_dir_all(parent)?;
            }
            if tree.is_folder(&path) {
                return Err(error(io::ErrorKind::IsADirectory, &path).into());
            }
        }
        for (path, bytes) in files {
            tree.replace(path, bytes)?;
        }
        drop(tree);
        files.iter().map(|(path, _)| Ok(self.stat(path)?.sig)).collect()
    }

    fn recover_commits(&self, _journal: &Path) -> Result<usize> {
        Ok(0)
    }

    fn write_at(&self, path: &Path, at: u64, bytes: &[u8]) -> Result<()> {
        let path = normalise(path);
        let mut tree = self.tree();
        tree.ticks += 1;
        let time = EPOCH_NS + tree.ticks * TICK_NS;
        match tree.entries.get_mut(&path) {
            Some(Entry::File { bytes: content, sig }) => {
                let at = at as usize;
                let Some(place) = at.checked_add(bytes.len()).and_then(|end| content.get_mut(at..end)) else {
                    anyhow::bail!(
                        "{}: cannot write {} bytes at {at}: the file has {}",
                        path.display(),
                        bytes.len(),
                        content.len()
                    );
                };
                place.copy_from_slice(bytes);
                (sig.mtime_ns, sig.ctime_ns) = (time, time);
                Ok(())
            }
            Some(Entry::Folder) => Err(error(io::ErrorKind::IsADirectory, &path).into()),
            None => Err(error(io::ErrorKind::NotFound, &path).into()),
        }
    }

    fn append(&self, path: &Path, at: u64, bytes: &[u8]) -> Result<()> {
        let path = normalise(path);
        let mut tree = self.tree();
        // In place when the file is there (a log appended to), as the real disk does.
        tree.ticks += 1;
        let time = EPOCH_NS + tree.ticks * TICK_NS;
        if let Some(Entry::File { bytes: content, sig }) = tree.entries.get_mut(&path) {
            content.resize(at as usize, 0);
            content.extend_from_slice(bytes);
            *sig = FileSig { size: content.len() as u64, mtime_ns: time, ctime_ns: time, inode: sig.inode };
            return Ok(());
        }
        match tree.entries.get(&path) {
            Some(_) => Err(error(io::ErrorKind::IsADirectory, &path).into()),
            None if path.parent().is_some_and(|parent| tree.is_folder(parent)) => {
                let inode = tree.next_inode();
                let mut content = vec![0; at as usize];
                content.extend_from_slice(bytes);
                tree.put(path, &content, inode);
                Ok(())
            }
            None => Err(error(io::ErrorKind::NotFound, &path).into()),
        }
    }

    fn remove_file(&self, path: &Path) -> io::Result<()> {
        let path = normalise(path);
        let mut tree = self.tree();
        match tree.entries.get(&path) {
            Some(Entry::File { .. }) => {
                tree.entries.remove(&path);
                Ok(())
            }
            Some(Entry::Folder) => Err(error(io::ErrorKind::IsADirectory, &path)),
            None => Err(error(io::ErrorKind::NotFound, &path)),
        }
    }

    fn remove_dir(&self, path: &Path) -> io::Result<()> {
        let path = normalise(path);
        let mut tree = self.tree();
        if !matches!(tree.entries.get(&path), Some(Entry::Folder)) {
            return Err(error(io::ErrorKind::NotFound, &path));
        }
        let has_children = tree.entries.range(path.clone()..).nth(1).is_some_and(|(child, _)| child.starts_with(&path));
        if has_children {
            return Err(error(io::ErrorKind::DirectoryNotEmpty, &path));
        }
        tree.entries.remove(&path);
        Ok(())
    }

    fn lock_exclusive(&self, path: &Path, _wait: &mut dyn FnMut(Option<u32>) -> Result<()>) -> Result<Held> {
        let mut tree = self.tree();
        let path = normalise(path);
        if !path.parent().is_some_and(|parent| tree.is_folder(parent)) {
            return Err(error(io::ErrorKind::NotFound, &path).into());
        }
        tree.replace(&path, format!("{}\n", std::process::id()).as_bytes())?;
        Ok(Held { _lock: Box::new(()) })
    }

    fn lock_shared(&self, path: &Path, _wait: &mut dyn FnMut(Option<u32>) -> Result<()>) -> Result<Option<Held>> {
        Ok(self.tree().stat(path).ok().map(|_| Held { _lock: Box::new(()) }))
    }
}
