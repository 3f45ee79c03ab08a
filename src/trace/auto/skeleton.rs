//! The skeleton graph (after skan, Nunez-Iglesias et al., PeerJ 2018): end pixels and junction
//! pixels of the thinned mask are nodes, 8-connected junction pixels are one node, and the pixel
//! paths between nodes are edges. A diagonal step is ignored where an orthogonal path exists, so
//! staircases are not junctions.

use super::settings::AutoTraceError;
use super::smooth::{dedup, path_length};
use crate::trace::spline::Vec2;

#[derive(Debug, Clone)]
pub(super) struct Node {
    pub(super) position: Vec2,
    pub(super) radius: f64,
    pub(super) alive: bool,
}

#[derive(Debug, Clone)]
pub(super) struct Edge {
    pub(super) a: usize,
    pub(super) b: usize,
    /// Pixel centres from node a to node b.
    pub(super) path: Vec<Vec2>,
    pub(super) length: f64,
}

pub(super) struct Graph {
    pub(super) nodes: Vec<Node>,
    pub(super) edges: Vec<Option<Edge>>,
    /// Inside distance of every pixel (the exact transform), for radii along paths.
    field: Vec<f32>,
    width: usize,
}

impl Graph {
    pub(super) fn build(on: &[bool], width: usize, height: usize, field: &[f32]) -> Result<Self, AutoTraceError> {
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
            return Err(AutoTraceError::Cycle { at: centre(pixel), around: None });
        }
        Ok(Self { nodes, edges, field: field.to_vec(), width })
    }

    /// How many edge ends meet at `node` (a self-loop counts twice).
    pub(super) fn degree(&self, node: usize) -> usize {
        self.edges.iter().flatten().map(|e| usize::from(e.a == node) + usize::from(e.b == node)).sum()
    }

    /// The live edges touching `node`.
    pub(super) fn edges_at(&self, node: usize) -> Vec<usize> {
        (0..self.edges.len()).filter(|&i| self.edges[i].as_ref().is_some_and(|e| e.a == node || e.b == node)).collect()
    }

    /// Inside distance at a point (nearest pixel).
    pub(super) fn radius_at(&self, point: Vec2) -> f64 {
        let height = self.field.len() / self.width;
        let x = (point[0].floor().max(0.0) as usize).min(self.width - 1);
        let y = (point[1].floor().max(0.0) as usize).min(height - 1);
        f64::from(self.field[y * self.width + x]).max(0.0)
    }

    /// Length of a live edge; 0 for a removed one.
    pub(super) fn edge_length(&self, index: usize) -> f64 {
        self.edges[index].as_ref().map_or(0.0, |e| e.length)
    }
}
