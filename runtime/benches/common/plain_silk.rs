//! A plain silk step, written the straightforward way, as the yardstick for sprig's
//! [`SilkSystem`](sprig_runtime::sim::silk::SilkSystem): each chain a vector of nodes (f64, array
//! of structures), chains stepped in parallel with rayon, every substep in separate passes over
//! the chain: move the pinned root, position Verlet with radial damping toward the root, one XPBD
//! projection per link root to tip, the maximum node distance, the maximum node speed. The same
//! operations as sprig's shipped path (one iteration a substep, the Gauss-Seidel sweep; a free
//! tip), so the two compute the same thing (`runtime/tests/plain_references.rs` checks it).

#![allow(dead_code)]

use glam::DVec2;
use rayon::prelude::*;

/// Below this length a link has no direction and is skipped (as in sprig).
const DEGENERATE: f64 = 1e-9;

#[derive(Debug, Clone, Copy)]
struct Node {
    position: DVec2,
    previous: DVec2,
    inverse_mass: f64,
}

/// One thread: its nodes, its links' rest lengths and limits, its root's anchor slot.
#[derive(Debug, Clone)]
pub struct PlainChain {
    nodes: Vec<Node>,
    rest: Vec<f64>,
    max_stretch: f64,
    max_speed: f64,
    compliance: f64,
    radial_damping: f64,
    anchor: usize,
}

/// Every thread, with the solver settings and last frame's anchors.
#[derive(Debug, Clone)]
pub struct PlainSilk {
    pub chains: Vec<PlainChain>,
    frame_dt: f64,
    substeps: u32,
    anchors: Vec<DVec2>,
}

impl PlainSilk {
    /// Chains from the same specs sprig takes (root pinned to its anchor slot, tip free).
    pub fn new(specs: &[sprig_runtime::sim::silk::ChainSpec], anchors: &[DVec2], frame_dt: f64, substeps: u32) -> Self {
        let chains = specs
            .iter()
            .map(|spec| {
                let anchor = spec.root.expect("the plain step pins every root");
                assert!(spec.tip.is_none(), "the plain step has free tips only");
                let nodes = spec
                    .positions
                    .iter()
                    .zip(&spec.masses)
                    .enumerate()
                    .map(|(i, (&position, &mass))| {
                        let position = if i == 0 { anchors[anchor] } else { position };
                        Node { position, previous: position, inverse_mass: if i == 0 { 0.0 } else { 1.0 / mass } }
                    })
                    .collect();
                PlainChain {
                    nodes,
                    rest: spec.rest_lengths.clone(),
                    max_stretch: spec.max_stretch,
                    max_speed: spec.max_speed,
                    compliance: spec.compliance,
                    radial_damping: spec.radial_damping,
                    anchor,
                }
            })
            .collect();
        Self { chains, frame_dt, substeps, anchors: anchors.to_vec() }
    }

    /// One frame: gravity and wind as accelerations, the anchors where they are at its end.
    pub fn step(&mut self, gravity: DVec2, wind: DVec2, anchors: &[DVec2]) {
        let h = self.frame_dt / f64::from(self.substeps);
        let substeps = self.substeps;
        let from = &self.anchors;
        self.chains.par_iter_mut().for_each(|chain| {
            let (start, end) = (from[chain.anchor], anchors[chain.anchor]);
            for substep in 0..substeps {
                let t = f64::from(substep + 1) / f64::from(substeps);
                chain.substep(start.lerp(end, t), (gravity + wind) * (h * h), h);
            }
        });
        self.anchors.copy_from_slice(anchors);
    }

    pub fn positions(&self, chain: usize) -> Vec<DVec2> {
        self.chains[chain].nodes.iter().map(|node| node.position).collect()
    }
}

impl PlainChain {
    fn substep(&mut self, root: DVec2, gravity_step: DVec2, h: f64) {
        let nodes = &mut self.nodes;
        nodes[0].previous = nodes[0].position;
        nodes[0].position = root;
        // Verlet, the radial part of the velocity relative to the root decaying.
        let (pivot, pivot_step) = (nodes[0].position, nodes[0].position - nodes[0].previous);
        let damping = 1.0 - (-self.radial_damping * h).exp();
        for node in nodes.iter_mut().filter(|node| node.inverse_mass > 0.0) {
            let mut velocity = node.position - node.previous;
            if self.radial_damping > 0.0 {
                let r = pivot - node.position;
                let r2 = r.length_squared();
                let inverse_r2 = if r2 > DEGENERATE * DEGENERATE { 1.0 / r2 } else { 0.0 };
                velocity -= r * ((velocity - pivot_step).dot(r) * inverse_r2 * damping);
            }
            node.previous = node.position;
            node.position += velocity + gravity_step;
        }
        // One XPBD projection per link, root to tip.
        let alpha = self.compliance / (h * h);
        for (i, &rest) in self.rest.iter().enumerate() {
            let (a, b) = (nodes[i], nodes[i + 1]);
            let denominator = a.inverse_mass + b.inverse_mass + alpha;
            let d = b.position - a.position;
            let length = d.length();
            if denominator <= 0.0 || length <= DEGENERATE {
                continue;
            }
            let correction = d / length * (-(length - rest) / denominator);
            nodes[i].position -= correction * a.inverse_mass;
            nodes[i + 1].position += correction * b.inverse_mass;
        }
        // The maximum node distance, root to tip: too far from its predecessor, a node is pulled
        // back and loses its outward velocity relative to it.
        for (i, &rest) in self.rest.iter().enumerate() {
            let (a, b) = (nodes[i], nodes[i + 1]);
            let d = b.position - a.position;
            let length = d.length();
            let limit = rest * self.max_stretch;
            if b.inverse_mass <= 0.0 || length <= limit {
                continue;
            }
            let n = d / length;
            let shift = d * (limit / length - 1.0);
            let outward = ((b.position - b.previous) - (a.position - a.previous)).dot(n).max(0.0);
            nodes[i + 1].position += shift;
            nodes[i + 1].previous += shift + n * outward;
        }
        // The maximum node speed.
        let max_step = self.max_speed * h;
        for node in nodes.iter_mut().filter(|node| node.inverse_mass > 0.0) {
            let velocity = node.position - node.previous;
            let speed = velocity.length();
            if speed > max_step {
                node.previous = node.position - velocity * (max_step / speed);
            }
        }
    }
}
