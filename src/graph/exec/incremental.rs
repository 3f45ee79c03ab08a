//! The change path: when the fast path's stat pass finds that some files changed (and none of
//! sprig's own), only the nodes those files concern and everything that depends on them can be
//! stale; every other selected node is exactly as the last build (which ended with all of them up
//! to date) left it. This run decodes just those nodes from the saved graph, with the nodes they
//! read from (up to date, by the same argument), loads just their records from the state log,
//! decides and builds them with the ordinary session (same keys, early cut-off, `--explain`
//! reasons), appends their records, patches `build-out/manifest.json` and the fast path in place
//! (what they rewrite is the size of the change, not of the project). The result is the ordinary path's; anything unexpected falls back to it before any work.

use std::collections::{HashMap, HashSet};

use anyhow::Result;

use super::options::BuildOptions;
use super::session::{Session, Status};
use crate::graph::fastpath::{self, Decided, Loaded, NO_RECORD, Patch, Tracked};
use crate::graph::files::{Hash, StatCache};
use crate::graph::kind::DynKind;
use crate::graph::paths::{Project, ProjectPath};
use crate::graph::plan::{Graph, Selection};
use crate::graph::report::{Event, Reporter, Summary};
use crate::graph::snapshot::{self, View};
use crate::graph::state::State;

/// The part of the graph a change concerns, renumbered: the affected nodes (selected) and the
/// nodes they read from (not selected, up to date), in build order.
pub(super) struct Part {
    pub(super) graph: Graph,
    /// Index in the whole graph of each node.
    pub(super) global: Vec<usize>,
    pub(super) selection: Selection,
}

impl Part {
    /// The nodes `changed` files concern and everything selected that depends on them, with the
    /// nodes they read from. `None` when the saved graph does not hold what the fast path says.
    pub(super) fn of(view: &View<'_>, decided: &Loaded<'_>, changed: &[u32]) -> Option<Self> {
        let excluded: HashSet<usize> = decided.excluded().into_iter().map(|index| index as usize).collect();
        let mut nodes = HashMap::new();
        let mut affected = HashSet::new();
        let mut stack: Vec<usize> =
            changed.iter().flat_map(|&file| decided.users_of(file as usize)).map(|node| node as usize).collect();
        while let Some(index) = stack.pop() {
            if excluded.contains(&index) || !affected.insert(index) {
                continue;
            }
            let (node, rank) = view.ranked_node(index)?;
            stack.extend(node.dependents.iter().copied());
            nodes.insert(index, (node, rank));
        }
        let boundary: Vec<usize> = affected
            .iter()
            .flat_map(|index| nodes[index].0.deps.iter().copied())
            .filter(|dep| !affected.contains(dep))
            .collect::<HashSet<_>>()
            .into_iter()
            .collect();
        for index in boundary {
            nodes.insert(index, view.ranked_node(index)?);
        }
        // Build order within the part: the whole graph's, from each node's rank.
        let mut ranked: Vec<(usize, usize)> = nodes.iter().map(|(&index, (_, rank))| (*rank, index)).collect();
        ranked.sort_unstable();
        if ranked.windows(2).any(|pair| pair[0].0 == pair[1].0) {
            return None;
        }
        let global: Vec<usize> = ranked.into_iter().map(|(_, index)| index).collect();
        let local: HashMap<usize, usize> = global.iter().enumerate().map(|(local, &index)| (index, local)).collect();
        let mut part = Vec::with_capacity(global.len());
        for &index in &global {
            let (mut node, _) = nodes.remove(&index)?;
            if affected.contains(&index) {
                node.deps = node.deps.iter().map(|dep| local.get(dep).copied()).collect::<Option<_>>()?;
                for input in &mut node.inputs {
                    input.producer = match input.producer {
                        Some(producer) => Some(*local.get(&producer)?),
                        None => None,
                    };
                }
            } else {
                // Never decided here: what it reads does not matter.
                node.deps.clear();
                for input in &mut node.inputs {
                    input.producer = None;
                }
            }
            node.dependents = node.dependents.iter().filter_map(|dependent| local.get(dependent).copied()).collect();
            part.push(node);
        }
        let included: Vec<bool> = global.iter().map(|index| affected.contains(index)).collect();
        let graph = Graph {
            nodes: part,
            order: (0..global.len()).collect(),
            by_name: HashMap::new(),
            manifests: view.manifests()?,
        };
        Some(Self { graph, global, selection: Selection { included, unused: Vec::new() } })
    }
}

