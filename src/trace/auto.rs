//! The automatic trace from alpha: a fallback for parts without a hand trace, always with a
//! warning, and written out as an editable JSON trace.
//!
//! Steps, after the measurements in the research note on tracing (section 2.2-2.3):
//! 1. threshold alpha at 0.5 and thin the mask to a one-pixel skeleton (Zhang and Suen, "A fast
//!    parallel algorithm for thinning digital patterns", CACM 27(3), 1984);
//! 2. build the skeleton graph (after skan, Nunez-Iglesias et al., PeerJ 2018): end pixels and
//!    junction pixels are nodes, 8-connected junction pixels are one node, pixel paths between
//!    nodes are edges (a diagonal step is ignored where an orthogonal path exists, so staircases
//!    are not junctions);
//! 3. simplify: contract junction-junction edges shorter than the local radius (junction
//!    clusters become one node), drop cycles shorter than pi times the radius, prune tip edges
//!    shorter than `spur_factor` times the junction's radius (square ends grow two such spurs);
//!    any cycle left is a self-touching curl, which alpha cannot disambiguate: refused;
//! 4. split the tree into branches from the root tip (the thickest end, else the lowest): at a
//!    junction the branch goes on into the straightest continuation when it is clearly
//!    straighter than the others, otherwise it ends and every way on is a child;
//! 5. smooth each pixel path (Gaussian, sigma 2 px, ends reflected), take control points every
//!    4 px, and re-extend free ends along their end tangent to the silhouette (alpha = 0.5),
//!    since thinning stops about one radius short of a square end.

use serde::{Deserialize, Serialize};

use super::document::{BranchTrace, Trace, TraceSource};
use super::raster::Raster;
use super::segments::PresetOverride;
use super::spline::{Vec2, distance, normalize, sub};
use crate::mask::Mask;

/// Settings of the automatic trace.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AutoTraceSettings {
    /// Alpha at or above which a pixel belongs to the branch.
    pub threshold: f64,
    /// Tip edges shorter than this many times the radius at their junction are spurs.
    pub spur_factor: f64,
    /// Junction-junction edges shorter than this many times the radius are one junction.
    pub junction_merge_factor: f64,
    /// A branch continues through a junction when the straightest way on turns by less than this
    /// (degrees) and by at least `continue_margin_degrees` less than the next straightest.
    pub continue_angle_degrees: f64,
    pub continue_margin_degrees: f64,
    /// Connected pieces smaller than this many pixels are specks, ignored with a warning.
    pub min_component_pixels: usize,
    /// Smoothing of the pixel path, pixels (Gaussian sigma; at least a third of the branch's
    /// radius).
    pub smoothing: f64,
    /// Spacing of the control points written into the trace, pixels (at least half the branch's
    /// radius, up to 8).
    pub control_spacing: f64,
}

impl Default for AutoTraceSettings {
    fn default() -> Self {
        Self {
            threshold: 0.5,
            spur_factor: 2.0,
            junction_merge_factor: 1.0,
            continue_angle_degrees: 40.0,
            continue_margin_degrees: 20.0,
            min_component_pixels: 12,
            smoothing: 2.0,
            control_spacing: 4.0,
        }
    }
}

impl AutoTraceSettings {
    pub fn validate(&self) -> Result<(), String> {
        let checks = [
            ("auto.threshold", self.threshold, 0.01, 0.99),
            ("auto.spur_factor", self.spur_factor, 0.0, 100.0),
            ("auto.junction_merge_factor", self.junction_merge_factor, 0.0, 100.0),
            ("auto.continue_angle_degrees", self.continue_angle_degrees, 0.0, 180.0),
            ("auto.continue_margin_degrees", self.continue_margin_degrees, 0.0, 180.0),
            ("auto.smoothing", self.smoothing, 0.0, 64.0),
            ("auto.control_spacing", self.control_spacing, 1.0, 256.0),
        ];
        for (name, value, low, high) in checks {
            if !(value.is_finite() && value >= low && value <= high) {
                return Err(format!("{name} = {value} is outside [{low}, {high}]"));
            }
        }
        Ok(())
    }
}

