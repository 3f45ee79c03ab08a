//! The planned graph kept between runs (`build-out/.sprig/graph`). Parsing and planning every
//! manifest entry costs more than deciding the nodes (about 10 µs per asset, 0.2 s for 20,000), and
//! its result depends only on the manifests' bytes and on this sprig binary: a build whose
//! manifests did not change since the graph was saved loads it from here instead. Another key, or
//! a file that is damaged or of another version, means parsing as usual; nothing here is trusted
//! beyond what the key covers, and every file is still looked at by the build.
//!
//! Layout: the magic and version, a checksummed head (key, node count, manifests), an index of
//! fixed-size entries (where each node's bytes lie), then each node's bytes followed by a check
//! of its index and bytes. A run that needs a few nodes ([`Saved::open`], [`View::node`]) reads
//! the head and just those entries and nodes from the file, so the change path's cost follows
//! the change, not the project.

use std::borrow::Cow;
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Mutex;

use serde::{Deserialize, Serialize};

use super::files::Hash;
use super::kind::{DynKind, InputUse};
use super::paths::{Project, ProjectPath};
use super::plan::{Graph, Node, NodeInput};

const MAGIC: &[u8] = b"sprig-graph-snapshot\n";
/// Bumped when the layout below changes.
const VERSION: u32 = 3;
pub(crate) const FILE_NAME: &str = "graph";
const PREFIX_LEN: usize = MAGIC.len() + 4;
/// Bytes of blake3 after the head and after each node.
const HEAD_CHECK_LEN: usize = 16;
const NODE_CHECK_LEN: usize = 8;
/// One index entry: where a node's bytes start (from the file's start) and how many there are.
const ENTRY_LEN: usize = 12;
/// What [`Saved::open`] reads first: the head of any project with a few manifests.
const FIRST_READ: usize = 4096;

#[derive(Serialize, Deserialize)]
struct Head<'a> {
    key: Hash,
    count: u32,
    #[serde(borrow)]
    manifests: Vec<&'a str>,
}

#[derive(Serialize, Deserialize)]
struct StoredInput<'a> {
    path: &'a str,
    key_only: bool,
    producer: Option<u32>,
    location: Option<&'a str>,
}

#[derive(Serialize, Deserialize)]
struct StoredNode<'a> {
    /// Position in build order.
    rank: u32,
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

/// Where the file's bytes come from: read whole (the ordinary path decodes every node), or read
/// piece by piece from the disk (the change path decodes a few).
enum Bytes<'p> {
    Whole(Vec<u8>),
    OnDisk { project: &'p Project, path: PathBuf },
}

impl Bytes<'_> {
    fn at(&self, at: usize, len: usize) -> Option<Cow<'_, [u8]>> {
        match self {
            Bytes::Whole(bytes) => bytes.get(at..at.checked_add(len)?).map(Cow::Borrowed),
            Bytes::OnDisk { project, path } => {
                let bytes = project.disk().read_at(path, at as u64, len).ok()?;
                (bytes.len() == len).then_some(Cow::Owned(bytes))
            }
        }
    }
}

/// The saved graph's file, its head read and checked, its nodes still unread or undecoded.
pub struct Saved<'p> {
    bytes: Bytes<'p>,
    count: usize,
    manifests: Vec<String>,
    index_at: usize,
}

impl std::fmt::Debug for Saved<'_> {
    fn fmt(&self, formatter: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        formatter.write_str("Saved")
    }
}

/// The nodes of a [`Saved`] graph, each read and decoded on demand (a change that touches a few
/// nodes decodes those, not 20,000).
pub struct View<'a> {
    saved: &'a Saved<'a>,
    kinds: &'a [&'static dyn DynKind],
}

impl std::fmt::Debug for View<'_> {
    fn fmt(&self, formatter: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        formatter.write_str("View")
    }
}