/// Builds what `changed` files concern, with the outcome of the bookkeeping writes (reported
/// after the summary line). `Ok(None)`: fall back to the ordinary path (nothing was written).
#[allow(clippy::too_many_arguments)]
pub(super) fn run(
    project: &Project,
    kinds: &[&'static dyn DynKind],
    options: &BuildOptions,
    reporter: &mut Reporter,
    pool: &rayon::ThreadPool,
    graph_key: &Hash,
    decided: &Loaded<'_>,
    changed: &[u32],
) -> Result<Option<(Summary, Result<()>)>> {
    let Some(saved) = snapshot::Saved::open(project, graph_key) else { return Ok(None) };
    let Some(view) = saved.view(kinds) else { return Ok(None) };
    if view.len() != decided.nodes as usize {
        return Ok(None);
    }
    let Some(part) = Part::of(&view, decided, changed) else { return Ok(None) };
    let offsets: Vec<(&str, u64)> = part
        .global
        .iter()
        .zip(&part.graph.nodes)
        .filter(|(index, _)| decided.record(**index) != NO_RECORD)
        .map(|(index, node)| (node.id.as_str(), decided.record(*index)))
        .collect();
    let Some(state) = State::load_some(project, decided.log, &offsets) else { return Ok(None) };
    let boundary: Vec<usize> = (0..part.global.len()).filter(|&local| !part.selection.included[local]).collect();
    if boundary.iter().any(|&local| state.get(&part.graph.nodes[local].id).is_none()) {
        return Ok(None);
    }
    let cache = seeded_cache(&part, &state, decided);
    let records_before: usize = part.graph.nodes.iter().filter(|node| state.get(&node.id).is_some()).count();

    // Until the fast path is sealed again, a kill leaves the next build the ordinary path.
    if fastpath::unseal(project).is_err() {
        fastpath::remove(project);
    }
    let mut session = Session::new(project, &part.graph, &part.selection, state, cache, options, pool)?;
    session.partial = true;
    for local in boundary {
        session.assume_up_to_date(local);
    }
    let unused: Vec<String> = decided.unused().iter().map(|name| (*name).to_owned()).collect();
    reporter.event(&Event::Plan {
        nodes: decided.nodes as usize,
        selected: decided.selected as usize,
        unused: &unused,
    });
    super::report_unused(reporter, options.mode, &unused);
    reporter.start_bar(session.selected);
    let result = session.build(reporter);
    reporter.finish_bar();
    result?;
    // A bookkeeping write that fails (a full disk) still gets the summary line, then the error;
    // the fast path stays unsealed, so the next build takes the ordinary path.
    let mut bookkeeping =
        session.finish_partial(&|output| decided.find(output.as_str()).and_then(|index| decided.manifest_line(index)));
    if bookkeeping.is_ok() {
        let live = decided.live as usize
            + part.graph.nodes.iter().filter(|node| session.state.get(&node.id).is_some()).count()
            - records_before;
        let clean = session.summary.failed == 0 && session.summary.skipped == 0;
        if session.state.wants_compaction(live) {
            // Rare (after as many changed records as there are nodes): the whole state, rewritten.
            // Every offset moves, so the fast path stays unsealed: the next build takes the
            // ordinary path and writes it anew.
            let (mut whole, _) = State::load(project);
            bookkeeping = whole.compact(project);
        } else if clean && let Err(error) = write_fast_path(project, &session, &part, decided, changed, live) {
            // Only a cache, as on the ordinary path.
            reporter.event(&Event::Note { message: &format!("warning: cannot save the fast path: {error:#}") });
        }
    }
    let mut summary = session.summary.clone();
    summary.up_to_date += decided.selected as usize - session.selected;
    summary.unused = unused.len();
    summary.decided = session.selected;
    Ok(Some((summary, bookkeeping)))
}

/// A stat cache of the part's files from the fast path's signatures and hashes (racy ones left
/// out, so they are hashed again).
fn seeded_cache(part: &Part, state: &State, decided: &Loaded<'_>) -> StatCache {
    let mut entries = Vec::new();
    let mut add = |path: &str| {
        if let Some(file) = decided.find(path).map(|index| decided.file(index))
            && !file.racy
            && let Some(path) = ProjectPath::from_stored(path)
        {
            entries.push((path, (file.sig, file.hash)));
        }
    };
    for (local, node) in part.graph.nodes.iter().enumerate() {
        if !part.selection.included[local] {
            continue;
        }
        for input in node.inputs.iter().filter(|input| input.producer.is_none()) {
            add(input.path.as_str());
        }
        for output in &node.outputs {
            add(output.as_str());
        }
        for (path, _) in state.get(&node.id).map_or(&[][..], |record| record.extra_inputs.as_slice()) {
            add(path);
        }
    }
    StatCache::transient(entries)
}

/// The last fast path with what this run changed: the files it looked at, the nodes discovered
/// dependencies now concern, the records it appended. Patched in place when the files and whom
/// they concern are the same (the usual change); rewritten whole otherwise.
fn write_fast_path(
    project: &Project,
    session: &Session<'_>,
    part: &Part,
    decided: &Loaded<'_>,
    changed: &[u32],
    live: usize,
) -> Result<()> {
    let Some(looked_at) = session.tracked_files() else { return Ok(()) };
    // A changed file this run did not look at concerns no node any more (a node that read it as a
    // discovered dependency was rebuilt without it): it leaves the list.
    let dropped: HashSet<usize> = changed
        .iter()
        .map(|&index| index as usize)
        .filter(|&index| {
            ProjectPath::from_stored(decided.file(index).path).is_none_or(|path| !session.files.contains_key(&path))
        })
        .collect();
    let mut known: Vec<(usize, Tracked<'_>)> = Vec::new();
    let mut new_files: Vec<Tracked<'_>> = Vec::new();
    for file in looked_at {
        match decided.find(file.path) {
            Some(index) => known.push((index, file)),
            None => new_files.push(file),
        }
    }
    // Discovered dependencies of the nodes built: a file may concern a node it did not before.
    let mut added: HashMap<&str, Vec<u32>> = HashMap::new();
    for (local, node) in part.graph.nodes.iter().enumerate() {
        if session.status[local] != Status::Built {
            continue;
        }
        let global = part.global[local] as u32;
        for (path, _) in session.state.get(&node.id).map_or(&[][..], |record| record.extra_inputs.as_slice()) {
            let known = decided.find(path).is_some_and(|index| decided.users_of(index).contains(&global));
            if !known {
                added.entry(path.as_str()).or_default().push(global);
            }
        }
    }
    let records: Vec<(usize, u64)> = part
        .global
        .iter()
        .zip(&part.graph.nodes)
        .map(|(&global, node)| (global, session.state.offset(&node.id).unwrap_or(NO_RECORD)))
        .filter(|&(global, offset)| decided.record(global) != offset)
        .collect();
    let log = session.state.log();
    if new_files.is_empty() && added.is_empty() && dropped.is_empty() {
        let files = known
            .into_iter()
            .filter(|(index, file)| decided.file(*index) != *file)
            .map(|(index, file)| (index, file.sig, file.hash, file.racy))
            .collect();
        return fastpath::patch(project, decided, &Patch { files, records, log, live: live as u64 });
    }
    let mut whole: Decided<'_> = decided.to_decided();
    for (index, file) in known {
        whole.files[index] = file;
    }
    for (global, offset) in records {
        whole.records[global] = offset;
    }
    let mut all: Vec<(Tracked<'_>, Vec<u32>)> = whole
        .files
        .iter()
        .enumerate()
        .filter(|(index, _)| !dropped.contains(index))
        .map(|(index, file)| (*file, decided.users_of(index)))
        .collect();
    all.extend(new_files.into_iter().map(|file| (file, Vec::new())));
    all.sort_unstable_by(|a, b| a.0.path.cmp(b.0.path));
    let mut ends = Vec::with_capacity(all.len());
    let mut users = Vec::with_capacity(whole.users.len() + added.len());
    for (file, list) in &mut all {
        list.extend(added.get(file.path).into_iter().flatten());
        list.sort_unstable();
        list.dedup();
        users.extend_from_slice(list);
        ends.push(users.len() as u32);
    }
    whole.files = all.into_iter().map(|(file, _)| file).collect();
    whole.ends = ends;
    whole.users = users;
    whole.log = log;
    whole.live = live as u64;
    fastpath::write(project, &whole)
}