/// What the automatic trace found, beside the trace itself (for warnings and the preview).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct AutoTraceInfo {
    /// Junction nodes after merging, part pixels.
    pub junctions: Vec<Vec2>,
    /// Free ends (tips and the root's base), part pixels.
    pub ends: Vec<Vec2>,
    /// Pruned spurs as pixel paths.
    pub pruned_spurs: Vec<Vec<Vec2>>,
    /// Skeleton edges left after simplification.
    pub edges: usize,
    /// Pieces of the mask too small to trace.
    pub specks: usize,
    /// Separate pieces traced (each one a root branch).
    pub components: usize,
}

/// Why the automatic trace cannot trace this part.
#[derive(Debug, Clone, PartialEq)]
pub enum AutoTraceError {
    /// Nothing above the threshold.
    Empty,
    /// The skeleton has a loop: a self-touching curl or a closed ring.
    Cycle { at: Vec2 },
}

/// Traces `painting` from its alpha.
pub fn auto_trace(painting: &Raster, settings: &AutoTraceSettings) -> Result<(Trace, AutoTraceInfo), AutoTraceError> {
    let (width, height) = (painting.width, painting.height);
    let mask = Mask::from_fn(width, height, |x, y| f64::from(painting.get(x, y)[3]) >= settings.threshold);
    if mask.inside_count() == 0 {
        return Err(AutoTraceError::Empty);
    }
    let field = crate::sdf::exact::signed_field(&mask);
    let skeleton = zhang_suen(&mask);
    let mut graph = Graph::build(&skeleton, width, height, &field.values)?;
    let mut info = AutoTraceInfo::default();
    graph.simplify(settings, &mut info)?;
    info.edges = graph.edges.iter().flatten().count();
    let (branches, specks, components) = graph.branches(painting, settings, &mut info)?;
    info.specks = specks;
    info.components = components;
    if branches.is_empty() {
        return Err(AutoTraceError::Empty);
    }
    Ok((Trace { source: TraceSource::Auto, branches }, info))
}

/// Zhang-Suen thinning; beyond the image counts as background.
pub fn zhang_suen(mask: &Mask) -> Vec<bool> {
    let (width, height) = (mask.width, mask.height);
    let mut on = mask.inside.clone();
    let at = |on: &[bool], x: i64, y: i64| -> bool {
        x >= 0 && y >= 0 && (x as usize) < width && (y as usize) < height && on[y as usize * width + x as usize]
    };
    let mut removals = Vec::new();
    loop {
        let mut changed = false;
        for step in 0..2 {
            removals.clear();
            for y in 0..height as i64 {
                for x in 0..width as i64 {
                    if !on[y as usize * width + x as usize] {
                        continue;
                    }
                    // P2..P9 clockwise from north.
                    let p = [
                        at(&on, x, y - 1),
                        at(&on, x + 1, y - 1),
                        at(&on, x + 1, y),
                        at(&on, x + 1, y + 1),
                        at(&on, x, y + 1),
                        at(&on, x - 1, y + 1),
                        at(&on, x - 1, y),
                        at(&on, x - 1, y - 1),
                    ];
                    let count = p.iter().filter(|&&v| v).count();
                    if !(2..=6).contains(&count) {
                        continue;
                    }
                    let transitions = (0..8).filter(|&i| !p[i] && p[(i + 1) % 8]).count();
                    if transitions != 1 {
                        continue;
                    }
                    let (p2, p4, p6, p8) = (p[0], p[2], p[4], p[6]);
                    // Step 1 needs P2.P4.P6 = 0 and P4.P6.P8 = 0; step 2 P2.P4.P8 = 0 and P2.P6.P8 = 0.
                    let keep = if step == 0 { p4 && p6 && (p2 || p8) } else { p2 && p8 && (p4 || p6) };
                    if !keep {
                        removals.push(y as usize * width + x as usize);
                    }
                }
            }
            for &index in &removals {
                on[index] = false;
            }
            changed |= !removals.is_empty();
        }
        if !changed {
            return on;
        }
    }
}

#[derive(Debug, Clone)]
struct Node {
    position: Vec2,
    radius: f64,
    alive: bool,
}

#[derive(Debug, Clone)]
struct Edge {
    a: usize,
    b: usize,
    /// Pixel centres from node a to node b.
    path: Vec<Vec2>,
    length: f64,
}

struct Graph {
    nodes: Vec<Node>,
    edges: Vec<Option<Edge>>,
    /// Inside distance of every pixel (the exact transform), for radii along paths.
    field: Vec<f32>,
    width: usize,
}

