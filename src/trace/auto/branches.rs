//! Splitting the simplified skeleton into branches: every connected piece is a tree, walked from
//! its root tip (the thickest end, else the lowest). At a junction the branch goes on into the
//! straightest continuation when it is clearly straighter than the others; otherwise it ends and
//! every way on is a child. Each branch's pixel path then becomes smoothed control points.

use super::settings::{AutoTraceError, AutoTraceInfo, AutoTraceSettings};
use super::skeleton::Graph;
use super::smooth::{dedup, direction_back, direction_forward, resample, smooth};
use crate::trace::document::BranchTrace;
use crate::trace::raster::Raster;
use crate::trace::segments::PresetOverride;
use crate::trace::spline::{SpinePoint, Vec2, normalize, sub};
use crate::trace::thickness::width_across;

/// A branch as the walk found it: its parent (an index among all branches), its pixel path, and
/// whether its base and its tip are free ends.
struct WalkedBranch {
    parent: Option<usize>,
    points: Vec<Vec2>,
    free_base: bool,
    free_tip: bool,
}

impl Graph {
    /// Splits the tree of every piece into branches; returns the branches, the specks skipped and
    /// the pieces traced.
    pub(super) fn branches(
        &self,
        painting: &Raster,
        settings: &AutoTraceSettings,
        info: &mut AutoTraceInfo,
    ) -> Result<(Vec<BranchTrace>, usize, usize), AutoTraceError> {
        let (piece_of, pieces) = self.pieces();
        let mut branches = Vec::new();
        let mut specks = 0;
        let mut traced = 0;
        for members in &pieces {
            let edge_ids: Vec<usize> = (0..self.edges.len())
                .filter(|&i| self.edges[i].as_ref().is_some_and(|e| piece_of[e.a] == piece_of[members[0]]))
                .collect();
            if edge_ids.len() + 1 != members.len() {
                let at = self.edges[edge_ids[0]].as_ref().map_or([0.0, 0.0], |e| e.path[e.path.len() / 2]);
                return Err(AutoTraceError::Cycle { at, around: None });
            }
            let total: f64 = edge_ids.iter().map(|&i| self.edge_length(i)).sum();
            let radius = members.iter().map(|&n| self.nodes[n].radius).fold(0.5, f64::max);
            if (total * radius * 2.0) < settings.min_component_pixels as f64 || total < 2.0 {
                specks += 1;
                continue;
            }
            traced += 1;
            self.trace_piece(members, painting, settings, info, &mut branches);
        }
        Ok((branches, specks, traced))
    }

    /// Pieces: connected sets of live nodes; also the piece of every node.
    fn pieces(&self) -> (Vec<usize>, Vec<Vec<usize>>) {
        let live: Vec<usize> = (0..self.nodes.len()).filter(|&n| self.nodes[n].alive && self.degree(n) > 0).collect();
        let mut piece_of = vec![usize::MAX; self.nodes.len()];
        let mut pieces: Vec<Vec<usize>> = Vec::new();
        for &start in &live {
            if piece_of[start] != usize::MAX {
                continue;
            }
            let id = pieces.len();
            let mut members = vec![start];
            piece_of[start] = id;
            let mut cursor = 0;
            while cursor < members.len() {
                for index in self.edges_at(members[cursor]) {
                    let Some(edge) = &self.edges[index] else { continue };
                    for next in [edge.a, edge.b] {
                        if piece_of[next] == usize::MAX {
                            piece_of[next] = id;
                            members.push(next);
                        }
                    }
                }
                cursor += 1;
            }
            pieces.push(members);
        }
        (piece_of, pieces)
    }

    fn trace_piece(
        &self,
        members: &[usize],
        painting: &Raster,
        settings: &AutoTraceSettings,
        info: &mut AutoTraceInfo,
        branches: &mut Vec<BranchTrace>,
    ) {
        for &node in members {
            if self.degree(node) >= 3 {
                info.junctions.push(self.nodes[node].position);
            }
        }
        let root = self.root(members, painting);
        let first_index = branches.len();
        let walked = self.walk(root, first_index, settings);
        for (index, branch) in walked.into_iter().enumerate() {
            let name = if index == 0 && first_index == 0 {
                "main".to_string()
            } else {
                format!("branch-{}", first_index + index)
            };
            branches.push(BranchTrace {
                name,
                parent: branch.parent,
                attach_s: None,
                points: self.control_points(&branch, painting, settings, info),
                radii: None,
                preset: PresetOverride::default(),
            });
        }
    }

    /// Root: the clearly thickest tip, else the lowest (plants grow up), then the leftmost.
    fn root(&self, members: &[usize], painting: &Raster) -> usize {
        let tips: Vec<usize> = members.iter().copied().filter(|&n| self.degree(n) == 1).collect();
        let end_radius = |tip: usize| {
            let edge = self.edges_at(tip)[0];
            let path = &self.edges[edge].as_ref().map_or(&[][..], |e| &e.path[..]).to_vec();
            let from_tip = if self.edges[edge].as_ref().is_some_and(|e| e.a == tip) {
                path.clone()
            } else {
                path.iter().rev().copied().collect()
            };
            // Width a few radii inside the end, from alpha.
            let probe = from_tip.get((from_tip.len() / 4).min(8)).copied().unwrap_or(self.nodes[tip].position);
            let direction =
                normalize(sub(from_tip.get((from_tip.len() / 4).min(8) + 1).copied().unwrap_or(probe), probe));
            let normal = [-direction[1], direction[0]];
            width_across(painting, SpinePoint { position: probe, tangent: direction, normal, curvature: 0.0 }, 256.0)
        };
        if tips.is_empty() {
            return members[0];
        }
        let widths: Vec<f64> = tips.iter().map(|&t| end_radius(t)).collect();
        let thickest = (0..tips.len()).max_by(|&a, &b| widths[a].total_cmp(&widths[b])).unwrap_or(0);
        let second = widths.iter().enumerate().filter(|&(i, _)| i != thickest).map(|(_, &w)| w).fold(0.0, f64::max);
        if widths[thickest] > 1.15 * second {
            tips[thickest]
        } else {
            *tips
                .iter()
                .max_by(|&&a, &&b| {
                    let (pa, pb) = (self.nodes[a].position, self.nodes[b].position);
                    pa[1].total_cmp(&pb[1]).then(pb[0].total_cmp(&pa[0]))
                })
                .unwrap_or(&tips[0])
        }
    }

