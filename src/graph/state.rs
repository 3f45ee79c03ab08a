//! The state, `build-out/.sprig/state`: for every node built, the key it was built with, the
//! components of that key (so `--explain` can say which one changed), the extra inputs its stage
//! reported, and the hash of every output.
//!
//! The file is a log, as ninja's `.ninja_log` is: a header, then records appended one after the
//! other, each framed by its length and a checksum; the last record of a node wins. A save appends
//! the records that changed (one node rebuilt costs one record, not a rewrite of every node's), and
//! when the log holds more than three times as many records as there are nodes it is compacted:
//! rewritten whole, atomically, with one record per node. A record is appended only after all of
//! the node's outputs were renamed into place. A kill while appending leaves a torn last record,
//! which its length or checksum gives away: reading stops at the first record that is not whole
//! and intact, and the next append cuts the file there. A kill while compacting leaves the old log
//! (the rewrite is atomic). Either way the records read describe files really on disk, or files
//! that no longer match them, which the next build detects by hash.

use std::collections::{BTreeSet, HashMap};
use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::files::Hash;
use super::paths::Project;

const MAGIC: &[u8] = b"sprig-graph-state\n";
/// Bumped whenever the record layout or the key recipe changes: another version means starting
/// over (every node rebuilds), never trusting what the file says.
pub const VERSION: u32 = 2;
pub(crate) const FILE_NAME: &str = "state";
const HEADER_LEN: u64 = MAGIC.len() as u64 + 4;
/// Bytes of blake3 that end each record: enough to tell a torn or damaged record.
const CHECK_LEN: usize = 16;
/// Compaction: a log of more records than this, and more than [`COMPACTION_RATIO`] times the
/// number of nodes, is rewritten (ninja's figures).
const COMPACTION_MIN: usize = 100;
const COMPACTION_RATIO: usize = 3;
/// For the crash tests: compact whenever the log holds more records than this.
const COMPACT_ABOVE_VARIABLE: &str = "SPRIG_STATE_COMPACT_ABOVE";

/// What the state remembers about one node's last successful build.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct NodeRecord {
    pub key: Hash,
    pub stage: String,
    pub format_version: u32,
    pub platform: String,
    pub params_json: String,
    /// Declared inputs in order, with the content hash the build used.
    pub inputs: Vec<(String, Hash)>,
    /// Files the stage read beyond its declared inputs.
    pub extra_inputs: Vec<(String, Hash)>,
    pub outputs: Vec<(String, Hash)>,
}

/// One record of the log.
#[derive(Deserialize)]
enum Entry {
    Put(String, NodeRecord),
    Remove(String),
}

/// The same layout as [`Entry`], borrowed for writing.
#[derive(Serialize)]
enum EntryRef<'a> {
    Put(&'a str, &'a NodeRecord),
    Remove(&'a str),
}

/// Where the log stands: what a run that appends needs to know about the file.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct LogPosition {
    /// Bytes of whole, intact records (and the header); 0 when there is no usable file.
    pub len: u64,
    /// Records in those bytes.
    pub entries: u64,
}

/// Every node's record, by node id (or, see [`State::load_some`], the records of some nodes).
#[derive(Debug, Default)]
pub struct State {
    nodes: HashMap<String, NodeRecord>,
    /// Where each node's record starts in the log.
    offsets: HashMap<String, u64>,
    /// Nodes whose record changed since the last save.
    pending: BTreeSet<String>,
    log: LogPosition,
    /// Holds only some nodes' records: never compacted or pruned from here.
    partial: bool,
    /// The file must be rewritten whole (missing header, another version).
    rewrite: bool,
    /// A record changed during this run (saved or not).
    touched: bool,
}

impl State {
    /// Loads the state. Missing means a first build; unusable means starting over, with a note.
    pub fn load(project: &Project) -> (Self, Option<String>) {
        let path = file(project);
        let bytes = match project.disk().read(&path) {
            Ok(bytes) => bytes,
            Err(error) if error.kind() == std::io::ErrorKind::NotFound => {
                return (Self { rewrite: true, ..Self::default() }, None);
            }
            Err(error) => return (Self::starting_over(), Some(ignored(&format!("cannot read it ({error})")))),
        };
        if let Err(why) = check_header(&bytes) {
            return (Self::starting_over(), Some(ignored(&why)));
        }
        let mut state = Self::default();
        let mut at = HEADER_LEN as usize;
        while let Some((entry, next)) = decode_at(&bytes, at) {
            match entry {
                Entry::Put(id, record) => {
                    state.offsets.insert(id.clone(), at as u64);
                    state.nodes.insert(id, record);
                }
                Entry::Remove(id) => {
                    state.offsets.remove(&id);
                    state.nodes.remove(&id);
                }
            }
            state.log.entries += 1;
            at = next;
        }
        state.log.len = at as u64;
        (state, None)
    }