fn path_length(path: &[Vec2]) -> f64 {
    path.windows(2).map(|pair| distance(pair[0], pair[1])).sum()
}

impl Graph {
    fn build(on: &[bool], width: usize, height: usize, field: &[f32]) -> Result<Self, AutoTraceError> {
        let is_on = |x: i64, y: i64| {
            x >= 0 && y >= 0 && (x as usize) < width && (y as usize) < height && on[y as usize * width + x as usize]
        };
        // Neighbours with diagonal steps dropped where an orthogonal two-step path exists.
        let neighbours = |index: usize| -> Vec<usize> {
            let (x, y) = ((index % width) as i64, (index / width) as i64);
            let mut out = Vec::with_capacity(8);
            for (dx, dy) in [(0, -1), (1, 0), (0, 1), (-1, 0), (1, -1), (1, 1), (-1, 1), (-1, -1)] {
                if !is_on(x + dx, y + dy) {
                    continue;
                }
                if dx != 0 && dy != 0 && (is_on(x + dx, y) || is_on(x, y + dy)) {
                    continue;
                }
                out.push((y + dy) as usize * width + (x + dx) as usize);
            }
            out
        };
        let centre = |index: usize| [(index % width) as f64 + 0.5, (index / width) as f64 + 0.5];
        let pixels: Vec<usize> = (0..on.len()).filter(|&i| on[i]).collect();
        let degree: std::collections::HashMap<usize, usize> =
            pixels.iter().map(|&i| (i, neighbours(i).len())).collect();
        let mut node_of = vec![usize::MAX; on.len()];
        let mut nodes: Vec<Node> = Vec::new();
        for &pixel in &pixels {
            let d = degree[&pixel];
            if d == 2 || node_of[pixel] != usize::MAX || d == 0 {
                continue;
            }
            let id = nodes.len();
            if d == 1 {
                node_of[pixel] = id;
                nodes.push(Node { position: centre(pixel), radius: f64::from(field[pixel]).max(0.5), alive: true });
                continue;
            }
            // A junction cluster: flood over neighbouring junction pixels.
            let mut members = vec![pixel];
            node_of[pixel] = id;
            let mut cursor = 0;
            while cursor < members.len() {
                for next in neighbours(members[cursor]) {
                    if degree[&next] >= 3 && node_of[next] == usize::MAX {
                        node_of[next] = id;
                        members.push(next);
                    }
                }
                cursor += 1;
            }
            let sum = members.iter().fold([0.0, 0.0], |acc, &m| {
                let c = centre(m);
                [acc[0] + c[0], acc[1] + c[1]]
            });
            let count = members.len() as f64;
            let radius = members.iter().map(|&m| f64::from(field[m])).fold(0.5, f64::max);
            nodes.push(Node { position: [sum[0] / count, sum[1] / count], radius, alive: true });
        }
        // Walk the edges out of every node pixel.
        let mut visited = vec![false; on.len()];
        let mut used_steps = std::collections::HashSet::new();
        let mut edges = Vec::new();
        for &pixel in &pixels {
            let start_node = node_of[pixel];
            if start_node == usize::MAX {
                continue;
            }
            for first in neighbours(pixel) {
                if node_of[first] == start_node || used_steps.contains(&(pixel, first)) {
                    continue;
                }
                let mut path = vec![nodes[start_node].position, centre(pixel)];
                let (mut previous, mut current) = (pixel, first);
                used_steps.insert((pixel, first));
                loop {
                    path.push(centre(current));
                    if node_of[current] != usize::MAX {
                        break;
                    }
                    visited[current] = true;
                    let next = neighbours(current).into_iter().find(|&n| n != previous);
                    match next {
                        Some(next) => {
                            previous = current;
                            current = next;
                        }
                        None => break,
                    }
                }
                let end_node = node_of[current];
                if end_node == usize::MAX {
                    continue;
                }
                used_steps.insert((current, previous));
                path.push(nodes[end_node].position);
                dedup(&mut path);
                let length = path_length(&path);
                edges.push(Some(Edge { a: start_node, b: end_node, path, length }));
            }
        }
        // Degree-2 pixels never reached from a node form closed loops.
        if let Some(&pixel) = pixels.iter().find(|&&p| degree[&p] == 2 && node_of[p] == usize::MAX && !visited[p]) {
            return Err(AutoTraceError::Cycle { at: centre(pixel) });
        }
        Ok(Self { nodes, edges, field: field.to_vec(), width })
    }

