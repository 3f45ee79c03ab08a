//! A plain plant step, written as one would without any effort at speed: one record per segment
//! (its constants and its state together), the segments walked in index order for the pose and in
//! reverse for the loads, each load sum added into its parent's, every joint sampled against the
//! terrain, the library's sine and cosine. It computes what sprig's `Plant::step` computes for a
//! fully grown plant (`runtime/tests/plain_references.rs` checks it), so timing the two compares
//! the same work: the cantilever loads of each joint's subtree, each joint's backward-Euler step
//! with its drag and restoring load folded in (substepped past a quarter radian of turn, with the
//! load turning rigidly with the joint), the one-radian turn limit, and the terrain push-out
//! (Newton on the turn angle, then a search and bisection when more than a texel in).

use glam::Vec2;
use sprig_runtime::sim::Environment;
use sprig_runtime::sim::plant::{NO_PARENT, PlantModel, PlantState};
use sprig_runtime::sim::terrain::Terrain;

/// The same bounds as sprig's step (`runtime/src/sim/plant/step.rs` and `contact.rs`).
const SUBSTEP_TURN: f32 = 0.25;
const MAX_TURN_PER_STEP: f32 = 1.0;
const MAX_JOINT_SUBSTEPS: u32 = 256;
const PUSH_OUT_ITERATIONS: usize = 4;
const PUSH_OUT_MAX_TURN: f32 = 0.5;
const PUSH_OUT_SEARCH_TURNS: usize = 32;

fn direction(angle: f32) -> Vec2 {
    let (sin, cos) = f64::from(angle).sin_cos();
    Vec2::new(cos as f32, sin as f32)
}

/// One segment: what the model says of it, and how it moves.
#[derive(Debug, Clone)]
struct Segment {
    parent: u32,
    attach: f32,
    anchor: Vec2,
    rest_angle: f32,
    length: f32,
    mass: f32,
    stiffness: f32,
    damping: f32,
    /// Rest-pose inertia of the segment and everything beyond it about its base.
    inertia: f32,
    angle: f32,
    omega: f32,
    absolute: f32,
    spin: f32,
    base: Vec2,
    base_velocity: Vec2,
    direction: Vec2,
}

/// The load on a segment and everything beyond it, about its base.
#[derive(Debug, Clone, Copy, Default)]
struct Load {
    force: Vec2,
    torque: f32,
    along: f32,
    mass: f32,
    first_moment: Vec2,
    second_moment: f32,
}

/// A fully grown plant stepped the plain way.
#[derive(Debug, Clone)]
pub struct PlainPlant {
    root: Vec2,
    segments: Vec<Segment>,
    loads: Vec<Load>,
}

impl PlainPlant {
    /// The plant in its rest pose, every segment at its full length.
    pub fn new(model: &PlantModel) -> Self {
        let mut segments: Vec<Segment> = model
            .segments
            .iter()
            .map(|s| Segment {
                parent: s.parent,
                attach: s.attach,
                anchor: s.anchor,
                rest_angle: s.rest_angle,
                length: s.length,
                mass: s.mass,
                stiffness: s.stiffness,
                damping: s.damping,
                inertia: 0.0,
                angle: s.rest_angle,
                omega: 0.0,
                absolute: 0.0,
                spin: 0.0,
                base: Vec2::ZERO,
                base_velocity: Vec2::ZERO,
                direction: Vec2::X,
            })
            .collect();
        // The rest pose, then each joint's inertia as the direct sum over the rods beyond it.
        Self::pose_of(&mut segments, model.root, None);
        let n = segments.len();
        for i in 0..n {
            let mut inertia = 0.0f64;
            for j in i..n {
                if !Self::hangs_from(&segments, j, i) {
                    continue;
                }
                let (s, offset) = (&segments[j], (segments[j].base - segments[i].base).as_dvec2());
                let (m, l) = (f64::from(s.mass), f64::from(s.length));
                inertia += m * (offset.length_squared() + offset.dot(s.direction.as_dvec2()) * l + l * l / 3.0);
            }
            segments[i].inertia = inertia as f32;
        }
        Self { root: model.root, loads: vec![Load::default(); n], segments }
    }

    /// True when segment `j` is `i` or beyond it.
    fn hangs_from(segments: &[Segment], mut j: usize, i: usize) -> bool {
        loop {
            if j == i {
                return true;
            }
            if segments[j].parent == NO_PARENT {
                return false;
            }
            j = segments[j].parent as usize;
        }
    }