    /// Walks the tree from `root`, depth first; the branches come out parents first, numbered
    /// from `first_index`.
    fn walk(&self, root: usize, first_index: usize, settings: &AutoTraceSettings) -> Vec<WalkedBranch> {
        // Where a branch starts: its node, the edge arrived by, its parent, its points so far.
        struct Pending {
            node: usize,
            via: Option<usize>,
            parent: Option<usize>,
            points: Vec<Vec2>,
        }
        let mut stack = vec![Pending { node: root, via: None, parent: None, points: vec![self.nodes[root].position] }];
        let mut walked: Vec<WalkedBranch> = Vec::new();
        while let Some(Pending { node, via, parent, mut points }) = stack.pop() {
            let mut current_node = node;
            let mut current_via = via;
            let branch_index = walked.len();
            walked.push(WalkedBranch { parent, points: Vec::new(), free_base: parent.is_none(), free_tip: false });
            loop {
                let outgoing: Vec<usize> =
                    self.edges_at(current_node).into_iter().filter(|&e| Some(e) != current_via).collect();
                if outgoing.is_empty() {
                    walked[branch_index].free_tip = true;
                    break;
                }
                let oriented = |edge: usize| -> Vec<Vec2> {
                    let e = self.edges[edge].as_ref().map(|e| (e.a, e.path.clone()));
                    match e {
                        Some((a, path)) if a == current_node => path,
                        Some((_, path)) => path.into_iter().rev().collect(),
                        None => Vec::new(),
                    }
                };
                let choose = if current_via.is_none() {
                    Some(outgoing[0])
                } else {
                    let window = (self.nodes[current_node].radius * 2.0).max(4.0);
                    let incoming = direction_back(&points, window);
                    let mut turns: Vec<(f64, usize)> = outgoing
                        .iter()
                        .map(|&e| {
                            let out = direction_forward(&oriented(e), window);
                            let cos = (incoming[0] * out[0] + incoming[1] * out[1]).clamp(-1.0, 1.0);
                            (cos.acos().to_degrees(), e)
                        })
                        .collect();
                    turns.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                    let clear = turns.len() == 1 || turns[1].0 - turns[0].0 >= settings.continue_margin_degrees;
                    (turns[0].0 < settings.continue_angle_degrees && clear).then_some(turns[0].1)
                };
                for &edge in outgoing.iter().rev() {
                    if Some(edge) == choose {
                        continue;
                    }
                    let path = oriented(edge);
                    let other =
                        self.edges[edge].as_ref().map_or(current_node, |e| if e.a == current_node { e.b } else { e.a });
                    stack.push(Pending {
                        node: other,
                        via: Some(edge),
                        parent: Some(first_index + branch_index),
                        points: path,
                    });
                }
                let Some(edge) = choose else { break };
                let path = oriented(edge);
                points.extend(path.into_iter().skip(1));
                current_via = Some(edge);
                current_node =
                    self.edges[edge].as_ref().map_or(current_node, |e| if e.a == current_node { e.b } else { e.a });
            }
            dedup(&mut points);
            walked[branch_index].points = points;
        }
        walked
    }

    /// A walked branch's control points: its pixel path smoothed (Gaussian), its free ends
    /// re-extended to the silhouette (thinning stops about one radius short of a square end), and
    /// points taken at an even spacing. Records the free ends in `info`.
    fn control_points(
        &self,
        branch: &WalkedBranch,
        painting: &Raster,
        settings: &AutoTraceSettings,
        info: &mut AutoTraceInfo,
    ) -> Vec<Vec2> {
        // Wide branches have long staircase runs in their skeleton: smooth and space the
        // control points with the branch's radius (median inside distance along the path).
        let mut radii: Vec<f64> = branch.points.iter().map(|&p| self.radius_at(p)).collect();
        radii.sort_by(f64::total_cmp);
        let radius = radii.get(radii.len() / 2).copied().unwrap_or(1.0);
        let sigma = settings.smoothing.max(radius / 3.0);
        let spacing = settings.control_spacing.max((radius / 2.0).min(8.0));
        let mut smoothed = smooth(&branch.points, sigma);
        if branch.free_tip {
            smoothed = self.extend_free_end(smoothed, painting);
            info.ends.push(smoothed[smoothed.len() - 1]);
        }
        if branch.free_base {
            smoothed.reverse();
            smoothed = self.extend_free_end(smoothed, painting);
            smoothed.reverse();
            info.ends.push(smoothed[0]);
        }
        // Smooth once more so the joins between the skeleton and the re-extended ends carry no
        // kink.
        if branch.free_tip || branch.free_base {
            smoothed = smooth(&smoothed, sigma);
        }
        resample(&smoothed, spacing)
    }
}