impl<'p> Saved<'p> {
    /// The whole file, if it holds a graph saved under `key`.
    pub fn read(project: &Project, key: &Hash) -> Option<Saved<'static>> {
        let bytes = project.disk().read(&project.state_dir().join(FILE_NAME)).ok()?;
        Saved::from_bytes(Bytes::Whole(bytes), key)
    }

    /// The file's head, if it holds a graph saved under `key`; nodes are read when asked for.
    pub fn open(project: &'p Project, key: &Hash) -> Option<Saved<'p>> {
        let path = project.state_dir().join(FILE_NAME);
        let first = project.disk().read_at(&path, 0, FIRST_READ).ok()?;
        let head_len = Self::head_len(&first)?;
        let bytes = Bytes::OnDisk { project, path };
        if PREFIX_LEN + 4 + head_len + HEAD_CHECK_LEN <= first.len() {
            return Saved::from_head(bytes, &first, key);
        }
        let whole_head = bytes.at(0, PREFIX_LEN + 4 + head_len + HEAD_CHECK_LEN)?.into_owned();
        Saved::from_head(bytes, &whole_head, key)
    }

    fn head_len(bytes: &[u8]) -> Option<usize> {
        if !bytes.starts_with(MAGIC) || bytes.get(MAGIC.len()..PREFIX_LEN)? != VERSION.to_le_bytes() {
            return None;
        }
        Some(u32::from_le_bytes(bytes.get(PREFIX_LEN..PREFIX_LEN + 4)?.try_into().ok()?) as usize)
    }

    fn from_bytes(bytes: Bytes<'p>, key: &Hash) -> Option<Saved<'p>> {
        let Bytes::Whole(whole) = &bytes else { return None };
        let head = whole.get(..PREFIX_LEN + 4 + Self::head_len(whole)? + HEAD_CHECK_LEN)?.to_vec();
        Saved::from_head(bytes, &head, key)
    }

    /// `first` starts with the whole head.
    fn from_head(bytes: Bytes<'p>, first: &[u8], key: &Hash) -> Option<Saved<'p>> {
        let head_len = Self::head_len(first)?;
        let payload = first.get(PREFIX_LEN + 4..PREFIX_LEN + 4 + head_len)?;
        let check = first.get(PREFIX_LEN + 4 + head_len..PREFIX_LEN + 4 + head_len + HEAD_CHECK_LEN)?;
        if &blake3::hash(payload).as_bytes()[..HEAD_CHECK_LEN] != check {
            return None;
        }
        let head: Head<'_> = postcard::from_bytes(payload).ok()?;
        if head.key != *key {
            return None;
        }
        Some(Saved {
            bytes,
            count: head.count as usize,
            manifests: head.manifests.iter().map(|&path| path.to_owned()).collect(),
            index_at: PREFIX_LEN + 4 + head_len + HEAD_CHECK_LEN,
        })
    }

    pub fn view<'a>(&'a self, kinds: &'a [&'static dyn DynKind]) -> Option<View<'a>> {
        Some(View { saved: self, kinds })
    }

    /// Node `index`'s bytes, checked.
    fn node_bytes(&self, index: usize) -> Option<Cow<'_, [u8]>> {
        if index >= self.count {
            return None;
        }
        let entry = self.bytes.at(self.index_at + index * ENTRY_LEN, ENTRY_LEN)?;
        let at = u64::from_le_bytes(entry[..8].try_into().ok()?) as usize;
        let len = u32::from_le_bytes(entry[8..].try_into().ok()?) as usize;
        let bytes = self.bytes.at(at, len.checked_add(NODE_CHECK_LEN)?)?;
        if node_check(&entry, &bytes[..len]) != bytes[len..] {
            return None;
        }
        Some(match bytes {
            Cow::Borrowed(bytes) => Cow::Borrowed(&bytes[..len]),
            Cow::Owned(mut bytes) => {
                bytes.truncate(len);
                Cow::Owned(bytes)
            }
        })
    }
}