    /// Takes over sprig's moving state (angles, rates and the pose they give), so that one step of
    /// each from the same state can be compared.
    pub fn set_state(&mut self, state: &PlantState) {
        for (i, s) in self.segments.iter_mut().enumerate() {
            (s.angle, s.omega, s.absolute, s.spin) = (state.angle[i], state.omega[i], state.absolute[i], state.spin[i]);
            (s.base, s.base_velocity, s.direction) = (state.base[i], state.base_velocity[i], state.direction[i]);
        }
    }

    pub fn world_base(&self, i: usize) -> Vec2 {
        self.root + self.segments[i].base
    }

    pub fn world_end(&self, i: usize) -> Vec2 {
        let s = &self.segments[i];
        self.root + s.base + s.direction * s.length
    }

    pub fn segment_count(&self) -> usize {
        self.segments.len()
    }

    /// One step of `h` seconds at scene time `time`.
    pub fn step(&mut self, h: f32, time: f64, environment: &Environment, terrain: Option<&Terrain>) {
        let (wind, drag_rate) = match &environment.wind {
            Some(wind) => (wind.velocity_at(time, self.root), wind.drag),
            None => (Vec2::ZERO, 0.0),
        };
        // Loads, tip to root: each segment's own, then everything hanging from it added in.
        for (load, s) in self.loads.iter_mut().zip(&self.segments) {
            let half = s.direction * (0.5 * s.length);
            let centre_velocity = s.base_velocity + half.perp() * s.spin;
            let force = s.mass * (environment.gravity + drag_rate * (wind - centre_velocity));
            *load = Load {
                force,
                torque: half.perp_dot(force),
                along: half.dot(force),
                mass: s.mass,
                first_moment: half * s.mass,
                second_moment: s.mass * half.length_squared(),
            };
        }
        for i in (0..self.segments.len()).rev() {
            let parent = self.segments[i].parent;
            if parent == NO_PARENT {
                continue;
            }
            let p = parent as usize;
            let offset = self.segments[i].base - self.segments[p].base;
            let child = self.loads[i];
            let load = &mut self.loads[p];
            load.force += child.force;
            load.torque += child.torque + offset.perp_dot(child.force);
            load.along += child.along + offset.dot(child.force);
            load.second_moment +=
                child.second_moment + 2.0 * offset.dot(child.first_moment) + offset.length_squared() * child.mass;
            load.first_moment += child.first_moment + offset * child.mass;
            load.mass += child.mass;
        }
        // Each joint's implicit step, then the turn limit, root to tip.
        let mut turned = vec![0.0f32; self.segments.len()];
        for i in 0..self.segments.len() {
            let load = self.loads[i];
            let s = &mut self.segments[i];
            let start = s.angle;
            // Grown, only a segment of no length is locked (sprig locks below a thousandth of it).
            if s.length == 0.0 {
                (s.omega, s.angle) = (0.0, s.rest_angle);
            } else {
                let drag = drag_rate * load.second_moment;
                let damping = s.damping + drag;
                let torque = load.torque + drag * s.omega;
                let deflection = s.angle - s.rest_angle;
                let rate = (s.inertia * s.omega + h * (torque - s.stiffness * deflection))
                    / (s.inertia + h * damping + h * h * (s.stiffness + load.along.max(0.0)));
                if (h * rate).abs() <= SUBSTEP_TURN {
                    (s.omega, s.angle) = (rate, s.angle + h * rate);
                } else {
                    // Substeps, the load turning with the joint.
                    let count = (((h * rate).abs() / SUBSTEP_TURN).ceil() as u32).clamp(2, MAX_JOINT_SUBSTEPS);
                    let hs = h / count as f32;
                    let (mut turn, mut rate) = (0.0f32, s.omega);
                    for _ in 0..count {
                        let Vec2 { x: cos, y: sin } = direction(turn);
                        let turning_torque = torque * cos - load.along * sin;
                        let restoring = (load.along * cos + torque * sin).max(0.0);
                        rate = (s.inertia * rate + hs * (turning_torque - s.stiffness * (deflection + turn)))
                            / (s.inertia + hs * damping + hs * hs * (s.stiffness + restoring));
                        turn += hs * rate;
                    }
                    (s.omega, s.angle) = (rate, s.angle + turn);
                }
            }
            let turn = s.angle - start;
            let parent_turn = if s.parent == NO_PARENT { 0.0 } else { turned[s.parent as usize] };
            turned[i] = parent_turn + turn;
            if turn.abs() > MAX_TURN_PER_STEP || turned[i].abs() > MAX_TURN_PER_STEP {
                let limited = turn.clamp(-MAX_TURN_PER_STEP, MAX_TURN_PER_STEP);
                turned[i] = (parent_turn + limited).clamp(-MAX_TURN_PER_STEP, MAX_TURN_PER_STEP);
                let turn = turned[i] - parent_turn;
                (s.angle, s.omega) = (start + turn, turn / h);
            }
        }
        Self::pose_of(&mut self.segments, self.root, terrain);
    }