    /// The records of the nodes at `offsets` (node id, where its record starts), from a log known
    /// to stand at `log` (the fast path checked its signature). `None` when a record is not there.
    pub fn load_some(project: &Project, log: LogPosition, offsets: &[(&str, u64)]) -> Option<Self> {
        let path = file(project);
        let mut state = Self { log, partial: true, ..Self::default() };
        for &(id, offset) in offsets {
            let length = project.disk().read_at(&path, offset, 4).ok()?;
            let length = u32::from_le_bytes(length.try_into().ok()?) as usize;
            let bytes = project.disk().read_at(&path, offset, 4 + length + CHECK_LEN).ok()?;
            match decode_at(&bytes, 0)? {
                (Entry::Put(found, record), _) if found == id => {
                    state.nodes.insert(found, record);
                    state.offsets.insert(id.to_owned(), offset);
                }
                _ => return None,
            }
        }
        Some(state)
    }

    fn starting_over() -> Self {
        Self { rewrite: true, ..Self::default() }
    }

    pub fn get(&self, id: &str) -> Option<&NodeRecord> {
        self.nodes.get(id)
    }

    pub fn insert(&mut self, id: &str, record: NodeRecord) {
        if self.nodes.get(id) != Some(&record) {
            self.nodes.insert(id.to_owned(), record);
            self.pending.insert(id.to_owned());
            self.touched = true;
        }
    }

    pub fn remove(&mut self, id: &str) {
        if self.nodes.remove(id).is_some() {
            self.pending.insert(id.to_owned());
            self.touched = true;
        }
    }

    /// Drops records of nodes that no longer exist.
    pub fn retain(&mut self, keep: impl Fn(&str) -> bool) {
        assert!(!self.partial, "pruning a partial state would forget nodes it never loaded");
        let gone: Vec<String> = self.nodes.keys().filter(|id| !keep(id)).cloned().collect();
        for id in gone {
            self.remove(&id);
        }
    }

    pub fn records(&self) -> impl Iterator<Item = (&String, &NodeRecord)> {
        self.nodes.iter()
    }

    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// Whether a save has something to write.
    pub fn is_changed(&self) -> bool {
        !self.pending.is_empty() || self.rewrite
    }

    /// Whether a record changed during this run, saved since or not (what decides rewriting
    /// `build-out/manifest.json`).
    pub fn is_touched(&self) -> bool {
        self.touched || self.rewrite
    }

    /// Where `id`'s record starts in the log, once saved.
    pub fn offset(&self, id: &str) -> Option<u64> {
        self.offsets.get(id).copied()
    }

    pub fn log(&self) -> LogPosition {
        self.log
    }

    /// Whether saving now would compact the log (a partial state cannot: the caller loads the
    /// whole state first).
    pub fn wants_compaction(&self, live: usize) -> bool {
        let entries = self.log.entries as usize + self.pending.len();
        let bound = match std::env::var(COMPACT_ABOVE_VARIABLE).ok().and_then(|value| value.trim().parse().ok()) {
            Some(bound) => bound,
            None => COMPACTION_MIN.max(live * COMPACTION_RATIO),
        };
        self.rewrite || entries > bound
    }

