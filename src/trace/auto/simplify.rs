//! Simplifying the skeleton graph until nothing changes: contract junction-junction edges shorter
//! than the local radius (junction clusters become one node), drop cycles shorter than pi times
//! the radius, prune tip edges shorter than `spur_factor` times the junction's radius (square
//! ends grow two such spurs), and join edges through nodes left with two. Any cycle left is a
//! self-touching curl, which alpha cannot disambiguate: refused.

use super::settings::{AutoTraceError, AutoTraceInfo, AutoTraceSettings};
use super::skeleton::{Edge, Graph};
use super::smooth::{dedup, path_length};
use crate::trace::spline::Vec2;

impl Graph {
    pub(super) fn simplify(
        &mut self,
        settings: &AutoTraceSettings,
        info: &mut AutoTraceInfo,
    ) -> Result<(), AutoTraceError> {
        loop {
            let mut changed = self.contract_short_junction_edges(settings);
            changed |= self.drop_small_loops()?;
            changed |= self.prune_spurs(settings, info);
            changed |= self.join_through_degree_two();
            if !changed {
                return Ok(());
            }
        }
    }

    /// Contracts short junction-junction edges.
    fn contract_short_junction_edges(&mut self, settings: &AutoTraceSettings) -> bool {
        let mut changed = false;
        for index in 0..self.edges.len() {
            let Some(edge) = self.edges[index].clone() else { continue };
            if edge.a == edge.b {
                continue;
            }
            let radius = self.nodes[edge.a].radius.max(self.nodes[edge.b].radius);
            if self.degree(edge.a) >= 3
                && self.degree(edge.b) >= 3
                && edge.length < settings.junction_merge_factor * radius
            {
                self.edges[index] = None;
                self.merge_nodes(edge.a, edge.b);
                changed = true;
            }
        }
        changed
    }

    /// Small loops (a junction cluster's false cycles) go; long ones are curls.
    fn drop_small_loops(&mut self) -> Result<bool, AutoTraceError> {
        let mut changed = false;
        for index in 0..self.edges.len() {
            let Some(edge) = self.edges[index].clone() else { continue };
            if edge.a == edge.b {
                if edge.length < std::f64::consts::PI * self.nodes[edge.a].radius * 1.5 {
                    self.edges[index] = None;
                    changed = true;
                } else {
                    return Err(AutoTraceError::Cycle { at: edge.path[edge.path.len() / 2], around: None });
                }
            }
        }
        for first in 0..self.edges.len() {
            for second in first + 1..self.edges.len() {
                let (Some(a), Some(b)) = (&self.edges[first], &self.edges[second]) else { continue };
                let same = (a.a == b.a && a.b == b.b) || (a.a == b.b && a.b == b.a);
                if !same {
                    continue;
                }
                let radius = self.nodes[a.a].radius.max(self.nodes[a.b].radius);
                if a.length + b.length < std::f64::consts::PI * radius * 2.0 {
                    let longer = if a.length >= b.length { first } else { second };
                    self.edges[longer] = None;
                    changed = true;
                } else {
                    return Err(AutoTraceError::Cycle { at: a.path[a.path.len() / 2], around: None });
                }
            }
        }
        Ok(changed)
    }

    /// Prunes spurs at every junction, all at once, keeping the longest if all are spurs.
    fn prune_spurs(&mut self, settings: &AutoTraceSettings, info: &mut AutoTraceInfo) -> bool {
        let mut changed = false;
        let mut prune = Vec::new();
        for node in 0..self.nodes.len() {
            if !self.nodes[node].alive || self.degree(node) < 3 {
                continue;
            }
            let limit = settings.spur_factor * self.nodes[node].radius;
            let at = self.edges_at(node);
            let spurs: Vec<usize> = at
                .iter()
                .copied()
                .filter(|&i| {
                    self.edges[i].as_ref().is_some_and(|e| {
                        let other = if e.a == node { e.b } else { e.a };
                        other != node && self.degree(other) == 1 && e.length < limit
                    })
                })
                .collect();
            if spurs.is_empty() {
                continue;
            }
            let keep = if spurs.len() == at.len() {
                spurs.iter().copied().max_by(|&x, &y| self.edge_length(x).total_cmp(&self.edge_length(y)))
            } else {
                None
            };
            prune.extend(spurs.into_iter().filter(|&s| Some(s) != keep));
        }
        prune.sort_unstable();
        prune.dedup();
        for index in prune {
            if let Some(edge) = self.edges[index].take() {
                let tip = if self.degree(edge.a) == 0 { edge.a } else { edge.b };
                self.nodes[tip].alive = self.degree(tip) > 0;
                info.pruned_spurs.push(edge.path);
                changed = true;
            }
        }
        changed
    }

    /// Joins edges through nodes of degree 2.
    fn join_through_degree_two(&mut self) -> bool {
        let mut changed = false;
        for node in 0..self.nodes.len() {
            if !self.nodes[node].alive || self.degree(node) != 2 {
                continue;
            }
            let at = self.edges_at(node);
            if at.len() != 2 {
                continue; // a self-loop
            }
            let (Some(first), Some(second)) = (self.edges[at[0]].take(), self.edges[at[1]].take()) else {
                continue;
            };
            let mut path =
                if first.b == node { first.path.clone() } else { first.path.iter().rev().copied().collect() };
            let tail: Vec<Vec2> =
                if second.a == node { second.path.clone() } else { second.path.iter().rev().copied().collect() };
            path.extend(tail.into_iter().skip(1));
            dedup(&mut path);
            let a = if first.b == node { first.a } else { first.b };
            let b = if second.a == node { second.b } else { second.a };
            let length = path_length(&path);
            self.edges[at[0]] = Some(Edge { a, b, path, length });
            self.nodes[node].alive = false;
            changed = true;
        }
        changed
    }

    /// Moves every edge of `gone` to `kept`; the merged node sits at their mean.
    fn merge_nodes(&mut self, kept: usize, gone: usize) {
        let (a, b) = (self.nodes[kept].position, self.nodes[gone].position);
        self.nodes[kept].position = [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0];
        self.nodes[kept].radius = self.nodes[kept].radius.max(self.nodes[gone].radius);
        self.nodes[gone].alive = false;
        let position = self.nodes[kept].position;
        for edge in self.edges.iter_mut().flatten() {
            if edge.a == gone {
                edge.a = kept;
            }
            if edge.b == gone {
                edge.b = kept;
            }
            if edge.a == kept
                && let Some(first) = edge.path.first_mut()
            {
                *first = position;
            }
            if edge.b == kept
                && let Some(last) = edge.path.last_mut()
            {
                *last = position;
            }
            edge.length = path_length(&edge.path);
        }
    }
}
