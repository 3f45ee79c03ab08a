//! The planned graph kept between runs (`build-out/.sprig/graph`). Parsing and planning every
//! manifest entry costs more than deciding the nodes (about 10 µs per asset, 0.2 s for 20,000), and
//! its result depends only on the manifests' bytes and on this sprig binary: a build whose
//! manifests did not change since the graph was saved loads it from here instead. Another key, or
//! a file that is damaged or of another version, means parsing as usual; nothing here is trusted
//! beyond what the key covers, and every file is still looked at by the build. Each node is stored
//! as bytes of its own, so a run that needs a few nodes ([`View::node`]) decodes only those.

use std::collections::HashMap;
use std::sync::Mutex;

use serde::{Deserialize, Serialize};

use super::files::Hash;
use super::kind::{DynKind, InputUse};
use super::paths::{Project, ProjectPath};
use super::plan::{Graph, Node, NodeInput};
use super::store;

const MAGIC: &[u8] = b"sprig-graph-snapshot\n";
/// Bumped when the layout below changes.
const VERSION: u32 = 2;
pub(crate) const FILE_NAME: &str = "graph";

#[derive(Serialize, Deserialize)]
struct StoredInput<'a> {
    path: &'a str,
    key_only: bool,
    producer: Option<u32>,
    location: Option<&'a str>,
}

#[derive(Serialize, Deserialize)]
struct StoredNode<'a> {
    name: &'a str,
    kind: &'a str,
    location: &'a str,
    folder: &'a str,
    params_json: &'a str,
    #[serde(borrow)]
    inputs: Vec<StoredInput<'a>>,
    #[serde(borrow)]
    outputs: Vec<&'a str>,
    #[serde(borrow)]
    roles: Vec<&'a str>,
    deps: Vec<u32>,
    dependents: Vec<u32>,
}

/// A node's bytes inside the file, decoded only when that node is wanted.
struct Blob<'a>(&'a [u8]);

impl Serialize for Blob<'_> {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_bytes(self.0)
    }
}

impl<'de: 'a, 'a> Deserialize<'de> for Blob<'a> {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        <&'a [u8]>::deserialize(deserializer).map(Blob)
    }
}

#[derive(Serialize, Deserialize)]
struct Stored<'a> {
    key: Hash,
    order: Vec<u32>,
    #[serde(borrow)]
    manifests: Vec<&'a str>,
    #[serde(borrow)]
    nodes: Vec<Blob<'a>>,
}

/// The saved graph's file, read and checked, its nodes still undecoded.
pub struct Saved {
    bytes: Vec<u8>,
}

impl std::fmt::Debug for Saved {
    fn fmt(&self, formatter: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        formatter.write_str("Saved")
    }
}

/// The nodes of a [`Saved`] graph, each decoded on demand (a change that touches a few nodes
/// decodes those, not 20,000).
pub struct View<'a> {
    stored: Stored<'a>,
    kinds: &'a [&'static dyn DynKind],
}

impl std::fmt::Debug for View<'_> {
    fn fmt(&self, formatter: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        formatter.write_str("View")
    }
}

impl Saved {
    /// The file, if it holds a graph saved under `key`.
    pub fn read(project: &Project, key: &Hash) -> Option<Self> {
        let saved = Self { bytes: project.disk().read(&project.state_dir().join(FILE_NAME)).ok()? };
        (saved.stored()?.key == *key).then_some(saved)
    }

    fn stored(&self) -> Option<Stored<'_>> {
        store::decode_borrowed(&self.bytes, MAGIC, VERSION).ok()
    }

    pub fn view<'a>(&'a self, kinds: &'a [&'static dyn DynKind]) -> Option<View<'a>> {
        let stored = self.stored()?;
        (stored.order.len() == stored.nodes.len()).then_some(View { stored, kinds })
    }
}

