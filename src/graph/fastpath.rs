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

//!
//! The file is made of fixed-size records, so that a no-op reads it without decoding anything
//! and the change path rewrites only the records it changed, in place: it first clears the
//! file's seal (one byte), then writes the records of the files it looked at and the nodes whose
//! state records moved, the signatures of sprig's own files, and the seal again. A file whose
//! seal is clear (a build was killed in between) is not used: the ordinary path decides every
//! node and writes the file anew. Every index in it is checked against its bounds on reading.

use super::disk::{Disk, FileKind, FileSig};
use super::files::Hash;
use super::kind::DynKind;
use super::paths::{self, Project, ProjectPath, Root};
use super::plan::Targets;
use super::state::LogPosition;

const MAGIC: &[u8] = b"sprig-fastpath\n";
const VERSION: u32 = 3;
const FILE_NAME: &str = "fastpath";
/// `records` entry of a node without a record.
pub const NO_RECORD: u64 = u64::MAX;
/// A file's `manifest_at` when `build-out/manifest.json` has no line for it.
const NO_LINE: u64 = u64::MAX;

/// Where the fields lie. The seal byte is 1 when the file is whole and consistent.
const SEAL_AT: usize = MAGIC.len() + 4;
/// Key 32, nodes 8, selected 8, then counts of files, users, excluded, unused, string bytes.
const HEAD_AT: usize = SEAL_AT + 1;
const HEAD_LEN: usize = 32 + 8 + 8 + 5 * 4;
const HEAD_CHECK_LEN: usize = 16;
/// Log length, log entries, live records: rewritten by each change.
const LOG_AT: usize = HEAD_AT + HEAD_LEN + HEAD_CHECK_LEN;
const OWN_AT: usize = LOG_AT + 24;
/// sprig's own files, in their slots: present (1 byte) and signature (32).
const OWN_FILES: [(&str, &str); 3] = [
    ("build-out/.sprig/state", super::state::FILE_NAME),
    ("build-out/.sprig/stat-cache", super::files::CACHE_FILE_NAME),
    (paths::OUTPUT_DIR_MANIFEST, ""),
];
const OWN_LEN: usize = 33;
const FILES_AT: usize = OWN_AT + OWN_FILES.len() * OWN_LEN;
/// One file: path (offset and length in the strings), signature 32, hash 32, racy 1, three bytes
/// unused, where its users end 4, where its line starts in `build-out/manifest.json` 8.
const FILE_LEN: usize = 8 + 32 + 32 + 4 + 4 + 8;
/// The part of a file's record the change path rewrites: signature, hash, racy.
const FILE_SIG_AT: usize = 8;
const FILE_SIG_LEN: usize = 65;

/// One file the build looked at.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tracked<'a> {
    pub path: &'a str,
    pub sig: FileSig,
    pub hash: Hash,
    /// Changed so recently that the signature proves nothing: always looked at again.
    pub racy: bool,
}

/// The decided graph of a build, as [`write()`] takes it.
#[derive(Debug)]
pub struct Decided<'a> {
    pub key: Hash,
    pub nodes: u64,
    pub selected: u64,
    pub unused: Vec<&'a str>,
    /// Nodes outside the selection.
    pub excluded: Vec<u32>,
    /// Sorted by path.
    pub files: Vec<Tracked<'a>>,
    /// Per file, where its nodes end in `users` (file `i` concerns `users[ends[i-1]..ends[i]]`).
    pub ends: Vec<u32>,
    pub users: Vec<u32>,
    /// Per node: where its record starts in the state log, or [`NO_RECORD`].
    pub records: Vec<u64>,
    pub log: LogPosition,
    /// Records in the state (of all nodes, selected or not).
    pub live: u64,
}

/// The fast path's file as read: every field read from its bytes when asked for.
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

    /// The decided graph, if the file is sealed, of this version and consistent.
    pub fn decided(&self) -> Option<Loaded<'_>> {
        Loaded::parse(&self.bytes)
    }
}

fn u32_at(bytes: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(bytes[at..at + 4].try_into().expect("four bytes"))
}

