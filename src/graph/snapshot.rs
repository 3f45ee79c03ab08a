//! The planned graph kept between runs (`build-out/.sprig/graph`). Parsing and planning every
//! manifest entry costs more than deciding the nodes (about 10 µs per asset, 0.2 s for 20,000), and
//! its result depends only on the manifests' bytes and on this sprig binary: a build whose
//! manifests did not change since the graph was saved loads it from here instead. Another key, or
//! a file that is damaged or of another version, means parsing as usual; nothing here is trusted
//! beyond what the key covers, and every file is still looked at by the build.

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
const VERSION: u32 = 1;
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
}

#[derive(Serialize, Deserialize)]
struct Stored<'a> {
    key: Hash,
    #[serde(borrow)]
    nodes: Vec<StoredNode<'a>>,
    order: Vec<u32>,
    #[serde(borrow)]
    manifests: Vec<&'a str>,
}

/// The graph saved under `key`, if the file holds exactly that.
pub fn load(project: &Project, key: &Hash, kinds: &[&'static dyn DynKind]) -> Option<Graph> {
    let bytes = project.disk().read(&project.state_dir().join(FILE_NAME)).ok()?;
    let stored: Stored<'_> = store::decode_borrowed(&bytes, MAGIC, VERSION).ok()?;
    if stored.key != *key {
        return None;
    }
    let count = stored.nodes.len();
    let mut nodes = Vec::with_capacity(count);
    let mut by_name: HashMap<String, Vec<usize>> = HashMap::new();
    for (index, node) in stored.nodes.iter().enumerate() {
        let kind = kinds.iter().find(|kind| kind.table() == node.kind)?;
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
        if node.deps.iter().any(|&dep| dep as usize >= count) || node.roles.len() != outputs.len() {
            return None;
        }
        by_name.entry(node.name.to_owned()).or_default().push(index);
        nodes.push(Node {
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
            dependents: Vec::new(),
        });
    }
    for index in 0..count {
        for dep in nodes[index].deps.clone() {
            nodes[dep].dependents.push(index);
        }
    }
    let order: Vec<usize> = stored.order.iter().map(|&index| index as usize).collect();
    if order.len() != count || order.iter().any(|&index| index >= count) {
        return None;
    }
    let manifests = stored.manifests.iter().map(|path| ProjectPath::parse(path)).collect::<Option<Vec<_>>>()?;
    Some(Graph { nodes, order, by_name, manifests })
}

/// Saves `graph` under `key`, replacing the file atomically.
pub fn save(project: &Project, key: &Hash, graph: &Graph) -> anyhow::Result<()> {
    let nodes = graph
        .nodes
        .iter()
        .map(|node| StoredNode {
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
        })
        .collect();
    let stored = Stored {
        key: *key,
        nodes,
        order: graph.order.iter().map(|&index| index as u32).collect(),
        manifests: graph.manifests.iter().map(ProjectPath::as_str).collect(),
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