    /// Root to tip: each segment's pose from its parent's, its end pushed out of the terrain.
    fn pose_of(segments: &mut [Segment], root: Vec2, terrain: Option<&Terrain>) {
        for i in 0..segments.len() {
            let (absolute, spin, base, base_velocity, along_parent) = match segments[i].parent {
                NO_PARENT => (0.0, 0.0, segments[i].anchor, Vec2::ZERO, Vec2::ZERO),
                p => {
                    let parent = &segments[p as usize];
                    let along = parent.direction * (segments[i].attach * parent.length);
                    (parent.absolute, parent.spin, parent.base + along, parent.base_velocity, along)
                }
            };
            let s = &mut segments[i];
            s.absolute = absolute + s.angle;
            s.base = base;
            s.base_velocity = base_velocity + along_parent.perp() * spin;
            s.direction = direction(s.absolute);
            if let Some(terrain) = terrain
                && s.length > 0.0
            {
                push_out(terrain, root + s.base, s);
            }
            s.spin = spin + s.omega;
        }
    }
}

/// Turns the segment about its base until its end is out of the terrain: Newton on the turn angle
/// (steps capped at half a radian, a rate driving the end further in cancelled), then, when the end
/// is still more than a texel in, the smallest turn either way in steps of pi / 32 that frees it,
/// refined by bisection, or the shallowest one found.
fn push_out(terrain: &Terrain, world_base: Vec2, s: &mut Segment) {
    let depth_at = |direction: Vec2| terrain.depth(world_base + direction * s.length);
    if depth_at(s.direction) <= 0.0 {
        return;
    }
    let (start_angle, start_absolute) = (s.angle, s.absolute);
    for _ in 0..PUSH_OUT_ITERATIONS {
        let depth = depth_at(s.direction);
        if depth <= 0.0 {
            return;
        }
        let normal = terrain.outward_normal(world_base + s.direction * s.length);
        let slope = normal.dot(s.direction.perp() * s.length);
        let turn = if slope.abs() > depth / PUSH_OUT_MAX_TURN {
            depth / slope
        } else {
            PUSH_OUT_MAX_TURN * if slope < 0.0 { -1.0 } else { 1.0 }
        };
        s.angle += turn;
        s.absolute += turn;
        s.direction = direction(s.absolute);
        if s.omega * turn < 0.0 {
            s.omega = 0.0;
        }
    }
    let newton_depth = depth_at(s.direction);
    if newton_depth <= terrain.texel_size {
        return;
    }
    let depth_after = |turn: f32| depth_at(direction(start_absolute + turn));
    let step = std::f32::consts::PI / PUSH_OUT_SEARCH_TURNS as f32;
    let (mut best_turn, mut best_depth) = (s.angle - start_angle, newton_depth);
    let mut found = None;
    'search: for k in 1..=PUSH_OUT_SEARCH_TURNS {
        for sign in [1.0f32, -1.0] {
            let turn = sign * step * k as f32;
            let depth = depth_after(turn);
            if depth <= 0.0 {
                found = Some((turn, sign * step * (k - 1) as f32));
                break 'search;
            }
            if depth < best_depth {
                (best_turn, best_depth) = (turn, depth);
            }
        }
    }
    if let Some((mut outside, mut inside)) = found {
        for _ in 0..8 {
            let middle = 0.5 * (outside + inside);
            if depth_after(middle) <= 0.0 {
                outside = middle;
            } else {
                inside = middle;
            }
        }
        best_turn = outside;
    }
    s.angle = start_angle + best_turn;
    s.absolute = start_absolute + best_turn;
    s.direction = direction(s.absolute);
    s.omega = 0.0;
}
