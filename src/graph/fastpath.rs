//! The fast path (ninja's lesson: decide nothing that can be precomputed). A build that ends with
//! every selected node up to date writes `build-out/.sprig/fastpath`: a key (this sprig binary, its
//! kinds and stage versions, the content of every manifest, the targets) and the decided graph of
//! that build: the signature and hash of every file it looked at, which nodes each file concerns
//! (those reading it as a source or a discovered dependency, the one producing it), where each
//! node's record lies in the state log, and the signatures of sprig's own files.
//!
//! The next build with the same key stats those files. When every signature is unchanged it knows
//! that nothing changed without parsing a manifest or loading the state: same manifests and binary
//! mean the same graph and keys, same signatures mean the same bytes. When some changed (and none
//! of sprig's own files did), only the nodes those files concern and what depends on them can be
//! stale: [`super::exec`] decides just those. A source stamped so recently that its signature could
//! hide a second change (racy) is kept as changed, so the next build hashes it again. Any other
//! difference takes the ordinary path.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::disk::{Disk, FileKind, FileSig};
use super::files::Hash;
use super::kind::DynKind;
use super::paths::{self, Project, ProjectPath, Root};
use super::plan::Targets;
use super::state::LogPosition;
use super::store;

const MAGIC: &[u8] = b"sprig-fastpath\n";
const VERSION: u32 = 2;
const FILE_NAME: &str = "fastpath";
/// `records` entry of a node without a record.
pub const NO_RECORD: u64 = u64::MAX;

/// One file the build looked at.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct Tracked<'a> {
    pub path: &'a str,
    pub sig: FileSig,
    pub hash: Hash,
    /// Changed so recently that the signature proves nothing: always looked at again.
    pub racy: bool,
}

/// What the file holds.
#[derive(Debug, Serialize, Deserialize)]
pub struct Decided<'a> {
    pub key: Hash,
    pub nodes: u64,
    pub selected: u64,
    #[serde(borrow)]
    pub unused: Vec<&'a str>,
    /// Nodes outside the selection.
    pub excluded: Vec<u32>,
    /// Sorted by path.
    #[serde(borrow)]
    pub files: Vec<Tracked<'a>>,
    /// Per file, where its nodes end in `users` (file `i` concerns `users[ends[i-1]..ends[i]]`).
    pub ends: Vec<u32>,
    pub users: Vec<u32>,
    /// Per node: where its record starts in the state log, or [`NO_RECORD`].
    pub records: Vec<u64>,
    pub log: LogPosition,
    /// Records in the state (of all nodes, selected or not).
    pub live: u64,
    /// sprig's own files: the state, the stat cache, `build-out/manifest.json`.
    #[serde(borrow)]
    pub own: Vec<(&'a str, FileSig)>,
}

impl Decided<'_> {
    /// The nodes file `index` concerns.
    pub fn users_of(&self, index: usize) -> &[u32] {
        let start = if index == 0 { 0 } else { self.ends[index - 1] as usize };
        &self.users[start..self.ends[index] as usize]
    }

    /// The index of the file at `path`.
    pub fn find(&self, path: &str) -> Option<usize> {
        self.files.binary_search_by(|file| file.path.cmp(path)).ok()
    }

    fn is_consistent(&self) -> bool {
        let nodes = self.nodes as usize;
        self.ends.len() == self.files.len()
            && self.ends.windows(2).all(|pair| pair[0] <= pair[1])
            && self.ends.last().is_none_or(|&end| end as usize == self.users.len())
            && self.users.iter().chain(&self.excluded).all(|&node| (node as usize) < nodes)
            && self.records.len() == nodes
            && self.files.windows(2).all(|pair| pair[0].path < pair[1].path)
    }
}

/// The file's bytes, to decode once and borrow from.
pub struct Saved {
    bytes: Vec<u8>,
}

impl std::fmt::Debug for Saved {
    fn fmt(&self, formatter: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        formatter.write_str("Saved")
    }
}

impl Saved {
    pub fn read(project: &Project) -> Option<Self> {
        project.disk().read(&project.state_dir().join(FILE_NAME)).ok().map(|bytes| Self { bytes })
    }

    /// The decided graph, if the file is whole, of this version and consistent.
    pub fn decided(&self) -> Option<Decided<'_>> {
        let decided: Decided<'_> = store::decode_borrowed(&self.bytes, MAGIC, VERSION).ok()?;
        decided.is_consistent().then_some(decided)
    }
}

