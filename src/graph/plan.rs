//! The dependency graph: one node per asset, edges from the assets whose outputs it reads, checked
//! for cycles and ordered; and the selection of what a build covers (scenes' closures, `--all`).

use std::collections::HashMap;

use anyhow::Result;

use super::diagnostic::Diagnostic;
use super::kind::{DynKind, InputUse, LinkedAsset, Links};
use super::manifest::{self, DeclaredAsset, ManifestSources};
use super::paths::{self, Project, ProjectPath, Root};
use super::stage::{Params, StageInfo};

/// The kind whose assets are build targets by default.
pub const SCENE_KIND: &str = "scene";

/// One node: one asset's conversion.
#[derive(Debug)]
pub struct Node {
    /// `kind:name`, unique; what messages, `--explain` and the state file use.
    pub id: String,
    pub name: String,
    pub kind: &'static str,
    /// `file:line:column` of the asset's declaration.
    pub location: String,
    /// Folder of the declaring manifest inside `assets-src/`.
    pub folder: String,
    pub stage: &'static StageInfo,
    pub params: Params,
    pub params_json: String,
    pub inputs: Vec<NodeInput>,
    pub outputs: Vec<ProjectPath>,
    pub roles: Vec<&'static str>,
    /// Nodes whose outputs this one reads, without repeats, in input order.
    pub deps: Vec<usize>,
    pub dependents: Vec<usize>,
}

#[derive(Debug, Clone)]
pub struct NodeInput {
    pub path: ProjectPath,
    pub use_: InputUse,
    /// The node that builds this input; `None` for a source file.
    pub producer: Option<usize>,
    /// Where the manifest names it.
    pub location: Option<String>,
}

/// The whole graph of a project.
#[derive(Debug)]
pub struct Graph {
    pub nodes: Vec<Node>,
    /// Nodes in an order where every node comes after all its dependencies.
    pub order: Vec<usize>,
    /// Nodes by asset name (a name may be used once per kind).
    pub by_name: HashMap<String, Vec<usize>>,
    pub manifests: Vec<ProjectPath>,
}