    fn degree(&self, node: usize) -> usize {
        self.edges.iter().flatten().map(|e| usize::from(e.a == node) + usize::from(e.b == node)).sum()
    }

    fn edges_at(&self, node: usize) -> Vec<usize> {
        (0..self.edges.len()).filter(|&i| self.edges[i].as_ref().is_some_and(|e| e.a == node || e.b == node)).collect()
    }

    fn simplify(&mut self, settings: &AutoTraceSettings, info: &mut AutoTraceInfo) -> Result<(), AutoTraceError> {
        loop {
            let mut changed = false;
            // Contract short junction-junction edges.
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
            // Small loops (a junction cluster's false cycles) go; long ones are curls.
            for index in 0..self.edges.len() {
                let Some(edge) = self.edges[index].clone() else { continue };
                if edge.a == edge.b {
                    if edge.length < std::f64::consts::PI * self.nodes[edge.a].radius * 1.5 {
                        self.edges[index] = None;
                        changed = true;
                    } else {
                        return Err(AutoTraceError::Cycle { at: edge.path[edge.path.len() / 2] });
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
                        return Err(AutoTraceError::Cycle { at: a.path[a.path.len() / 2] });
                    }
                }
            }
            // Prune spurs at every junction, all at once, keeping the longest if all are spurs.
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
            // Join edges through nodes of degree 2.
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
            if !changed {
                return Ok(());
            }
        }
    }

    /// Inside distance at a point (nearest pixel).
    fn radius_at(&self, point: Vec2) -> f64 {
        let height = self.field.len() / self.width;
        let x = (point[0].floor().max(0.0) as usize).min(self.width - 1);
        let y = (point[1].floor().max(0.0) as usize).min(height - 1);
        f64::from(self.field[y * self.width + x]).max(0.0)
    }

    /// Re-extends the free end of `path` (its last point) to the silhouette. Thinning leaves the
    /// last radius or so unreliable (it retracts, forks into the corners of a square end, or
    /// bends into one), so that stretch is cut off, and the path is continued along the circle
    /// that fits its next stretch until the alpha integral across it falls to half its width
    /// (the end face) or the image ends.
    fn extend_free_end(&self, path: Vec<Vec2>, painting: &Raster) -> Vec<Vec2> {
        let total = path_length(&path);
        if path.len() < 3 || total < 3.0 {
            return path;
        }
        // Cut back one and a half radii (never more than a quarter of the path).
        let mut walked = 0.0;
        let mut radius: f64 = 0.5;
        let mut keep = path.len() - 1;
        while keep > 1 {
            radius = radius.max(self.radius_at(path[keep]));
            if walked >= (1.5 * radius).min(total / 4.0) {
                break;
            }
            walked += distance(path[keep], path[keep - 1]);
            keep -= 1;
        }
        let mut kept: Vec<Vec2> = path[..=keep].to_vec();
        // Circle through three points spread over the next stretch.
        // Long enough to average out the staircase of a thin skeleton.
        let window = (4.0 * radius).max(16.0).min(path_length(&kept) / 2.0).max(1.0);
        let end = kept[kept.len() - 1];
        let back = point_back(&kept, window);
        let middle = point_back(&kept, window / 2.0);
        let (a, b) = (sub(middle, back), sub(end, middle));
        let (la, lb, lc) = (super::spline::norm(a), super::spline::norm(b), distance(end, back));
        let curvature =
            if la > 0.0 && lb > 0.0 && lc > 0.0 { 2.0 * (a[0] * b[1] - a[1] * b[0]) / (la * lb * lc) } else { 0.0 };
        let chord = normalize(b);
        let mut heading = chord[1].atan2(chord[0]) + curvature * lb / 2.0;
        let cross_width = |p: Vec2, heading: f64| {
            let tangent = [heading.cos(), heading.sin()];
            super::thickness::width_across(
                painting,
                super::spline::SpinePoint { position: p, tangent, normal: [-tangent[1], tangent[0]], curvature: 0.0 },
                4.0 * radius + 8.0,
            )
        };
        let reference = cross_width(end, heading);
        let (width, height) = (painting.width as f64, painting.height as f64);
        let inside_image = |p: Vec2| p[0] >= 0.0 && p[1] >= 0.0 && p[0] <= width && p[1] <= height;
        // Follow the ridge one pixel at a time: predict along the circle, re-centre across the
        // branch on the alpha centroid, and stop at the end face (cross width below half).
        let mut point = end;
        let limit = (4.0 * radius + 24.0) as usize;
        for _ in 0..limit {
            let predicted_heading = heading + curvature;
            let predicted = [point[0] + predicted_heading.cos(), point[1] + predicted_heading.sin()];
            if !inside_image(predicted) {
                break;
            }
            if cross_width(predicted, predicted_heading) < 0.5 * reference {
                // The face lies within this pixel: bisect along the step.
                let (mut a, mut b) = (0.0, 1.0);
                for _ in 0..16 {
                    let t = (a + b) / 2.0;
                    let probe = [point[0] + t * predicted_heading.cos(), point[1] + t * predicted_heading.sin()];
                    if cross_width(probe, predicted_heading) >= 0.5 * reference {
                        a = t;
                    } else {
                        b = t;
                    }
                }
                let t = (a + b) / 2.0;
                point = [point[0] + t * predicted_heading.cos(), point[1] + t * predicted_heading.sin()];
                break;
            }
            // Small corrections only: near the end face the centroid must not pull the path round
            // the corner.
            let offset = centre_across(painting, predicted, predicted_heading, 4.0 * radius + 8.0).clamp(-0.3, 0.3);
            let normal = [-predicted_heading.sin(), predicted_heading.cos()];
            let centred = [predicted[0] + offset * normal[0], predicted[1] + offset * normal[1]];
            let step = sub(centred, point);
            if super::spline::norm(step) < 1e-6 {
                break;
            }
            let turned = super::spline::wrap_angle(step[1].atan2(step[0]) - predicted_heading).clamp(-0.05, 0.05);
            heading = predicted_heading + turned;
            point = centred;
            kept.push(point);
        }
        if distance(point, kept[kept.len() - 1]) > 1e-6 {
            kept.push(point);
        }
        kept
    }