/// What the stat pass found.
#[derive(Debug, PartialEq, Eq)]
pub enum Look {
    /// Nothing changed: every selected node is up to date.
    NoOp,
    /// These files (indices into [`Decided::files`]) changed, and none of sprig's own.
    Changed(Vec<u32>),
    /// One of sprig's own files changed (another run, a hand edit): take the ordinary path.
    OwnFilesChanged,
}

/// Stats every file the decided graph lists, in parallel.
pub fn look(project: &Project, decided: &Decided<'_>, pool: &rayon::ThreadPool) -> Look {
    let disk = project.disk();
    let root = &project.root;
    let same = |path: &str, sig: &FileSig| {
        disk.lstat(&root.join(path)).is_ok_and(|stat| stat.kind == FileKind::File && stat.sig == *sig)
    };
    if !decided.own.iter().all(|(path, sig)| same(path, sig)) {
        return Look::OwnFilesChanged;
    }
    let changed: Vec<u32> = pool.install(|| {
        decided
            .files
            .par_iter()
            .enumerate()
            .filter(|(_, file)| file.racy || !same(file.path, &file.sig))
            .map(|(index, _)| index as u32)
            .collect()
    });
    if changed.is_empty() { Look::NoOp } else { Look::Changed(changed) }
}

/// Writes the decided graph of a build that ended with everything up to date, with the
/// signatures sprig's own files have now.
pub fn write(project: &Project, decided: &mut Decided<'_>) -> anyhow::Result<()> {
    let disk = project.disk();
    let state_dir = project.state_dir();
    let manifest = ProjectPath::new(Root::Output, paths::BUILD_MANIFEST);
    let own_files = [
        (super::state::FILE_NAME, "build-out/.sprig/state"),
        (super::files::CACHE_FILE_NAME, "build-out/.sprig/stat-cache"),
    ];
    decided.own.clear();
    for (name, shown) in own_files {
        if let Ok(stat) = disk.lstat(&state_dir.join(name)) {
            decided.own.push((shown, stat.sig));
        }
    }
    match disk.lstat(&project.path(&manifest)) {
        Ok(stat) => decided.own.push((paths::OUTPUT_DIR_MANIFEST, stat.sig)),
        Err(_) => return Ok(()),
    }
    debug_assert!(decided.is_consistent());
    store::save(disk, &state_dir.join(FILE_NAME), decided, MAGIC, VERSION)
}

/// The key of a build: everything that decides the graph besides the files' bytes, that is the
/// graph's key (see [`graph_key`]) and the targets.
pub fn key(graph_key: &Hash, targets: &Targets) -> Hash {
    let mut hasher = blake3::Hasher::new_derive_key("sprig asset graph fast path, version 2");
    hasher.update(graph_key);
    let targets = format!("{:?} {:?} {}", targets.scenes, targets.assets, targets.all);
    hasher.update(&(targets.len() as u64).to_le_bytes());
    hasher.update(targets.as_bytes());
    *hasher.finalize().as_bytes()
}

/// The key of a planned graph (see [`super::snapshot`]): the fast path's key without the targets.
pub fn graph_key(disk: &dyn Disk, kinds: &[&'static dyn DynKind], manifests: &[(ProjectPath, Vec<u8>)]) -> Hash {
    *graph_hasher(disk, "sprig asset graph snapshot, version 1", kinds, manifests).finalize().as_bytes()
}

/// Hashes what decides the graph: this sprig, its kinds and stage versions, every manifest.
fn graph_hasher(
    disk: &dyn Disk,
    context: &str,
    kinds: &[&'static dyn DynKind],
    manifests: &[(ProjectPath, Vec<u8>)],
) -> blake3::Hasher {
    let mut hasher = blake3::Hasher::new_derive_key(context);
    let mut text = |text: &str| {
        hasher.update(&(text.len() as u64).to_le_bytes());
        hasher.update(text.as_bytes());
    };
    text(env!("CARGO_PKG_VERSION"));
    text(&super::state::VERSION.to_string());
    // The binary itself: another build of sprig may parse or convert differently.
    match std::env::current_exe().and_then(|binary| disk.stat(&binary)) {
        Ok(stat) => text(&format!("{:?}", stat.sig)),
        Err(_) => text(&format!("unknown binary {}", std::process::id())),
    }
    for kind in kinds {
        text(kind.table());
        text(kind.stage().name);
        text(&kind.stage().format_version.to_string());
    }
    text(&format!("{} manifests", manifests.len()));
    for (path, bytes) in manifests {
        text(path.as_str());
        text(&blake3::hash(bytes).to_hex());
    }
    hasher
}

/// Forgets the fast path (before a build that may change anything, and on clean).
pub fn remove(project: &Project) {
    let _ = project.disk().remove_file(&project.state_dir().join(FILE_NAME));
}