impl Graph {
    /// Reads every manifest under the project's `assets-src/` and builds the graph. Any problem in
    /// any manifest is an input error listing all of them with file, line and column.
    pub fn load(project: &Project, kinds: &[&'static dyn DynKind]) -> Result<Self> {
        Self::load_from(ManifestSources::discover(project)?, kinds)
    }

    /// [`Graph::load`] on manifests already read.
    pub fn load_from(mut sources: ManifestSources, kinds: &[&'static dyn DynKind]) -> Result<Self> {
        let declared = match manifest::declare(&mut sources, kinds) {
            Ok(declared) => declared,
            Err(diagnostics) => return Err(sources.error(&diagnostics)),
        };
        Self::from_declared(&sources, declared).map_err(|diagnostics| sources.error(&diagnostics))
    }

    fn from_declared(sources: &ManifestSources, declared: Vec<DeclaredAsset>) -> Result<Self, Vec<Diagnostic>> {
        let mut diagnostics = Vec::new();
        let mut by_name: HashMap<String, Vec<usize>> = HashMap::new();
        for (index, asset) in declared.iter().enumerate() {
            by_name.entry(asset.name.clone()).or_default().push(index);
        }

        // Outputs first: references resolve to them.
        let mut outputs: Vec<Vec<ProjectPath>> = Vec::with_capacity(declared.len());
        let mut roles: Vec<Vec<&'static str>> = Vec::with_capacity(declared.len());
        let mut producers: HashMap<ProjectPath, usize> = HashMap::new();
        for (index, asset) in declared.iter().enumerate() {
            let mut paths_of_asset = Vec::new();
            let mut roles_of_asset = Vec::new();
            for output in asset.loaded.outputs() {
                let normalised = paths::normalise("", &output.path);
                let reserved =
                    output.path.split('/').next() == Some(paths::STATE_DIR) || output.path == paths::BUILD_MANIFEST;
                if normalised.as_deref() != Ok(output.path.as_str()) || reserved {
                    diagnostics.push(Diagnostic::of_asset(
                        asset.header.clone(),
                        asset.label(),
                        format!("sprig bug: output path {:?} is not a plain path inside build-out/", output.path),
                    ));
                    continue;
                }
                let path = ProjectPath::new(Root::Output, &output.path);
                if let Some(&other) = producers.get(&path) {
                    diagnostics.push(Diagnostic::at(
                        asset.header.clone(),
                        format!("{} and {} both build {path}", asset.label(), declared[other].label()),
                    ));
                    continue;
                }
                producers.insert(path.clone(), index);
                paths_of_asset.push(path);
                roles_of_asset.push(output.role);
            }
            outputs.push(paths_of_asset);
            roles.push(roles_of_asset);
        }

        let lookup = |name: &str, kinds: &[&str]| -> Vec<LinkedAsset<'_>> {
            let Some(indices) = by_name.get(name) else { return Vec::new() };
            indices
                .iter()
                .filter(|&&index| kinds.contains(&declared[index].kind.table()))
                .map(|&index| LinkedAsset {
                    name: &declared[index].name,
                    kind: declared[index].kind.table(),
                    roles: &roles[index],
                    outputs: &outputs[index],
                })
                .collect()
        };
        let kinds_named = |name: &str| -> Vec<&'static str> {
            by_name
                .get(name)
                .map_or_else(Vec::new, |indices| indices.iter().map(|&index| declared[index].kind.table()).collect())
        };
        let mut nodes = Vec::with_capacity(declared.len());
        for (index, asset) in declared.iter().enumerate() {
            let links = Links {
                owner: asset.label().to_string(),
                folder: &asset.folder,
                lookup: &lookup,
                kinds_named: &kinds_named,
                own_outputs: &outputs[index],
            };
            let planned = match asset.loaded.plan(&links) {
                Ok(planned) => planned,
                Err(diagnostic) => {
                    diagnostics.push(diagnostic);
                    continue;
                }
            };
            let mut inputs = Vec::with_capacity(planned.inputs.len());
            let mut deps = Vec::new();
            for input in planned.inputs {
                let location = input.span.as_ref().map(|span| sources.locate(span));
                let producer = match input.path.root() {
                    Root::Source => None,
                    Root::Output => match producers.get(&input.path) {
                        Some(&producer) => Some(producer),
                        None => {
                            diagnostics.push(Diagnostic {
                                span: input.span.clone().or(Some(asset.header.clone())),
                                message: format!("{} needs {}, which no asset builds", asset.label(), input.path),
                            });
                            continue;
                        }
                    },
                };
                if let Some(producer) = producer
                    && !deps.contains(&producer)
                {
                    deps.push(producer);
                }
                inputs.push(NodeInput { path: input.path, use_: input.use_, producer, location });
            }
            nodes.push(Node {
                id: format!("{}:{}", asset.kind.table(), asset.name),
                name: asset.name.clone(),
                kind: asset.kind.table(),
                location: sources.locate(&asset.header),
                folder: asset.folder.clone(),
                stage: asset.kind.stage(),
                params: planned.params,
                params_json: planned.params_json,
                inputs,
                outputs: outputs[index].clone(),
                roles: roles[index].clone(),
                deps,
                dependents: Vec::new(),
            });
        }
        if !diagnostics.is_empty() {
            return Err(diagnostics);
        }

        for index in 0..nodes.len() {
            for dep in nodes[index].deps.clone() {
                nodes[dep].dependents.push(index);
            }
        }
        let order = topological_order(&nodes).map_err(|cycle| {
            let names: Vec<String> =
                cycle.iter().map(|&index| format!("{} ({})", nodes[index].id, nodes[index].location)).collect();
            vec![Diagnostic::general(format!("dependency cycle: {}", names.join(" -> ")))]
        })?;
        Ok(Self { nodes, order, by_name, manifests: sources.manifest_paths() })
    }

    /// The nodes `roots` need, themselves included.
    pub fn closure(&self, roots: impl IntoIterator<Item = usize>) -> Vec<bool> {
        let mut included = vec![false; self.nodes.len()];
        let mut stack: Vec<usize> = roots.into_iter().collect();
        while let Some(index) = stack.pop() {
            if !std::mem::replace(&mut included[index], true) {
                stack.extend(self.nodes[index].deps.iter().copied());
            }
        }
        included
    }