fn u64_at(bytes: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(bytes[at..at + 8].try_into().expect("eight bytes"))
}

fn sig_at(bytes: &[u8], at: usize) -> FileSig {
    FileSig {
        size: u64_at(bytes, at),
        mtime_ns: u64_at(bytes, at + 8) as i64,
        ctime_ns: u64_at(bytes, at + 16) as i64,
        inode: u64_at(bytes, at + 24),
    }
}

fn put_sig(bytes: &mut Vec<u8>, sig: &FileSig) {
    for field in [sig.size, sig.mtime_ns as u64, sig.ctime_ns as u64, sig.inode] {
        bytes.extend_from_slice(&field.to_le_bytes());
    }
}

/// The decided graph of the last build, read in place from the fast path's bytes.
#[derive(Clone, Copy)]
pub struct Loaded<'a> {
    bytes: &'a [u8],
    pub key: Hash,
    pub nodes: u64,
    pub selected: u64,
    files: usize,
    users_at: usize,
    records_at: usize,
    excluded_at: usize,
    excluded: usize,
    unused_at: usize,
    unused: usize,
    strings_at: usize,
    pub log: LogPosition,
    /// Records in the state (of all nodes, selected or not).
    pub live: u64,
}

impl std::fmt::Debug for Loaded<'_> {
    fn fmt(&self, formatter: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        formatter.debug_struct("Loaded").field("files", &self.files).field("nodes", &self.nodes).finish()
    }
}

impl<'a> Loaded<'a> {
    fn parse(bytes: &'a [u8]) -> Option<Self> {
        if bytes.len() < FILES_AT || !bytes.starts_with(MAGIC) || u32_at(bytes, MAGIC.len()) != VERSION {
            return None;
        }
        if bytes[SEAL_AT] != 1 {
            return None;
        }
        let head = &bytes[HEAD_AT..HEAD_AT + HEAD_LEN];
        if blake3::hash(head).as_bytes()[..HEAD_CHECK_LEN] != bytes[HEAD_AT + HEAD_LEN..LOG_AT] {
            return None;
        }
        let key: Hash = head[..32].try_into().ok()?;
        let counts: Vec<usize> = (0..5).map(|field| u32_at(head, 48 + 4 * field) as usize).collect();
        let (files, users, excluded, unused, strings) = (counts[0], counts[1], counts[2], counts[3], counts[4]);
        let nodes = u64_at(head, 32);
        let users_at = FILES_AT.checked_add(files.checked_mul(FILE_LEN)?)?;
        let records_at = users_at.checked_add(users.checked_mul(4)?)?;
        let excluded_at = records_at.checked_add(usize::try_from(nodes).ok()?.checked_mul(8)?)?;
        let unused_at = excluded_at.checked_add(excluded.checked_mul(4)?)?;
        let strings_at = unused_at.checked_add(unused.checked_mul(8)?)?;
        if strings_at.checked_add(strings)? != bytes.len() {
            return None;
        }
        let loaded = Self {
            bytes,
            key,
            nodes,
            selected: u64_at(head, 40),
            files,
            users_at,
            records_at,
            excluded_at,
            excluded,
            unused_at,
            unused,
            strings_at,
            log: LogPosition { len: u64_at(bytes, LOG_AT), entries: u64_at(bytes, LOG_AT + 8) },
            live: u64_at(bytes, LOG_AT + 16),
        };
        loaded.is_consistent(users, strings).then_some(loaded)
    }

    /// Every index within its bounds, every path a string of the file, the paths sorted.
    fn is_consistent(&self, users: usize, strings: usize) -> bool {
        let mut end = 0;
        let mut previous: Option<&str> = None;
        for index in 0..self.files {
            let at = FILES_AT + index * FILE_LEN;
            let (start, len) = (u32_at(self.bytes, at) as usize, u32_at(self.bytes, at + 4) as usize);
            if start.checked_add(len).is_none_or(|stop| stop > strings) {
                return false;
            }
            let Ok(path) = std::str::from_utf8(&self.bytes[self.strings_at + start..self.strings_at + start + len])
            else {
                return false;
            };
            if previous.is_some_and(|previous| previous >= path) {
                return false;
            }
            previous = Some(path);
            let users_end = u32_at(self.bytes, at + 76) as usize;
            if users_end < end || users_end > users {
                return false;
            }
            end = users_end;
        }
        let nodes = self.nodes;
        end == users
            && (0..users).all(|index| u64::from(u32_at(self.bytes, self.users_at + 4 * index)) < nodes)
            && (0..self.excluded).all(|index| u64::from(u32_at(self.bytes, self.excluded_at + 4 * index)) < nodes)
            && (0..self.unused).all(|index| self.string(self.unused_at + 8 * index).is_some())
    }

