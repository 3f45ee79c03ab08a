//! File signatures and content hashes, with the stat cache that keeps them between runs: a file is
//! hashed only when its signature (size, mtime, ctime, inode) differs from the one recorded with
//! its hash. Signatures are compared for equality, never for order, so a file restored with an
//! older mtime is still a change (make and ninja miss that). Losing the cache costs hashing, never
//! a rebuild: keys are made of content hashes.

use std::collections::HashMap;
use std::path::Path;
use std::time::SystemTime;

use serde::{Deserialize, Serialize};

use super::disk::{Disk, FileKind, FileSig};
use super::paths::{ContainmentCheck, Project, ProjectPath};
use super::store::{self, Unusable};

/// A blake3 content hash.
pub type Hash = [u8; 32];

pub fn hash_bytes(bytes: &[u8]) -> Hash {
    *blake3::hash(bytes).as_bytes()
}

/// Hashes a file's content.
pub fn hash_file(disk: &dyn Disk, path: &Path) -> std::io::Result<Hash> {
    let mut hasher = blake3::Hasher::new();
    disk.read_chunks(path, &mut |bytes| {
        hasher.update(bytes);
    })?;
    Ok(*hasher.finalize().as_bytes())
}

/// `blake3:` and 64 hex digits, as build outputs write hashes.
pub fn hash_text(hash: &Hash) -> String {
    format!("{}{}", sprig_runtime::format::ContentHash::PREFIX, blake3::Hash::from_bytes(*hash).to_hex())
}

const MAGIC: &[u8] = b"sprig-stat-cache\n";
/// Bumped when the cache layout changes; another version is ignored (and costs a re-hash).
const VERSION: u32 = 1;
pub(crate) const CACHE_FILE_NAME: &str = "stat-cache";

#[derive(Serialize, Deserialize)]
struct Stored {
    entries: Vec<(String, FileSig, Hash)>,
}

/// Signature and hash per project path, kept in `build-out/.sprig/stat-cache`.
#[derive(Debug, Default)]
pub struct StatCache {
    entries: HashMap<ProjectPath, (FileSig, Hash)>,
    changed: bool,
    /// Seeded for one run from what the fast path knows: never saved over the whole cache.
    transient: bool,
}

impl StatCache {
    /// Loads the cache; a missing or unusable one is an empty cache (and a note for the user).
    pub fn load(project: &Project) -> (Self, Option<String>) {
        match store::load::<Stored>(project.disk(), &project.state_dir().join(CACHE_FILE_NAME), MAGIC, VERSION) {
            Ok(stored) => {
                let entries = stored
                    .entries
                    .into_iter()
                    .filter_map(|(path, sig, hash)| ProjectPath::from_stored(&path).map(|path| (path, (sig, hash))))
                    .collect();
                (Self { entries, changed: false, transient: false }, None)
            }
            Err(Unusable::Missing) => (Self::default(), None),
            Err(Unusable::Invalid(why)) => (
                Self { entries: HashMap::new(), changed: true, transient: false },
                Some(format!("stat cache ignored: {why}; files will be hashed")),
            ),
        }
    }

    /// A cache of these entries for one run, which [`StatCache::save`] never writes.
    pub fn transient(entries: impl IntoIterator<Item = (ProjectPath, (FileSig, Hash))>) -> Self {
        Self { entries: entries.into_iter().collect(), changed: false, transient: true }
    }

    pub fn get(&self, path: &ProjectPath) -> Option<&(FileSig, Hash)> {
        self.entries.get(path)
    }

    /// Records a file's signature and hash, unless the signature is racy.
    pub fn record(&mut self, path: &ProjectPath, sig: FileSig, hash: Hash, seen: SystemTime, trust_recent: bool) {
        if !trust_recent && sig.is_racy(seen) {
            if self.entries.remove(path).is_some() {
                self.changed = true;
            }
            return;
        }
        if self.entries.get(path) != Some(&(sig, hash)) {
            self.entries.insert(path.clone(), (sig, hash));
            self.changed = true;
        }
    }

    pub fn forget(&mut self, path: &ProjectPath) {
        if self.entries.remove(path).is_some() {
            self.changed = true;
        }
    }

    /// Drops entries for files that are not in `keep`.
    pub fn retain(&mut self, keep: impl Fn(&ProjectPath) -> bool) {
        let before = self.entries.len();
        self.entries.retain(|path, _| keep(path));
        self.changed |= self.entries.len() != before;
    }

    pub fn is_changed(&self) -> bool {
        self.changed
    }

    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    pub fn save(&mut self, project: &Project) -> anyhow::Result<()> {
        if self.transient {
            return Ok(());
        }
        let mut entries: Vec<(String, FileSig, Hash)> =
            self.entries.iter().map(|(path, (sig, hash))| (path.as_str().to_owned(), *sig, *hash)).collect();
        entries.sort_unstable_by(|a, b| a.0.cmp(&b.0));
        store::save(project.disk(), &project.state_dir().join(CACHE_FILE_NAME), &Stored { entries }, MAGIC, VERSION)?;
        self.changed = false;
        Ok(())
    }
}

/// What a build knows about one file on disk.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum FileState {
    Missing,
    /// A regular file (or a link to one inside its tree), with its content hash.
    Present {
        sig: FileSig,
        hash: Hash,
    },
    /// Something that cannot be used as this file: a folder, a link leaving the tree, an unreadable
    /// file. The message says what.
    Unusable(String),
}

impl FileState {
    pub fn hash(&self) -> Option<&Hash> {
        match self {
            FileState::Present { hash, .. } => Some(hash),
            _ => None,
        }
    }
}

/// Looks at one file: lstat, follow a link only while it stays inside its tree, and hash the
/// content unless the cached signature matches. Returns the state and whether it hashed.
pub fn probe(project: &Project, links: &ContainmentCheck, path: &ProjectPath, cache: &StatCache) -> (FileState, bool) {
    let disk = project.disk();
    let on_disk = project.path(path);
    let stat = match disk.lstat(&on_disk) {
        Ok(stat) => stat,
        Err(error) if error.kind() == std::io::ErrorKind::NotFound => return (FileState::Missing, false),
        Err(error) => return (FileState::Unusable(format!("{path}: cannot read its metadata ({error})")), false),
    };
    let stat = if stat.kind == FileKind::Link {
        if let Err(problem) = links.link(path) {
            return (FileState::Unusable(problem), false);
        }
        match disk.stat(&on_disk) {
            Ok(stat) => stat,
            Err(error) => return (FileState::Unusable(format!("{path}: cannot follow the link ({error})")), false),
        }
    } else {
        stat
    };
    if stat.kind != FileKind::File {
        return (FileState::Unusable(format!("{path} is not a regular file")), false);
    }
    let sig = stat.sig;
    if let Some((cached_sig, hash)) = cache.get(path)
        && *cached_sig == sig
    {
        return (FileState::Present { sig, hash: *hash }, false);
    }
    match hash_file(disk, &on_disk) {
        Ok(hash) => (FileState::Present { sig, hash }, true),
        Err(error) => (FileState::Unusable(format!("{path}: cannot read ({error})")), false),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hash_file_equals_hash_of_its_bytes() {
        // On the real disk, which reads in pieces of 64 KiB.
        let folder = tempfile::tempdir().expect("temp dir");
        let path = folder.path().join("f");
        let bytes: Vec<u8> = (0..200_000u32).map(|i| (i * 7 % 251) as u8).collect();
        std::fs::write(&path, &bytes).expect("write");
        assert_eq!(hash_file(&crate::graph::disk::real::RealDisk, &path).expect("hash"), hash_bytes(&bytes));
    }
}