impl View<'_> {
    pub fn len(&self) -> usize {
        self.stored.nodes.len()
    }

    pub fn is_empty(&self) -> bool {
        self.stored.nodes.is_empty()
    }

    /// Node indices in build order.
    pub fn order(&self) -> impl Iterator<Item = usize> + '_ {
        self.stored.order.iter().map(|&index| index as usize)
    }

    pub fn manifests(&self) -> Option<Vec<ProjectPath>> {
        self.stored.manifests.iter().map(|path| ProjectPath::parse(path)).collect()
    }

    /// Node `index`, with its indices (producers, deps, dependents) those of the whole graph.
    pub fn node(&self, index: usize) -> Option<Node> {
        let count = self.len();
        let node: StoredNode<'_> = postcard::from_bytes(self.stored.nodes.get(index)?.0).ok()?;
        let kind = self.kinds.iter().find(|kind| kind.table() == node.kind)?;
        let stage = kind.stage();
        let params = stage.parse_params(node.params_json).ok()?;
        let mut inputs = Vec::with_capacity(node.inputs.len());
        for input in &node.inputs {
            let producer = match input.producer {
                Some(producer) if (producer as usize) < count => Some(producer as usize),
                Some(_) => return None,
                None => None,
            };
            inputs.push(NodeInput {
                path: ProjectPath::from_stored(input.path)?,
                use_: if input.key_only { InputUse::KeyOnly } else { InputUse::Read },
                producer,
                location: input.location.map(str::to_owned),
            });
        }
        let outputs = node.outputs.iter().map(|path| ProjectPath::from_stored(path)).collect::<Option<Vec<_>>>()?;
        let in_range = |list: &[u32]| list.iter().all(|&other| (other as usize) < count);
        if !in_range(&node.deps) || !in_range(&node.dependents) || node.roles.len() != outputs.len() {
            return None;
        }
        Some(Node {
            id: format!("{}:{}", kind.table(), node.name),
            name: node.name.to_owned(),
            kind: kind.table(),
            location: node.location.to_owned(),
            folder: node.folder.to_owned(),
            stage,
            params,
            params_json: node.params_json.to_owned(),
            inputs,
            outputs,
            roles: node.roles.iter().map(|role| intern(role)).collect(),
            deps: node.deps.iter().map(|&dep| dep as usize).collect(),
            dependents: node.dependents.iter().map(|&dependent| dependent as usize).collect(),
        })
    }

    /// The whole graph.
    pub fn graph(&self) -> Option<Graph> {
        let nodes = (0..self.len()).map(|index| self.node(index)).collect::<Option<Vec<_>>>()?;
        let mut by_name: HashMap<String, Vec<usize>> = HashMap::new();
        for (index, node) in nodes.iter().enumerate() {
            by_name.entry(node.name.clone()).or_default().push(index);
        }
        let order: Vec<usize> = self.order().collect();
        if order.iter().any(|&index| index >= nodes.len()) {
            return None;
        }
        Some(Graph { nodes, order, by_name, manifests: self.manifests()? })
    }
}

/// The graph saved under `key`, if the file holds exactly that.
pub fn load(project: &Project, key: &Hash, kinds: &[&'static dyn DynKind]) -> Option<Graph> {
    Saved::read(project, key)?.view(kinds)?.graph()
}

/// Saves `graph` under `key`, replacing the file atomically.
pub fn save(project: &Project, key: &Hash, graph: &Graph) -> anyhow::Result<()> {
    let mut blobs = Vec::with_capacity(graph.nodes.len());
    for node in &graph.nodes {
        let stored = StoredNode {
            name: &node.name,
            kind: node.kind,
            location: &node.location,
            folder: &node.folder,
            params_json: &node.params_json,
            inputs: node
                .inputs
                .iter()
                .map(|input| StoredInput {
                    path: input.path.as_str(),
                    key_only: input.use_ == InputUse::KeyOnly,
                    producer: input.producer.map(|producer| producer as u32),
                    location: input.location.as_deref(),
                })
                .collect(),
            outputs: node.outputs.iter().map(ProjectPath::as_str).collect(),
            roles: node.roles.clone(),
            deps: node.deps.iter().map(|&dep| dep as u32).collect(),
            dependents: node.dependents.iter().map(|&dependent| dependent as u32).collect(),
        };
        blobs.push(postcard::to_stdvec(&stored)?);
    }
    let stored = Stored {
        key: *key,
        order: graph.order.iter().map(|&index| index as u32).collect(),
        manifests: graph.manifests.iter().map(ProjectPath::as_str).collect(),
        nodes: blobs.iter().map(|blob| Blob(blob)).collect(),
    };
    let state_dir = project.state_dir();
    project.disk().create_dir_all(&state_dir)?;
    store::save(project.disk(), &state_dir.join(FILE_NAME), &stored, MAGIC, VERSION)
}

/// Output roles are `&'static str` declared by the kinds; a loaded graph gets them from here, one
/// allocation per distinct role for the life of the process.
fn intern(role: &str) -> &'static str {
    static ROLES: Mutex<Vec<&'static str>> = Mutex::new(Vec::new());
    let mut roles = ROLES.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    if let Some(found) = roles.iter().find(|known| **known == role) {
        return found;
    }
    let leaked: &'static str = Box::leak(role.to_owned().into_boxed_str());
    roles.push(leaked);
    leaked
}
