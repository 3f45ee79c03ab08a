//! The state file, `build-out/.sprig/state`: for every node built, the key it was built with, the
//! components of that key (so `--explain` can say which one changed), the extra inputs its stage
//! reported, and the hash of every output. A record is written only after all of the node's outputs
//! were renamed into place, and the file is replaced atomically, so a build killed at any moment
//! leaves records that describe files really on disk (or files that no longer match them, which the
//! next build detects by hash).

use std::collections::HashMap;

use serde::{Deserialize, Serialize};

use super::files::Hash;
use super::paths::Project;
use super::store::{self, Unusable};

const MAGIC: &[u8] = b"sprig-graph-state\n";
/// Bumped whenever the record layout or the key recipe changes: another version means starting
/// over (every node rebuilds), never trusting what the file says.
pub const VERSION: u32 = 1;
pub(crate) const FILE_NAME: &str = "state";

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

#[derive(Deserialize)]
struct Stored {
    nodes: Vec<(String, NodeRecord)>,
}

/// The same layout as [`Stored`], borrowed for writing.
#[derive(Serialize)]
struct StoredRef<'a> {
    nodes: Vec<(&'a String, &'a NodeRecord)>,
}

/// Every node's record, by node id.
#[derive(Debug, Default)]
pub struct State {
    nodes: HashMap<String, NodeRecord>,
    changed: bool,
}

impl State {
    /// Loads the state. Missing means a first build; unusable means starting over, with a note.
    pub fn load(project: &Project) -> (Self, Option<String>) {
        match store::load::<Stored>(project.disk(), &project.state_dir().join(FILE_NAME), MAGIC, VERSION) {
            Ok(stored) => (Self { nodes: stored.nodes.into_iter().collect(), changed: false }, None),
            Err(Unusable::Missing) => (Self::default(), None),
            Err(Unusable::Invalid(why)) => (
                Self { nodes: HashMap::new(), changed: true },
                Some(format!("build state ignored: {why}; every node in the build will be rebuilt")),
            ),
        }
    }

    pub fn get(&self, id: &str) -> Option<&NodeRecord> {
        self.nodes.get(id)
    }

    pub fn insert(&mut self, id: &str, record: NodeRecord) {
        if self.nodes.get(id) != Some(&record) {
            self.nodes.insert(id.to_owned(), record);
            self.changed = true;
        }
    }

    pub fn remove(&mut self, id: &str) {
        if self.nodes.remove(id).is_some() {
            self.changed = true;
        }
    }

    /// Drops records of nodes that no longer exist.
    pub fn retain(&mut self, keep: impl Fn(&str) -> bool) {
        let before = self.nodes.len();
        self.nodes.retain(|id, _| keep(id));
        self.changed |= self.nodes.len() != before;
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

    pub fn is_changed(&self) -> bool {
        self.changed
    }

    pub fn save(&mut self, project: &Project) -> anyhow::Result<()> {
        let mut nodes: Vec<(&String, &NodeRecord)> = self.nodes.iter().collect();
        nodes.sort_unstable_by(|a, b| a.0.cmp(b.0));
        store::save(project.disk(), &project.state_dir().join(FILE_NAME), &StoredRef { nodes }, MAGIC, VERSION)?;
        self.changed = false;
        Ok(())
    }
}