    /// Appends the records that changed, or compacts the log when it has grown past its bound.
    pub fn save(&mut self, project: &Project) -> anyhow::Result<()> {
        if !self.partial && self.wants_compaction(self.nodes.len()) {
            return self.compact(project);
        }
        if self.pending.is_empty() {
            return Ok(());
        }
        let path = file(project);
        let mut bytes = Vec::new();
        let start = if self.log.len == 0 {
            bytes.extend_from_slice(MAGIC);
            bytes.extend_from_slice(&VERSION.to_le_bytes());
            0
        } else {
            self.log.len
        };
        let mut placed = Vec::with_capacity(self.pending.len());
        for id in &self.pending {
            let offset = start + bytes.len() as u64;
            match self.nodes.get(id) {
                Some(record) => {
                    encode(&mut bytes, &EntryRef::Put(id, record))?;
                    placed.push((id.clone(), Some(offset)));
                }
                None => {
                    encode(&mut bytes, &EntryRef::Remove(id))?;
                    placed.push((id.clone(), None));
                }
            }
        }
        project.disk().create_dir_all(&project.state_dir())?;
        project.disk().append(&path, start, &bytes)?;
        self.log.len = start + bytes.len() as u64;
        self.log.entries += placed.len() as u64;
        for (id, offset) in placed {
            match offset {
                Some(offset) => self.offsets.insert(id, offset),
                None => self.offsets.remove(&id),
            };
        }
        self.pending.clear();
        Ok(())
    }

    /// Rewrites the log with one record per node, sorted by id, atomically.
    pub fn compact(&mut self, project: &Project) -> anyhow::Result<()> {
        let mut ids: Vec<&String> = self.nodes.keys().collect();
        ids.sort_unstable();
        let mut bytes = Vec::with_capacity(HEADER_LEN as usize + 256 * ids.len());
        bytes.extend_from_slice(MAGIC);
        bytes.extend_from_slice(&VERSION.to_le_bytes());
        let mut offsets = HashMap::with_capacity(ids.len());
        for id in ids {
            offsets.insert(id.clone(), bytes.len() as u64);
            encode(&mut bytes, &EntryRef::Put(id, &self.nodes[id]))?;
        }
        project.disk().create_dir_all(&project.state_dir())?;
        project.disk().write_atomic(&file(project), &bytes)?;
        self.log = LogPosition { len: bytes.len() as u64, entries: offsets.len() as u64 };
        self.offsets = offsets;
        self.pending.clear();
        self.rewrite = false;
        Ok(())
    }
}

fn file(project: &Project) -> PathBuf {
    project.state_dir().join(FILE_NAME)
}

fn ignored(why: &str) -> String {
    format!("build state ignored: {why}; every node in the build will be rebuilt")
}

fn check_header(bytes: &[u8]) -> Result<(), String> {
    if bytes.len() < HEADER_LEN as usize || !bytes.starts_with(MAGIC) {
        return Err("not a sprig file of this kind".into());
    }
    let found = u32::from_le_bytes(bytes[MAGIC.len()..HEADER_LEN as usize].try_into().unwrap_or_default());
    if found != VERSION {
        return Err(format!("written in format {found}, this sprig uses {VERSION}"));
    }
    Ok(())
}

/// Appends one framed record: length, postcard payload, checksum.
fn encode(bytes: &mut Vec<u8>, entry: &EntryRef<'_>) -> anyhow::Result<()> {
    let payload = postcard::to_stdvec(entry)?;
    bytes.extend_from_slice(&(payload.len() as u32).to_le_bytes());
    bytes.extend_from_slice(&payload);
    bytes.extend_from_slice(&blake3::hash(&payload).as_bytes()[..CHECK_LEN]);
    Ok(())
}