    /// The string whose offset and length are at `at`.
    fn string(&self, at: usize) -> Option<&'a str> {
        let (start, len) = (u32_at(self.bytes, at) as usize, u32_at(self.bytes, at + 4) as usize);
        let start = self.strings_at.checked_add(start)?;
        std::str::from_utf8(self.bytes.get(start..start.checked_add(len)?)?).ok()
    }

    pub fn files_len(&self) -> usize {
        self.files
    }

    pub fn file(&self, index: usize) -> Tracked<'a> {
        let at = FILES_AT + index * FILE_LEN;
        Tracked {
            path: self.string(at).unwrap_or_default(),
            sig: sig_at(self.bytes, at + FILE_SIG_AT),
            hash: self.bytes[at + 40..at + 72].try_into().expect("32 bytes"),
            racy: self.bytes[at + 72] != 0,
        }
    }

    pub fn files(&self) -> impl Iterator<Item = Tracked<'a>> + '_ {
        (0..self.files).map(|index| self.file(index))
    }

    /// Where file `index`'s line starts in `build-out/manifest.json`.
    pub fn manifest_line(&self, index: usize) -> Option<u64> {
        let line = u64_at(self.bytes, FILES_AT + index * FILE_LEN + 80);
        (line != NO_LINE).then_some(line)
    }

    fn users_end(&self, index: usize) -> usize {
        u32_at(self.bytes, FILES_AT + index * FILE_LEN + 76) as usize
    }

    /// The nodes file `index` concerns.
    pub fn users_of(&self, index: usize) -> Vec<u32> {
        let start = if index == 0 { 0 } else { self.users_end(index - 1) };
        (start..self.users_end(index)).map(|user| u32_at(self.bytes, self.users_at + 4 * user)).collect()
    }

    /// The index of the file at `path`.
    pub fn find(&self, path: &str) -> Option<usize> {
        let (mut low, mut high) = (0, self.files);
        while low < high {
            let middle = (low + high) / 2;
            match self.file(middle).path.cmp(path) {
                std::cmp::Ordering::Less => low = middle + 1,
                std::cmp::Ordering::Greater => high = middle,
                std::cmp::Ordering::Equal => return Some(middle),
            }
        }
        None
    }

    /// The files at `path` or under the folder `path` (a project path, as stored).
    pub fn files_under<'s>(&'s self, path: &'s str) -> impl Iterator<Item = usize> + 's {
        let path = path.trim_end_matches('/');
        let (mut low, mut high) = (0, self.files);
        while low < high {
            let middle = (low + high) / 2;
            if self.file(middle).path < path { low = middle + 1 } else { high = middle }
        }
        // Sorted, so every path starting with `path` follows; `a.txt` sorts between `a` and `a/x`.
        (low..self.files).take_while(move |&index| self.file(index).path.starts_with(path)).filter(move |&index| {
            let rest = &self.file(index).path[path.len()..];
            rest.is_empty() || rest.starts_with('/') || path.is_empty()
        })
    }

    /// Where node `index`'s record starts in the state log, or [`NO_RECORD`].
    pub fn record(&self, index: usize) -> u64 {
        u64_at(self.bytes, self.records_at + 8 * index)
    }

    pub fn is_excluded(&self, index: u32) -> bool {
        (0..self.excluded).any(|at| u32_at(self.bytes, self.excluded_at + 4 * at) == index)
    }

    pub fn excluded(&self) -> Vec<u32> {
        (0..self.excluded).map(|at| u32_at(self.bytes, self.excluded_at + 4 * at)).collect()
    }

    pub fn unused(&self) -> Vec<&'a str> {
        (0..self.unused).filter_map(|index| self.string(self.unused_at + 8 * index)).collect()
    }

    /// Whether sprig's own files have the signatures the file holds (or are absent as they were).
    fn own_files_unchanged(&self, project: &Project) -> bool {
        OWN_FILES.iter().enumerate().all(|(slot, (path, _))| {
            let at = OWN_AT + slot * OWN_LEN;
            let found = project.disk().lstat(&project.root.join(path)).ok();
            match (self.bytes[at], found) {
                (0, None) => true,
                (1, Some(stat)) => stat.kind == FileKind::File && stat.sig == sig_at(self.bytes, at + 1),
                _ => false,
            }
        })
    }

    /// Everything, as [`write()`] takes it (for the change path's rare whole rewrite).
    pub fn to_decided(&self) -> Decided<'a> {
        Decided {
            key: self.key,
            nodes: self.nodes,
            selected: self.selected,
            unused: self.unused(),
            excluded: self.excluded(),
            files: self.files().collect(),
            ends: (0..self.files).map(|index| self.users_end(index) as u32).collect(),
            users: (0..if self.files == 0 { 0 } else { self.users_end(self.files - 1) })
                .map(|user| u32_at(self.bytes, self.users_at + 4 * user))
                .collect(),
            records: (0..self.nodes as usize).map(|index| self.record(index)).collect(),
            log: self.log,
            live: self.live,
        }
    }
}