/// The check after a node's bytes: of its index entry too, so an entry pointing at another
/// node's bytes is caught.
fn node_check(entry: &[u8], bytes: &[u8]) -> [u8; NODE_CHECK_LEN] {
    let mut hasher = blake3::Hasher::new();
    hasher.update(entry);
    hasher.update(bytes);
    let mut check = [0; NODE_CHECK_LEN];
    check.copy_from_slice(&hasher.finalize().as_bytes()[..NODE_CHECK_LEN]);
    check
}

impl View<'_> {
    pub fn len(&self) -> usize {
        self.saved.count
    }

    pub fn is_empty(&self) -> bool {
        self.saved.count == 0
    }

    pub fn manifests(&self) -> Option<Vec<ProjectPath>> {
        self.saved.manifests.iter().map(|path| ProjectPath::parse(path)).collect()
    }

    /// Node `index`, with its indices (producers, deps, dependents) those of the whole graph.
    pub fn node(&self, index: usize) -> Option<Node> {
        self.ranked_node(index).map(|(node, _)| node)
    }

    /// [`Self::node`] and its position in build order.
    pub fn ranked_node(&self, index: usize) -> Option<(Node, usize)> {
        let count = self.len();
        let bytes = self.saved.node_bytes(index)?;
        let node: StoredNode<'_> = postcard::from_bytes(&bytes).ok()?;
        if node.rank as usize >= count {
            return None;
        }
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
        let decoded = Node {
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
        };
        Some((decoded, node.rank as usize))
    }

    /// The whole graph.
    pub fn graph(&self) -> Option<Graph> {
        let count = self.len();
        let mut nodes = Vec::with_capacity(count);
        let mut order = vec![usize::MAX; count];
        for index in 0..count {
            let (node, rank) = self.ranked_node(index)?;
            if order[rank] != usize::MAX {
                return None;
            }
            order[rank] = index;
            nodes.push(node);
        }
        let mut by_name: HashMap<String, Vec<usize>> = HashMap::new();
        for (index, node) in nodes.iter().enumerate() {
            by_name.entry(node.name.clone()).or_default().push(index);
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
    let mut rank = vec![0u32; graph.nodes.len()];
    for (position, &index) in graph.order.iter().enumerate() {
        rank[index] = position as u32;
    }
    let mut blobs = Vec::with_capacity(graph.nodes.len());
    for (index, node) in graph.nodes.iter().enumerate() {
        let stored = StoredNode {
            rank: rank[index],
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
    let head = postcard::to_stdvec(&Head {
        key: *key,
        count: graph.nodes.len() as u32,
        manifests: graph.manifests.iter().map(ProjectPath::as_str).collect(),
    })?;
    let index_at = PREFIX_LEN + 4 + head.len() + HEAD_CHECK_LEN;
    let blobs_len: usize = blobs.iter().map(|blob| blob.len() + NODE_CHECK_LEN).sum();
    let mut bytes = Vec::with_capacity(index_at + ENTRY_LEN * blobs.len() + blobs_len);
    bytes.extend_from_slice(MAGIC);
    bytes.extend_from_slice(&VERSION.to_le_bytes());
    bytes.extend_from_slice(&(head.len() as u32).to_le_bytes());
    bytes.extend_from_slice(&head);
    bytes.extend_from_slice(&blake3::hash(&head).as_bytes()[..HEAD_CHECK_LEN]);
    let mut entries = Vec::with_capacity(blobs.len());
    let mut at = index_at + ENTRY_LEN * blobs.len();
    for blob in &blobs {
        let mut entry = [0u8; ENTRY_LEN];
        entry[..8].copy_from_slice(&(at as u64).to_le_bytes());
        entry[8..].copy_from_slice(&(blob.len() as u32).to_le_bytes());
        bytes.extend_from_slice(&entry);
        entries.push(entry);
        at += blob.len() + NODE_CHECK_LEN;
    }
    for (blob, entry) in blobs.iter().zip(&entries) {
        bytes.extend_from_slice(blob);
        bytes.extend_from_slice(&node_check(entry, blob));
    }
    let state_dir = project.state_dir();
    project.disk().create_dir_all(&state_dir)?;
    project.disk().write_atomic(&state_dir.join(FILE_NAME), &bytes)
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