    fn edge_length(&self, index: usize) -> f64 {
        self.edges[index].as_ref().map_or(0.0, |e| e.length)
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

    /// Splits the tree of every piece into branches; returns the branches, the specks skipped and
    /// the pieces traced.
    fn branches(
        &self,
        painting: &Raster,
        settings: &AutoTraceSettings,
        info: &mut AutoTraceInfo,
    ) -> Result<(Vec<BranchTrace>, usize, usize), AutoTraceError> {
        // Pieces: connected sets of live nodes.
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
        let mut branches = Vec::new();
        let mut specks = 0;
        let mut traced = 0;
        for members in &pieces {
            let edge_ids: Vec<usize> = (0..self.edges.len())
                .filter(|&i| self.edges[i].as_ref().is_some_and(|e| piece_of[e.a] == piece_of[members[0]]))
                .collect();
            if edge_ids.len() + 1 != members.len() {
                let at = self.edges[edge_ids[0]].as_ref().map_or([0.0, 0.0], |e| e.path[e.path.len() / 2]);
                return Err(AutoTraceError::Cycle { at });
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

    fn trace_piece(
        &self,
        members: &[usize],
        painting: &Raster,
        settings: &AutoTraceSettings,
        info: &mut AutoTraceInfo,
        branches: &mut Vec<BranchTrace>,
    ) {
        let tips: Vec<usize> = members.iter().copied().filter(|&n| self.degree(n) == 1).collect();
        for &node in members {
            if self.degree(node) >= 3 {
                info.junctions.push(self.nodes[node].position);
            }
        }
        // Root: the clearly thickest tip, else the lowest (plants grow up), then the leftmost.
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
            super::thickness::width_across(
                painting,
                super::spline::SpinePoint { position: probe, tangent: direction, normal, curvature: 0.0 },
                256.0,
            )
        };
        let root = if tips.is_empty() {
            members[0]
        } else {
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
        };
        // Walk: (node, edge arrived by, branch index, points so far).
        struct Pending {
            node: usize,
            via: Option<usize>,
            parent: Option<usize>,
            points: Vec<Vec2>,
        }
        let first_index = branches.len();
        let mut stack = vec![Pending { node: root, via: None, parent: None, points: vec![self.nodes[root].position] }];
        let mut raw: Vec<(Option<usize>, Vec<Vec2>, bool, bool)> = Vec::new(); // parent, points, free base, free tip
        while let Some(Pending { node, via, parent, mut points }) = stack.pop() {
            let mut current_node = node;
            let mut current_via = via;
            let branch_index = raw.len();
            raw.push((parent, Vec::new(), parent.is_none(), false));
            loop {
                let outgoing: Vec<usize> =
                    self.edges_at(current_node).into_iter().filter(|&e| Some(e) != current_via).collect();
                if outgoing.is_empty() {
                    raw[branch_index].3 = true;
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
            raw[branch_index].1 = points;
        }
        for (index, (parent, points, free_base, free_tip)) in raw.into_iter().enumerate() {
            // Wide branches have long staircase runs in their skeleton: smooth and space the
            // control points with the branch's radius (median inside distance along the path).
            let mut radii: Vec<f64> = points.iter().map(|&p| self.radius_at(p)).collect();
            radii.sort_by(f64::total_cmp);
            let radius = radii.get(radii.len() / 2).copied().unwrap_or(1.0);
            let sigma = settings.smoothing.max(radius / 3.0);
            let spacing = settings.control_spacing.max((radius / 2.0).min(8.0));
            let mut smoothed = smooth(&points, sigma);
            if free_tip {
                smoothed = self.extend_free_end(smoothed, painting);
                info.ends.push(smoothed[smoothed.len() - 1]);
            }
            if free_base {
                smoothed.reverse();
                smoothed = self.extend_free_end(smoothed, painting);
                smoothed.reverse();
                info.ends.push(smoothed[0]);
            }
            // Smooth once more so the joins between the skeleton and the re-extended ends carry no
            // kink.
            if free_tip || free_base {
                smoothed = smooth(&smoothed, sigma);
            }
            let controls = resample(&smoothed, spacing);
            let name = if index == 0 && first_index == 0 {
                "main".to_string()
            } else {
                format!("branch-{}", first_index + index)
            };
            branches.push(BranchTrace {
                name,
                parent,
                attach_s: None,
                points: controls,
                radii: None,
                preset: PresetOverride::default(),
            });
        }
    }
}

fn dedup(path: &mut Vec<Vec2>) {
    path.dedup_by(|b, a| distance(*a, *b) < 1e-9);
}

/// Unit direction of the last `window` px of a path, pointing forwards.
fn direction_back(points: &[Vec2], window: f64) -> Vec2 {
    let end = points[points.len() - 1];
    let mut walked = 0.0;
    let mut start = end;
    for pair in points.windows(2).rev() {
        walked += distance(pair[0], pair[1]);
        start = pair[0];
        if walked >= window {
            break;
        }
    }
    normalize(sub(end, start))
}

/// Offset along the normal (tangent at `heading` turned by +90 degrees) of the alpha centroid of
/// the branch's cross-section through `point`: the contiguous covered run around it.
fn centre_across(painting: &Raster, point: Vec2, heading: f64, max_half_width: f64) -> f64 {
    let normal = [-heading.sin(), heading.cos()];
    let sample = |n: f64| painting.alpha_bilinear(point[0] + n * normal[0], point[1] + n * normal[1]);
    let step = 0.25;
    let mut mass = sample(0.0);
    let mut moment = 0.0;
    for side in [-1.0, 1.0] {
        let mut run = 0;
        let mut n = step;
        while n <= max_half_width {
            let alpha = sample(side * n);
            mass += alpha;
            moment += alpha * side * n;
            run = if alpha < 0.01 { run + 1 } else { 0 };
            if run >= 4 {
                break;
            }
            n += step;
        }
    }
    if mass > 0.0 { moment / mass } else { 0.0 }
}

/// The point `window` px of arc length before the end of a path (or its start).
fn point_back(points: &[Vec2], window: f64) -> Vec2 {
    let mut walked = 0.0;
    for pair in points.windows(2).rev() {
        let length = distance(pair[0], pair[1]);
        if walked + length >= window {
            let t = (window - walked) / length;
            return [pair[1][0] + t * (pair[0][0] - pair[1][0]), pair[1][1] + t * (pair[0][1] - pair[1][1])];
        }
        walked += length;
    }
    points[0]
}

/// Unit direction of the first `window` px of a path.
fn direction_forward(points: &[Vec2], window: f64) -> Vec2 {
    let start = points[0];
    let mut walked = 0.0;
    let mut end = start;
    for pair in points.windows(2) {
        walked += distance(pair[0], pair[1]);
        end = pair[1];
        if walked >= window {
            break;
        }
    }
    normalize(sub(end, start))
}

/// Gaussian smoothing by arc length; beyond the ends the path is point-reflected, which keeps
/// straight ends straight and the end points in place.
fn smooth(points: &[Vec2], sigma: f64) -> Vec<Vec2> {
    if sigma <= 0.0 || points.len() < 3 {
        return points.to_vec();
    }
    let n = points.len();
    let mut arc = vec![0.0; n];
    for i in 1..n {
        arc[i] = arc[i - 1] + distance(points[i - 1], points[i]);
    }
    let total = arc[n - 1];
    let reach = 3.0 * sigma;
    // Extended samples: reflections of the first and last `reach` px.
    let mut samples: Vec<(f64, Vec2)> = Vec::new();
    for i in (1..n).rev() {
        if arc[i] > reach {
            continue;
        }
        samples.push((-arc[i], [2.0 * points[0][0] - points[i][0], 2.0 * points[0][1] - points[i][1]]));
    }
    samples.extend(arc.iter().copied().zip(points.iter().copied()));
    for i in (0..n - 1).rev() {
        if total - arc[i] > reach {
            break;
        }
        samples.push((
            2.0 * total - arc[i],
            [2.0 * points[n - 1][0] - points[i][0], 2.0 * points[n - 1][1] - points[i][1]],
        ));
    }
    samples.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut out = Vec::with_capacity(n);
    let mut low = 0;
    for i in 0..n {
        while samples[low].0 < arc[i] - reach {
            low += 1;
        }
        let mut sum = [0.0, 0.0];
        let mut weights = 0.0;
        let mut j = low;
        while j < samples.len() && samples[j].0 <= arc[i] + reach {
            let d = samples[j].0 - arc[i];
            let w = (-(d * d) / (2.0 * sigma * sigma)).exp();
            sum[0] += w * samples[j].1[0];
            sum[1] += w * samples[j].1[1];
            weights += w;
            j += 1;
        }
        out.push([sum[0] / weights, sum[1] / weights]);
    }
    out
}

/// Points every about `spacing` px along a polyline, both ends included.
fn resample(points: &[Vec2], spacing: f64) -> Vec<Vec2> {
    let total = path_length(points);
    let count = ((total / spacing).round() as usize).max(1);
    let step = total / count as f64;
    let mut out = vec![points[0]];
    let mut walked = 0.0;
    let mut target = step;
    for pair in points.windows(2) {
        let length = distance(pair[0], pair[1]);
        while length > 0.0 && walked + length >= target - 1e-9 && out.len() < count {
            let t = (target - walked) / length;
            out.push([pair[0][0] + t * (pair[1][0] - pair[0][0]), pair[0][1] + t * (pair[1][1] - pair[0][1])]);
            target += step;
        }
        walked += length;
    }
    out.push(points[points.len() - 1]);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thinning_a_bar_leaves_a_one_pixel_line_along_its_middle() {
        let mask = Mask::from_fn(30, 9, |x, y| (3..27).contains(&x) && (2..7).contains(&y));
        let skeleton = zhang_suen(&mask);
        for y in 0..9 {
            for x in 6..24 {
                assert_eq!(skeleton[y * 30 + x], y == 4, "({x}, {y})");
            }
        }
    }

    #[test]
    fn smoothing_keeps_a_straight_line_and_its_ends() {
        let line: Vec<Vec2> = (0..20).map(|i| [i as f64 + 0.5, 3.5]).collect();
        let smoothed = smooth(&line, 2.0);
        for (a, b) in line.iter().zip(&smoothed) {
            assert!(distance(*a, *b) < 1e-9);
        }
    }

    #[test]
    fn resampling_keeps_both_ends_and_even_spacing() {
        let line: Vec<Vec2> = (0..=20).map(|i| [i as f64, 0.0]).collect();
        let points = resample(&line, 4.0);
        assert_eq!(points.len(), 6);
        for (i, p) in points.iter().enumerate() {
            assert!((p[0] - 4.0 * i as f64).abs() < 1e-9, "{points:?}");
        }
    }
}