/// What the stat pass found.
#[derive(Debug, PartialEq, Eq)]
pub enum Look {
    /// Nothing changed: every selected node is up to date.
    NoOp,
    /// These files (indices into the decided graph's files) changed, and none of sprig's own.
    Changed(Vec<u32>),
    /// One of sprig's own files changed (another run, a hand edit): take the ordinary path.
    OwnFilesChanged,
}

/// Stats every file the decided graph lists, on `threads` threads.
pub fn look(project: &Project, decided: &Loaded<'_>, threads: usize) -> Look {
    look_at(project, decided, threads, None)
}

/// [`look`], but of the files `only` names (indices, sorted) alone: a watcher's hint, trusted.
///
/// The calling thread and `threads - 1` scoped threads take pieces in turn: a no-op is this
/// pass alone, and starting a rayon pool (and its idle workers' spinning) would cost more than
/// the threads' share of the stats.
pub fn look_at(project: &Project, decided: &Loaded<'_>, threads: usize, only: Option<&[u32]>) -> Look {
    if !decided.own_files_unchanged(project) {
        return Look::OwnFilesChanged;
    }
    let all: Vec<u32>;
    let indices = match only {
        Some(only) => only,
        None => {
            all = (0..decided.files_len() as u32).collect();
            &all
        }
    };
    // Runs of files in one folder (the paths are sorted), in pieces the threads share out: each
    // piece opens its folder once.
    let mut pieces: Vec<(&str, &[u32])> = Vec::new();
    let mut start = 0;
    while start < indices.len() {
        let folder = folder_of(decided.file(indices[start] as usize).path);
        let mut end = start + 1;
        while end < indices.len()
            && end - start < PIECE
            && folder_of(decided.file(indices[end] as usize).path) == folder
        {
            end += 1;
        }
        pieces.push((folder, &indices[start..end]));
        start = end;
    }
    let disk = project.disk();
    let changed_in = |(folder, piece): &(&str, &[u32]), changed: &mut Vec<u32>| {
        let files: Vec<Tracked<'_>> = piece.iter().map(|&index| decided.file(index as usize)).collect();
        let names: Vec<&str> =
            files.iter().map(|file| &file.path[folder.len() + usize::from(!folder.is_empty())..]).collect();
        let stats = disk.lstat_in(&project.root.join(folder), &names);
        changed.extend(
            piece
                .iter()
                .zip(files.iter().zip(stats))
                .filter(|(_, (file, stat))| {
                    file.racy || !stat.as_ref().is_ok_and(|stat| stat.kind == FileKind::File && stat.sig == file.sig)
                })
                .map(|(&index, _)| index),
        );
    };
    let next = std::sync::atomic::AtomicUsize::new(0);
    let share = || {
        let mut changed = Vec::new();
        loop {
            let at = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            let Some(piece) = pieces.get(at) else { return changed };
            changed_in(piece, &mut changed);
        }
    };
    let helpers = threads.clamp(1, pieces.len().max(1)) - 1;
    let mut changed = std::thread::scope(|scope| {
        let spawned: Vec<_> = (0..helpers).map(|_| scope.spawn(share)).collect();
        let mut changed = share();
        for helper in spawned {
            changed.extend(helper.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic)));
        }
        changed
    });
    changed.sort_unstable();
    if changed.is_empty() { Look::NoOp } else { Look::Changed(changed) }
}

