//! What the project has to preview: its plants, their parts and its scenes, read from the asset
//! graph (so names, outputs and dependencies are the graph's own), and the resolution of the names
//! the user typed.

use std::collections::BTreeSet;

use anyhow::Result;

use crate::error::input_error;
use crate::graph::paths::Project;
use crate::graph::plan::Graph;
use crate::graph::stages;

/// The kinds of card the gallery shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ItemKind {
    Plant,
    Part,
    Scene,
}

impl ItemKind {
    /// The graph kind (manifest table) of the item.
    pub fn table(self) -> &'static str {
        match self {
            ItemKind::Plant => "plant",
            ItemKind::Part => "plant-part",
            ItemKind::Scene => "scene",
        }
    }

    pub fn label(self) -> &'static str {
        match self {
            ItemKind::Plant => "plant",
            ItemKind::Part => "part",
            ItemKind::Scene => "scene",
        }
    }
}

/// One plant, part or scene.
#[derive(Debug, Clone)]
pub struct Item {
    pub kind: ItemKind,
    pub name: String,
    /// The graph node, `KIND:NAME`.
    pub id: String,
    /// Where the manifest declares it (`file:line:column`).
    pub location: String,
    /// Its outputs, relative to `build-out/`.
    pub outputs: Vec<String>,
    /// Every node it needs, itself included, sorted.
    pub closure: Vec<String>,
    /// The outputs of every node of the closure, relative to `build-out/`, sorted.
    pub closure_outputs: Vec<String>,
    /// Sources it reads (directly or through what it needs), project-relative; the watcher's hints.
    pub sources: Vec<String>,
    /// For a plant: its parts' names; for a scene: its plants' names.
    pub members: Vec<String>,
}

/// Every plant, part and scene of the project, in manifest order per kind.
#[derive(Debug, Clone, Default)]
pub struct Catalog {
    pub items: Vec<Item>,
}

impl Catalog {
    /// Reads the manifests (any manifest problem is an input error with file, line and column).
    pub fn load(project: &Project) -> Result<Self> {
        let graph = Graph::load(project, stages::builtin())?;
        Ok(Self::from_graph(&graph))
    }

    pub fn from_graph(graph: &Graph) -> Self {
        let mut items = Vec::new();
        for kind in [ItemKind::Plant, ItemKind::Part, ItemKind::Scene] {
            for (index, node) in graph.nodes.iter().enumerate() {
                if node.kind != kind.table() {
                    continue;
                }
                let included = graph.closure([index]);
                let mut closure = Vec::new();
                let mut sources = BTreeSet::new();
                let mut closure_outputs = Vec::new();
                for (other, inside) in included.iter().enumerate() {
                    if !inside {
                        continue;
                    }
                    closure.push(graph.nodes[other].id.clone());
                    closure_outputs.extend(graph.nodes[other].outputs.iter().map(|path| path.relative().to_owned()));
                    for input in &graph.nodes[other].inputs {
                        if input.producer.is_none() {
                            sources.insert(input.path.as_str().to_owned());
                        }
                    }
                }
                closure.sort();
                closure_outputs.sort();
                let member_kind = match kind {
                    ItemKind::Plant => Some(ItemKind::Part.table()),
                    ItemKind::Scene => Some(ItemKind::Plant.table()),
                    ItemKind::Part => None,
                };
                let members = node
                    .deps
                    .iter()
                    .map(|&dep| &graph.nodes[dep])
                    .filter(|dep| Some(dep.kind) == member_kind)
                    .map(|dep| dep.name.clone())
                    .collect();
                items.push(Item {
                    kind,
                    name: node.name.clone(),
                    id: node.id.clone(),
                    location: node.location.clone(),
                    outputs: node.outputs.iter().map(|path| path.relative().to_owned()).collect(),
                    closure,
                    closure_outputs,
                    sources: sources.into_iter().collect(),
                    members,
                });
            }
        }
        Self { items }
    }

    pub fn get(&self, kind: ItemKind, name: &str) -> Option<&Item> {
        self.items.iter().find(|item| item.kind == kind && item.name == name)
    }

    fn names(&self, kind: ItemKind) -> Vec<&str> {
        self.items.iter().filter(|item| item.kind == kind).map(|item| item.name.as_str()).collect()
    }

    /// The cards to show for the names typed: each name is a plant or a scene (`plant:NAME` or
    /// `scene:NAME` when it is both); a plant brings its parts, a scene its plants and theirs.
    /// No name means every plant and scene. An unknown name is an input error listing what exists.
    pub fn select(&self, names: &[String]) -> Result<Vec<Item>> {
        let mut roots: Vec<&Item> = Vec::new();
        let mut problems = Vec::new();
        if names.is_empty() {
            roots.extend(self.items.iter().filter(|item| item.kind != ItemKind::Part));
        }
        for written in names {
            let (kinds, name) = match written.split_once(':') {
                Some(("plant", name)) => (vec![ItemKind::Plant], name),
                Some(("scene", name)) => (vec![ItemKind::Scene], name),
                _ => (vec![ItemKind::Plant, ItemKind::Scene], written.as_str()),
            };
            let found: Vec<&Item> = kinds.iter().filter_map(|&kind| self.get(kind, name)).collect();
            match found.as_slice() {
                [item] => roots.push(item),
                [] => problems.push(format!("{written:?} is neither a plant nor a scene of this project")),
                _ => problems
                    .push(format!("{written:?} is both a plant and a scene; write plant:{name} or scene:{name}")),
            }
        }
        if !problems.is_empty() {
            let list = |names: Vec<&str>| if names.is_empty() { "(none)".to_owned() } else { names.join(", ") };
            problems.push(format!(
                "the plants are: {}\nthe scenes are: {}",
                list(self.names(ItemKind::Plant)),
                list(self.names(ItemKind::Scene))
            ));
            return Err(input_error(problems.join("\n")));
        }
        // Plants (then each plant's parts) and scenes, each once, in catalog order.
        let mut wanted: BTreeSet<(ItemKind, String)> = BTreeSet::new();
        for root in &roots {
            wanted.insert((root.kind, root.name.clone()));
            let plants: Vec<&str> = match root.kind {
                ItemKind::Scene => root.members.iter().map(String::as_str).collect(),
                _ => vec![root.name.as_str()],
            };
            for plant in plants {
                if let Some(plant) = self.get(ItemKind::Plant, plant) {
                    wanted.insert((ItemKind::Plant, plant.name.clone()));
                    for part in &plant.members {
                        wanted.insert((ItemKind::Part, part.clone()));
                    }
                }
            }
        }
        Ok(self.items.iter().filter(|item| wanted.contains(&(item.kind, item.name.clone()))).cloned().collect())
    }
}
