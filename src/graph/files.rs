//! File signatures and content hashes, with the stat cache that keeps them between runs: a file is
//! hashed only when its signature (size, mtime, ctime, inode) differs from the one recorded with
//! its hash. Signatures are compared for equality, never for order, so a file restored with an
//! older mtime is still a change (make and ninja miss that). Losing the cache costs hashing, never
//! a rebuild: keys are made of content hashes.

use std::collections::HashMap;
use std::fs::Metadata;
use std::io::Read;
use std::path::Path;
use std::time::{Duration, SystemTime};

use serde::{Deserialize, Serialize};

use super::paths::{Project, ProjectPath};
use super::store::{self, Unusable};

/// A blake3 content hash.
pub type Hash = [u8; 32];

/// What identifies a file's content cheaply.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileSig {
    pub size: u64,
    pub mtime_ns: i64,
    pub ctime_ns: i64,
    pub inode: u64,
}

impl FileSig {
    #[cfg(unix)]
    pub fn of(metadata: &Metadata) -> Self {
        use std::os::unix::fs::MetadataExt;
        Self {
            size: metadata.size(),
            mtime_ns: metadata.mtime().saturating_mul(1_000_000_000).saturating_add(metadata.mtime_nsec()),
            ctime_ns: metadata.ctime().saturating_mul(1_000_000_000).saturating_add(metadata.ctime_nsec()),
            inode: metadata.ino(),
        }
    }

    #[cfg(not(unix))]
    pub fn of(metadata: &Metadata) -> Self {
        let nanos = |time: std::io::Result<SystemTime>| {
            time.ok()
                .and_then(|time| time.duration_since(SystemTime::UNIX_EPOCH).ok())
                .map_or(0, |d| d.as_nanos() as i64)
        };
        Self {
            size: metadata.len(),
            mtime_ns: nanos(metadata.modified()),
            ctime_ns: nanos(metadata.created()),
            inode: 0,
        }
    }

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

pub fn hash_bytes(bytes: &[u8]) -> Hash {
    *blake3::hash(bytes).as_bytes()
}

/// Hashes a file's content.
pub fn hash_file(path: &Path) -> std::io::Result<Hash> {
    let mut file = std::fs::File::open(path)?;
    let mut hasher = blake3::Hasher::new();
    let mut buffer = [0u8; 64 * 1024];
    loop {
        let read = file.read(&mut buffer)?;
        if read == 0 {
            break;
        }
        hasher.update(&buffer[..read]);
    }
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
}

impl StatCache {
    /// Loads the cache; a missing or unusable one is an empty cache (and a note for the user).
    pub fn load(project: &Project) -> (Self, Option<String>) {
        match store::load::<Stored>(&project.state_dir().join(CACHE_FILE_NAME), MAGIC, VERSION) {
            Ok(stored) => {
                let entries = stored
                    .entries
                    .into_iter()
                    .filter_map(|(path, sig, hash)| ProjectPath::from_stored(&path).map(|path| (path, (sig, hash))))
                    .collect();
                (Self { entries, changed: false }, None)
            }
            Err(Unusable::Missing) => (Self::default(), None),
            Err(Unusable::Invalid(why)) => (
                Self { entries: HashMap::new(), changed: true },
                Some(format!("stat cache ignored: {why}; files will be hashed")),
            ),
        }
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
        let mut entries: Vec<(String, FileSig, Hash)> =
            self.entries.iter().map(|(path, (sig, hash))| (path.as_str().to_owned(), *sig, *hash)).collect();
        entries.sort_unstable_by(|a, b| a.0.cmp(&b.0));
        store::save(&project.state_dir().join(CACHE_FILE_NAME), &Stored { entries }, MAGIC, VERSION)?;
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
pub fn probe(
    project: &Project,
    links: &super::paths::ContainmentCheck,
    path: &ProjectPath,
    cache: &StatCache,
) -> (FileState, bool) {
    let on_disk = project.path(path);
    let metadata = match std::fs::symlink_metadata(&on_disk) {
        Ok(metadata) => metadata,
        Err(error) if error.kind() == std::io::ErrorKind::NotFound => return (FileState::Missing, false),
        Err(error) => return (FileState::Unusable(format!("{path}: cannot read its metadata ({error})")), false),
    };
    let metadata = if metadata.file_type().is_symlink() {
        if let Err(problem) = links.link(path) {
            return (FileState::Unusable(problem), false);
        }
        match std::fs::metadata(&on_disk) {
            Ok(metadata) => metadata,
            Err(error) => return (FileState::Unusable(format!("{path}: cannot follow the link ({error})")), false),
        }
    } else {
        metadata
    };
    if !metadata.is_file() {
        return (FileState::Unusable(format!("{path} is not a regular file")), false);
    }
    let sig = FileSig::of(&metadata);
    if let Some((cached_sig, hash)) = cache.get(path)
        && *cached_sig == sig
    {
        return (FileState::Present { sig, hash: *hash }, false);
    }
    match hash_file(&on_disk) {
        Ok(hash) => (FileState::Present { sig, hash }, true),
        Err(error) => (FileState::Unusable(format!("{path}: cannot read ({error})")), false),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_signature_is_racy_only_within_the_margin() {
        let at = |seconds: f64| SystemTime::UNIX_EPOCH + Duration::from_secs_f64(seconds);
        // Whole-second timestamps: a coarse file system, three seconds of margin.
        let coarse = FileSig { size: 1, mtime_ns: 10_000_000_000, ctime_ns: 10_000_000_000, inode: 1 };
        assert!(coarse.is_racy(at(10.0)));
        assert!(coarse.is_racy(at(12.9)));
        assert!(!coarse.is_racy(at(13.1)));
        // Nanosecond timestamps: a tick of the coarse clock is at most 10 ms; 100 ms of margin.
        let fine = FileSig { size: 1, mtime_ns: 10_000_000_123, ctime_ns: 10_000_000_123, inode: 1 };
        assert!(fine.is_racy(at(10.05)));
        assert!(!fine.is_racy(at(10.2)));
        // A clock behind the file (a file from the future) is racy, never trusted.
        assert!(coarse.is_racy(at(5.0)));
        assert!(fine.is_racy(at(5.0)));
    }

    #[test]
    fn hash_file_equals_hash_of_its_bytes() {
        let folder = tempfile::tempdir().expect("temp dir");
        let path = folder.path().join("f");
        let bytes: Vec<u8> = (0..200_000u32).map(|i| (i * 7 % 251) as u8).collect();
        std::fs::write(&path, &bytes).expect("write");
        assert_eq!(hash_file(&path).expect("hash"), hash_bytes(&bytes));
    }
}