/// Files one task of the stat pass looks at.
const PIECE: usize = 1024;

/// The folder part of a project path (`""` for a path without one).
fn folder_of(path: &str) -> &str {
    path.rfind('/').map_or("", |slash| &path[..slash])
}

/// Clears the seal before a build that may change files the fast path describes: until
/// [`patch`] seals it again, the file is not used.
pub fn unseal(project: &Project) -> anyhow::Result<()> {
    project.disk().write_at(&project.state_dir().join(FILE_NAME), SEAL_AT as u64, &[0])
}

/// What a change path rewrites in place.
#[derive(Debug, Default)]
pub struct Patch {
    /// File index, and what it is now.
    pub files: Vec<(usize, FileSig, Hash, bool)>,
    /// Node index, and where its record starts now.
    pub records: Vec<(usize, u64)>,
    pub log: LogPosition,
    pub live: u64,
}

/// Writes `patch` into the file `decided` was read from (unsealed by [`unseal`]), the signatures
/// sprig's own files have now, and the seal.
pub fn patch(project: &Project, decided: &Loaded<'_>, patch: &Patch) -> anyhow::Result<()> {
    let disk = project.disk();
    let path = project.state_dir().join(FILE_NAME);
    for &(index, sig, hash, racy) in &patch.files {
        let mut bytes = Vec::with_capacity(FILE_SIG_LEN);
        put_sig(&mut bytes, &sig);
        bytes.extend_from_slice(&hash);
        bytes.push(u8::from(racy));
        disk.write_at(&path, (FILES_AT + index * FILE_LEN + FILE_SIG_AT) as u64, &bytes)?;
    }
    for &(index, offset) in &patch.records {
        disk.write_at(&path, (decided.records_at + 8 * index) as u64, &offset.to_le_bytes())?;
    }
    let mut tail = Vec::with_capacity(24 + OWN_FILES.len() * OWN_LEN);
    for field in [patch.log.len, patch.log.entries, patch.live] {
        tail.extend_from_slice(&field.to_le_bytes());
    }
    own_signatures(project, &mut tail)?;
    disk.write_at(&path, LOG_AT as u64, &tail)?;
    disk.write_at(&path, SEAL_AT as u64, &[1])
}

/// The slots of sprig's own files as they are now; an error when `build-out/manifest.json` is
/// missing (a fast path is only written beside it).
fn own_signatures(project: &Project, bytes: &mut Vec<u8>) -> anyhow::Result<()> {
    for (path, _) in OWN_FILES {
        match project.disk().lstat(&project.root.join(path)) {
            Ok(stat) => {
                bytes.push(1);
                put_sig(bytes, &stat.sig);
            }
            Err(_) if path == paths::OUTPUT_DIR_MANIFEST => anyhow::bail!("{path} is missing"),
            Err(_) => bytes.extend_from_slice(&[0; OWN_LEN]),
        }
    }
    Ok(())
}