    /// The node for `--asset`: `NAME`, or `KIND:NAME` when several kinds use the name.
    pub fn find_asset(&self, written: &str) -> Result<usize, String> {
        if let Some(index) = self.nodes.iter().position(|node| node.id == written) {
            return Ok(index);
        }
        match self.by_name.get(written).map(Vec::as_slice) {
            Some([index]) => Ok(*index),
            Some(several) => Err(format!(
                "'{written}' names several assets ({}); write KIND:NAME",
                several.iter().map(|&index| self.nodes[index].id.as_str()).collect::<Vec<_>>().join(", ")
            )),
            None => Err(format!("no asset is named '{written}'")),
        }
    }
}

/// Kahn's algorithm, taking ready nodes in declaration order so the order is deterministic. On a
/// cycle, returns the nodes of one cycle, first node repeated at the end.
fn topological_order(nodes: &[Node]) -> Result<Vec<usize>, Vec<usize>> {
    let mut waiting: Vec<usize> = nodes.iter().map(|node| node.deps.len()).collect();
    let mut ready: std::collections::VecDeque<usize> = (0..nodes.len()).filter(|&index| waiting[index] == 0).collect();
    let mut order = Vec::with_capacity(nodes.len());
    while let Some(index) = ready.pop_front() {
        order.push(index);
        for &dependent in &nodes[index].dependents {
            waiting[dependent] -= 1;
            if waiting[dependent] == 0 {
                ready.push_back(dependent);
            }
        }
    }
    if order.len() == nodes.len() {
        return Ok(order);
    }
    // Every node left waits on another node left; walking dependencies from any of them must
    // come back to a node already visited, which closes a cycle.
    let start = (0..nodes.len()).find(|&index| waiting[index] > 0).unwrap_or(0);
    let mut path = vec![start];
    let mut position: HashMap<usize, usize> = HashMap::from([(start, 0)]);
    let mut current = start;
    loop {
        let Some(&next) = nodes[current].deps.iter().find(|&&dep| waiting[dep] > 0) else { return Err(path) };
        if let Some(&at) = position.get(&next) {
            // Written in the direction of the data: a -> b means b reads a's output.
            let mut cycle: Vec<usize> = path[at..].to_vec();
            cycle.reverse();
            cycle.push(cycle[0]);
            return Err(cycle);
        }
        position.insert(next, path.len());
        path.push(next);
        current = next;
    }
}

/// What one build covers.
#[derive(Debug)]
pub struct Selection {
    /// Per node: inside the build.
    pub included: Vec<bool>,
    /// Assets no requested target needs (reported, not built).
    pub unused: Vec<usize>,
}

/// Which targets a build asks for.
#[derive(Debug, Default, Clone)]
pub struct Targets {
    pub scenes: Vec<String>,
    pub assets: Vec<String>,
    pub all: bool,
}

impl Graph {
    /// Resolves targets: `--all` is every node; named scenes and assets are their closures;
    /// nothing named means every scene's closure. Unknown names are input errors.
    pub fn select(&self, targets: &Targets) -> Result<Selection> {
        if targets.all {
            return Ok(Selection { included: vec![true; self.nodes.len()], unused: Vec::new() });
        }
        let mut roots = Vec::new();
        let mut problems = Vec::new();
        for scene in &targets.scenes {
            let found = self
                .by_name
                .get(scene)
                .and_then(|indices| indices.iter().find(|&&index| self.nodes[index].kind == SCENE_KIND));
            match found {
                Some(&index) => roots.push(index),
                None => problems.push(format!("--scene {scene}: no scene is named '{scene}'{}", self.scene_hint())),
            }
        }
        for asset in &targets.assets {
            match self.find_asset(asset) {
                Ok(index) => roots.push(index),
                Err(problem) => problems.push(format!("--asset {asset}: {problem}")),
            }
        }
        if !problems.is_empty() {
            return Err(crate::error::input_error(problems.join("\n")));
        }
        if targets.scenes.is_empty() && targets.assets.is_empty() {
            roots.extend((0..self.nodes.len()).filter(|&index| self.nodes[index].kind == SCENE_KIND));
        }
        let included = self.closure(roots);
        let unused = (0..self.nodes.len()).filter(|&index| !included[index]).collect();
        Ok(Selection { included, unused })
    }

    fn scene_hint(&self) -> String {
        let scenes: Vec<&str> =
            self.nodes.iter().filter(|node| node.kind == SCENE_KIND).map(|node| node.name.as_str()).collect();
        if scenes.is_empty() {
            " (the manifest declares no scene)".into()
        } else {
            format!(" (the scenes are: {})", scenes.join(", "))
        }
    }
}