/// The record at `at` and where the next one starts; `None` at the end or at a torn or damaged
/// record.
fn decode_at(bytes: &[u8], at: usize) -> Option<(Entry, usize)> {
    let length = u32::from_le_bytes(bytes.get(at..at + 4)?.try_into().ok()?) as usize;
    let payload = bytes.get(at + 4..at + 4 + length)?;
    let check = bytes.get(at + 4 + length..at + 4 + length + CHECK_LEN)?;
    if &blake3::hash(payload).as_bytes()[..CHECK_LEN] != check {
        return None;
    }
    let entry = postcard::from_bytes(payload).ok()?;
    Some((entry, at + 4 + length + CHECK_LEN))
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use super::*;
    use crate::graph::disk::Disk;
    use crate::graph::disk::memory::MemoryDisk;

    fn record(seed: u8) -> NodeRecord {
        NodeRecord {
            key: [seed; 32],
            stage: "copy".into(),
            format_version: 1,
            platform: "pc".into(),
            params_json: "{}".into(),
            inputs: vec![("assets-src/a".into(), [seed; 32])],
            extra_inputs: Vec::new(),
            outputs: vec![(format!("build-out/{seed}"), [seed.wrapping_add(1); 32])],
        }
    }

    fn project() -> (Arc<MemoryDisk>, Project) {
        let disk = Arc::new(MemoryDisk::new());
        disk.create_dir_all(std::path::Path::new("/p/assets-src")).expect("folder");
        let project = Project::open_on(disk.clone(), std::path::Path::new("/p")).expect("project");
        (disk, project)
    }

    fn loaded(project: &Project) -> HashMap<String, NodeRecord> {
        let (state, note) = State::load(project);
        assert_eq!(note, None);
        state.nodes
    }

    #[test]
    fn appended_records_replay_to_the_last_of_each_node() {
        let (_disk, project) = project();
        let (mut state, _) = State::load(&project);
        state.insert("a", record(1));
        state.insert("b", record(2));
        state.save(&project).expect("save");
        let first_len = state.log().len;
        state.insert("a", record(3));
        state.remove("b");
        state.insert("c", record(4));
        state.save(&project).expect("save");
        assert!(state.log().len > first_len, "the second save appended");
        assert_eq!(state.log().entries, 5);
        let expected: HashMap<String, NodeRecord> =
            [("a".to_owned(), record(3)), ("c".to_owned(), record(4))].into_iter().collect();
        assert_eq!(loaded(&project), expected);
        // Loading some records by their offsets gives the same records.
        let (full, _) = State::load(&project);
        let offsets = [("a", full.offset("a").expect("a")), ("c", full.offset("c").expect("c"))];
        let some = State::load_some(&project, full.log(), &offsets).expect("some");
        assert_eq!(some.nodes, expected);
        assert!(State::load_some(&project, full.log(), &[("c", offsets[0].1)]).is_none(), "another node's record");
    }

    #[test]
    fn a_torn_or_damaged_record_ends_the_log_and_the_next_append_cuts_it_off() {
        let (disk, project) = project();
        let path = file(&project);
        let (mut state, _) = State::load(&project);
        state.insert("a", record(1));
        state.save(&project).expect("save");
        let good = disk.read(&path).expect("read");
        state.insert("b", record(2));
        state.save(&project).expect("save");
        let whole = disk.read(&path).expect("read");
        // Every cut inside the second record (a kill while appending) keeps exactly the first.
        for cut in good.len()..whole.len() {
            disk.write(&path, &whole[..cut]);
            assert_eq!(loaded(&project).keys().collect::<Vec<_>>(), ["a"], "cut at {cut}");
        }
        // A flipped byte in the second record, then an append: the damage is cut off.
        let mut damaged = whole.clone();
        damaged[good.len() + 6] ^= 1;
        disk.write(&path, &damaged);
        let (mut state, _) = State::load(&project);
        assert_eq!(state.log().len, good.len() as u64);
        state.insert("c", record(3));
        state.save(&project).expect("save");
        let mut keys: Vec<String> = loaded(&project).into_keys().collect();
        keys.sort();
        assert_eq!(keys, ["a", "c"]);
    }

    #[test]
    fn a_log_past_its_bound_is_compacted_to_one_record_per_node() {
        let (disk, project) = project();
        let (mut state, _) = State::load(&project);
        for round in 0..60u8 {
            state.insert("a", record(round));
            state.insert("b", record(round.wrapping_add(100)));
            state.save(&project).expect("save");
            assert!(state.log().entries as usize <= COMPACTION_MIN + 2, "round {round}: never compacted");
        }
        let (reloaded, _) = State::load(&project);
        assert_eq!(reloaded.log(), state.log());
        assert_eq!(reloaded.nodes.get("a"), Some(&record(59)));
        assert_eq!(reloaded.nodes.get("b"), Some(&record(159)));
        let bytes = disk.read(&file(&project)).expect("read");
        assert_eq!(bytes.len() as u64, state.log().len);
        // Another version or kind of file: ignored with a note, and rewritten whole.
        disk.write(&file(&project), b"sprig-graph-state\n\x01\x00\x00\x00");
        let (mut state, note) = State::load(&project);
        assert!(note.expect("note").contains("written in format 1"));
        state.insert("a", record(1));
        state.save(&project).expect("save");
        assert_eq!(loaded(&project).len(), 1);
    }
}