/// Writes the decided graph of a build that ended with everything up to date, with the
/// signatures sprig's own files have now and where each output's line starts in
/// `build-out/manifest.json`. Nothing is written when that manifest is missing.
pub fn write(project: &Project, decided: &Decided<'_>) -> anyhow::Result<()> {
    let disk = project.disk();
    let manifest = project.path(&ProjectPath::new(Root::Output, paths::BUILD_MANIFEST));
    let Ok(manifest_bytes) = disk.read(&manifest) else { return Ok(()) };
    let lines = super::outputs::manifest_line_starts(&manifest_bytes);
    let mut strings: Vec<u8> = Vec::new();
    let mut string = |text: &str, bytes: &mut Vec<u8>| {
        bytes.extend_from_slice(&(strings.len() as u32).to_le_bytes());
        bytes.extend_from_slice(&(text.len() as u32).to_le_bytes());
        strings.extend_from_slice(text.as_bytes());
    };
    let mut bytes = Vec::with_capacity(FILES_AT + decided.files.len() * (FILE_LEN + 48) + decided.records.len() * 8);
    bytes.extend_from_slice(MAGIC);
    bytes.extend_from_slice(&VERSION.to_le_bytes());
    bytes.push(1);
    bytes.extend_from_slice(&decided.key);
    bytes.extend_from_slice(&decided.nodes.to_le_bytes());
    bytes.extend_from_slice(&decided.selected.to_le_bytes());
    let strings_len: usize = decided.files.iter().map(|file| file.path.len()).sum::<usize>()
        + decided.unused.iter().map(|name| name.len()).sum::<usize>();
    for count in [decided.files.len(), decided.users.len(), decided.excluded.len(), decided.unused.len(), strings_len] {
        bytes.extend_from_slice(&(count as u32).to_le_bytes());
    }
    let check = blake3::hash(&bytes[HEAD_AT..HEAD_AT + HEAD_LEN]);
    bytes.extend_from_slice(&check.as_bytes()[..HEAD_CHECK_LEN]);
    for field in [decided.log.len, decided.log.entries, decided.live] {
        bytes.extend_from_slice(&field.to_le_bytes());
    }
    own_signatures(project, &mut bytes)?;
    debug_assert_eq!(bytes.len(), FILES_AT);
    for (file, end) in decided.files.iter().zip(&decided.ends) {
        string(file.path, &mut bytes);
        put_sig(&mut bytes, &file.sig);
        bytes.extend_from_slice(&file.hash);
        bytes.extend_from_slice(&[u8::from(file.racy), 0, 0, 0]);
        bytes.extend_from_slice(&end.to_le_bytes());
        let relative = file.path.strip_prefix(paths::OUTPUT_DIR).and_then(|rest| rest.strip_prefix('/'));
        let line = relative.and_then(|relative| lines.get(relative)).copied().unwrap_or(NO_LINE);
        bytes.extend_from_slice(&line.to_le_bytes());
    }
    for user in &decided.users {
        bytes.extend_from_slice(&user.to_le_bytes());
    }
    for record in &decided.records {
        bytes.extend_from_slice(&record.to_le_bytes());
    }
    for excluded in &decided.excluded {
        bytes.extend_from_slice(&excluded.to_le_bytes());
    }
    for name in &decided.unused {
        string(name, &mut bytes);
    }
    bytes.extend_from_slice(&strings);
    debug_assert!(Loaded::parse(&bytes).is_some(), "the fast path written reads back");
    disk.write_atomic(&project.state_dir().join(FILE_NAME), &bytes)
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

#[cfg(test)]
mod tests {
    use std::path::Path;
    use std::sync::Arc;

    use super::*;
    use crate::graph::disk::memory::MemoryDisk;

    fn sig(seed: u64) -> FileSig {
        FileSig { size: seed, mtime_ns: -(seed as i64), ctime_ns: seed as i64 * 3, inode: seed + 7 }
    }

    fn tracked(path: &str, seed: u8) -> Tracked<'_> {
        Tracked { path, sig: sig(u64::from(seed)), hash: [seed; 32], racy: seed % 2 == 1 }
    }

    #[test]
    fn the_decided_graph_reads_back_as_written_patches_in_place_and_is_refused_unsealed_or_damaged() {
        let disk = Arc::new(MemoryDisk::new());
        let line = r#"{"path":"x/b.out","hash":"blake3:00","node":"copy:b"}"#;
        let manifest = format!("{{\"format\":\"m\",\"format_version\":1,\"outputs\":[\n{line}\n]}}\n");
        disk.write(Path::new("/p/assets-src/a.src"), b"a");
        disk.write(Path::new("/p/build-out/manifest.json"), manifest.as_bytes());
        let project = Project::open_on(disk.clone(), Path::new("/p")).expect("project");
        let decided = Decided {
            key: [9; 32],
            nodes: 3,
            selected: 2,
            unused: vec!["copy:c"],
            excluded: vec![2],
            files: vec![tracked("assets-src/a.src", 1), tracked("assets-src/a/z", 2), tracked("build-out/x/b.out", 3)],
            ends: vec![1, 1, 3],
            users: vec![0, 0, 1],
            records: vec![20, NO_RECORD, 44],
            log: LogPosition { len: 99, entries: 3 },
            live: 2,
        };
        write(&project, &decided).expect("write");
        let saved = Saved::read(&project).expect("saved");
        let loaded = saved.decided().expect("sealed and consistent");
        let back = loaded.to_decided();
        assert_eq!(
            (back.key, back.nodes, back.selected, &back.unused, &back.excluded, &back.files),
            (decided.key, decided.nodes, decided.selected, &decided.unused, &decided.excluded, &decided.files)
        );
        assert_eq!((&back.ends, &back.users, &back.records), (&decided.ends, &decided.users, &decided.records));
        assert_eq!((back.log, back.live), (decided.log, decided.live));
        assert_eq!(loaded.users_of(2), [0, 1]);
        assert_eq!(loaded.find("assets-src/a/z"), Some(1));
        assert_eq!(loaded.find("assets-src/b"), None);
        // A folder holds the files under it, not its namesake with a suffix.
        assert_eq!(loaded.files_under("assets-src/a").collect::<Vec<_>>(), [1]);
        assert_eq!(loaded.files_under("build-out").collect::<Vec<_>>(), [2]);
        // The output's line in the build manifest, found where it starts.
        let start = manifest.find(line).expect("line") as u64;
        assert_eq!((loaded.manifest_line(0), loaded.manifest_line(2)), (None, Some(start)));
        // The racy source, the missing source and the missing output all count as changed.
        for threads in [1, 2, 3, 8] {
            assert_eq!(look(&project, &loaded, threads), Look::Changed(vec![0, 1, 2]));
            assert_eq!(look_at(&project, &loaded, threads, Some(&[1])), Look::Changed(vec![1]));
        }

        // Unsealed: not used; patched and sealed again: the patched fields, the rest as it was.
        unseal(&project).expect("unseal");
        assert!(Saved::read(&project).expect("saved").decided().is_none());
        let patched = Patch {
            files: vec![(1, sig(40), [40; 32], false)],
            records: vec![(1, 77)],
            log: LogPosition { len: 150, entries: 4 },
            live: 3,
        };
        patch(&project, &loaded, &patched).expect("patch");
        let saved = Saved::read(&project).expect("saved");
        let again = saved.decided().expect("sealed again").to_decided();
        assert_eq!(again.files[1], Tracked { path: "assets-src/a/z", sig: sig(40), hash: [40; 32], racy: false });
        assert_eq!((again.files[0], again.files[2]), (decided.files[0], decided.files[2]));
        assert_eq!(again.records, [20, 77, 44]);
        assert_eq!((again.log, again.live), (patched.log, patched.live));

        // Damaged: a user beyond the nodes, a cut file, another version.
        let path = project.state_dir().join(FILE_NAME);
        let bytes = disk.read(&path).expect("read");
        let users_at = FILES_AT + 3 * FILE_LEN;
        let mut damaged = bytes.clone();
        damaged[users_at..users_at + 4].copy_from_slice(&3u32.to_le_bytes());
        assert!(Loaded::parse(&damaged).is_none(), "a user beyond the nodes");
        assert!(Loaded::parse(&bytes[..bytes.len() - 1]).is_none(), "cut");
        let mut other = bytes.clone();
        other[MAGIC.len()] ^= 1;
        assert!(Loaded::parse(&other).is_none(), "another version");
        assert!(Loaded::parse(&bytes).is_some());
    }
}
