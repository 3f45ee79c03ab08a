//! The no-op fast path (ninja's lesson: decide nothing that can be precomputed). A build that ends
//! with every selected node up to date writes `build-out/.sprig/fastpath`: a key (this sprig binary,
//! its kinds and stage versions, the content of every manifest, the targets) and the signature of
//! every file the build looked at, sprig's own state files included. The next build with the same
//! key stats those files and, when every signature is unchanged, knows that nothing changed without
//! parsing a manifest or loading the state: same manifests and binary mean the same graph and
//! keys, same signatures mean the same bytes. Any difference takes the ordinary path.

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::disk::{Disk, FileKind, FileSig};
use super::files::Hash;
use super::kind::DynKind;
use super::paths::{Project, ProjectPath};
use super::plan::Targets;
use super::store;

const MAGIC: &[u8] = b"sprig-fastpath\n";
const VERSION: u32 = 1;
const FILE_NAME: &str = "fastpath";

#[derive(Serialize)]
struct Writing<'a> {
    key: Hash,
    nodes: u64,
    selected: u64,
    unused: &'a [String],
    files: Vec<(&'a str, FileSig)>,
}

#[derive(Deserialize)]
struct Reading<'a> {
    key: Hash,
    nodes: u64,
    selected: u64,
    unused: Vec<String>,
    #[serde(borrow)]
    files: Vec<(&'a str, FileSig)>,
}

/// What a hit reports: the counts of the build that wrote the file.
#[derive(Debug)]
pub struct Hit {
    pub nodes: usize,
    pub selected: usize,
    pub unused: Vec<String>,
}

/// The key of a build: everything that decides the graph besides the files' bytes.
pub fn key(
    disk: &dyn Disk,
    kinds: &[&'static dyn DynKind],
    manifests: &[(ProjectPath, Vec<u8>)],
    targets: &Targets,
) -> Hash {
    let mut hasher = graph_hasher(disk, "sprig asset graph fast path, version 1", kinds, manifests);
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

/// `Some` when the last build had this key and no file it looked at changed since.
pub fn check(project: &Project, key: &Hash, pool: &rayon::ThreadPool) -> Option<Hit> {
    let disk = project.disk();
    let bytes = disk.read(&project.state_dir().join(FILE_NAME)).ok()?;
    let stored: Reading<'_> = store::decode_borrowed(&bytes, MAGIC, VERSION).ok()?;
    if stored.key != *key {
        return None;
    }
    let root = &project.root;
    let unchanged = pool.install(|| {
        stored.files.par_iter().all(|(path, sig)| {
            disk.lstat(&root.join(path)).is_ok_and(|stat| stat.kind == FileKind::File && stat.sig == *sig)
        })
    });
    unchanged.then_some(Hit { nodes: stored.nodes as usize, selected: stored.selected as usize, unused: stored.unused })
}

/// Records a build that ended with everything up to date.
pub fn write(
    project: &Project,
    key: &Hash,
    files: &[(&str, FileSig)],
    counts: (usize, usize),
    unused: &[String],
) -> anyhow::Result<()> {
    let mut files = files.to_vec();
    for own in [super::state::FILE_NAME, super::files::CACHE_FILE_NAME] {
        let path = project.state_dir().join(own);
        if let Ok(stat) = project.disk().lstat(&path) {
            files.push((own_path(own), stat.sig));
        }
    }
    files.sort_unstable_by(|a, b| a.0.cmp(b.0));
    let writing = Writing { key: *key, nodes: counts.0 as u64, selected: counts.1 as u64, unused, files };
    store::save(project.disk(), &project.state_dir().join(FILE_NAME), &writing, MAGIC, VERSION)
}

fn own_path(name: &str) -> &'static str {
    match name {
        super::state::FILE_NAME => "build-out/.sprig/state",
        _ => "build-out/.sprig/stat-cache",
    }
}

/// Forgets the fast path (before a build that may change anything, and on clean).
pub fn remove(project: &Project) {
    let _ = project.disk().remove_file(&project.state_dir().join(FILE_NAME));
}
