//! A block of [`LANES`] chains with the same node count, node-major (`x[node][lane]`), and its
//! substep: Verlet, the XPBD links (Gauss-Seidel sweep or the direct solve) or the spring form,
//! the maximum node distance and speed, and the fused sweep of the shipped path.

// The lane loops index several arrays by the same lane on purpose.
#![allow(clippy::needless_range_loop)]

use glam::DVec2;

use super::direct::DirectSolve;
use super::kernels::{
    DEGENERATE_LENGTH, LANES, Lanes, Pivot, ZERO, clamp_distance_row, clamp_speed_row, integrate_row, project_row,
};
use super::settings::{AUTO_DIRECT_LINKS, ChainSpec, LinkModel, LinkSolver, SilkFrame, SolverSettings};

/// [`LANES`] chains with the same node count, node-major.
#[derive(Debug, Clone)]
pub(super) struct ChainBlock {
    pub(super) nodes: usize,
    lanes_used: usize,
    x: Vec<Lanes>,
    y: Vec<Lanes>,
    previous_x: Vec<Lanes>,
    previous_y: Vec<Lanes>,
    inverse_mass: Vec<Lanes>,
    rest: Vec<Lanes>,
    max_distance: Vec<Lanes>,
    lambda: Vec<Lanes>,
    /// `1 / (w_a + w_b + alpha~)` for the current substep length, 0 for a link with nothing free.
    inverse_denominator: Vec<Lanes>,
    direct_solve: DirectSolve,
    compliance: Lanes,
    max_speed: Lanes,
    radial_damping: Lanes,
    root_anchor: [Option<usize>; LANES],
    tip_anchor: [Option<usize>; LANES],
    any_radial_damping: bool,
    any_max_distance: bool,
    any_max_speed: bool,
    /// Whether any lane pins both ends with the node distance clamped (the clamp then needs the
    /// second pass, [`Self::clamp_between_anchors`]).
    any_clamped_between_anchors: bool,
}

impl ChainBlock {
    pub(super) fn empty(nodes: usize) -> Self {
        let links = nodes - 1;
        Self {
            nodes,
            lanes_used: 0,
            x: vec![ZERO; nodes],
            y: vec![ZERO; nodes],
            previous_x: vec![ZERO; nodes],
            previous_y: vec![ZERO; nodes],
            inverse_mass: vec![ZERO; nodes],
            rest: vec![ZERO; links],
            max_distance: vec![[f64::INFINITY; LANES]; links],
            lambda: vec![ZERO; links],
            inverse_denominator: vec![ZERO; links],
            direct_solve: DirectSolve::default(),
            compliance: ZERO,
            max_speed: [f64::INFINITY; LANES],
            radial_damping: ZERO,
            root_anchor: [None; LANES],
            tip_anchor: [None; LANES],
            any_radial_damping: false,
            any_max_distance: false,
            any_max_speed: false,
            any_clamped_between_anchors: false,
        }
    }

    /// Whether a chain of `nodes` nodes can join this block.
    pub(super) fn has_room_for(&self, nodes: usize) -> bool {
        self.nodes == nodes && self.lanes_used < LANES
    }

    /// Fills the next free lane and returns it. Unused lanes keep inverse mass 0 everywhere: they
    /// never move.
    pub(super) fn insert(&mut self, chain: &ChainSpec, anchors: &[DVec2]) -> usize {
        let lane = self.lanes_used;
        self.lanes_used += 1;
        for (i, position) in chain.positions.iter().enumerate() {
            let mut position = *position;
            if i == 0
                && let Some(slot) = chain.root
            {
                position = anchors[slot];
            }
            if i + 1 == self.nodes
                && let Some(slot) = chain.tip
            {
                position = anchors[slot];
            }
            self.x[i][lane] = position.x;
            self.y[i][lane] = position.y;
            self.previous_x[i][lane] = position.x;
            self.previous_y[i][lane] = position.y;
            self.inverse_mass[i][lane] = if chain.is_pinned(i) { 0.0 } else { 1.0 / chain.masses[i] };
        }
        for (i, &rest) in chain.rest_lengths.iter().enumerate() {
            self.rest[i][lane] = rest;
            self.max_distance[i][lane] = rest * chain.max_stretch;
        }
        self.compliance[lane] = chain.compliance;
        self.max_speed[lane] = chain.max_speed;
        self.radial_damping[lane] = chain.radial_damping;
        self.root_anchor[lane] = chain.root;
        self.tip_anchor[lane] = chain.tip;
        self.any_radial_damping |= chain.radial_damping > 0.0;
        self.any_max_distance |= chain.max_stretch.is_finite();
        self.any_max_speed |= chain.max_speed.is_finite();
        self.any_clamped_between_anchors |= chain.max_stretch.is_finite() && chain.tip.is_some();
        lane
    }

    /// Position of node `node` of lane `lane`.
    pub(super) fn position(&self, node: usize, lane: usize) -> DVec2 {
        DVec2::new(self.x[node][lane], self.y[node][lane])
    }

    /// How far node `node` of lane `lane` moved over the last substep (`x - x-`).
    pub(super) fn node_step(&self, node: usize, lane: usize) -> DVec2 {
        DVec2::new(self.x[node][lane] - self.previous_x[node][lane], self.y[node][lane] - self.previous_y[node][lane])
    }

    /// Length of link `link` of lane `lane`.
    pub(super) fn link_length(&self, link: usize, lane: usize) -> f64 {
        (self.x[link + 1][lane] - self.x[link][lane]).hypot(self.y[link + 1][lane] - self.y[link][lane])
    }

    pub(super) fn rest_length(&self, link: usize, lane: usize) -> f64 {
        self.rest[link][lane]
    }

    /// 0 for a pinned node.
    pub(super) fn inverse_mass(&self, node: usize, lane: usize) -> f64 {
        self.inverse_mass[node][lane]
    }

    pub(super) fn compliance(&self, lane: usize) -> f64 {
        self.compliance[lane]
    }

    /// True when every position and previous position is finite.
    pub(super) fn is_finite(&self) -> bool {
        [&self.x, &self.y, &self.previous_x, &self.previous_y]
            .iter()
            .all(|values| values.iter().all(|lanes| lanes.iter().all(|value| value.is_finite())))
    }

    /// Feeds every position bit of one lane to a hasher.
    pub(super) fn hash_lane<H: std::hash::Hasher>(&self, lane: usize, hasher: &mut H) {
        for values in [&self.x, &self.y, &self.previous_x, &self.previous_y] {
            for lanes in values {
                hasher.write_u64(lanes[lane].to_bits());
            }
        }
    }

    /// Advances every lane by one frame of `settings.substeps` substeps; `anchor_at(slot, t)` is
    /// where anchor `slot` is at fraction `t` of the frame.
    pub(super) fn step_frame(
        &mut self,
        settings: &SolverSettings,
        frame: &SilkFrame<'_>,
        anchor_at: &impl Fn(usize, f64) -> DVec2,
        allow_fused: bool,
    ) {
        let substeps = settings.substeps.max(1);
        let h = settings.substep_dt();
        let acceleration = frame.gravity + frame.wind;
        let step_x = acceleration.x * h * h;
        let step_y = acceleration.y * h * h;
        let mut alpha_tilde = ZERO;
        let mut damping_fraction = ZERO;
        let mut max_step = ZERO;
        for lane in 0..LANES {
            alpha_tilde[lane] = self.compliance[lane] / (h * h);
            // Exact exponential decay of the radial velocity over one substep: frame-rate independent.
            damping_fraction[lane] = 1.0 - (-self.radial_damping[lane] * h).exp();
            max_step[lane] = self.max_speed[lane] * h;
        }
        for link in 0..self.nodes - 1 {
            for lane in 0..LANES {
                let denominator = self.inverse_mass[link][lane] + self.inverse_mass[link + 1][lane] + alpha_tilde[lane];
                self.inverse_denominator[link][lane] = if denominator > 0.0 { 1.0 / denominator } else { 0.0 };
            }
        }
        let spring = settings.model == LinkModel::Spring;
        let direct = match settings.solver {
            LinkSolver::GaussSeidel => false,
            LinkSolver::Direct => true,
            LinkSolver::Auto => self.nodes - 1 > AUTO_DIRECT_LINKS,
        };
        if direct {
            self.direct_solve.prepare(self.nodes - 1);
        }
        let fused = allow_fused && !spring && !direct && settings.iterations == 1;
        for substep in 0..substeps {
            let t = f64::from(substep + 1) / f64::from(substeps);
            self.move_pinned_nodes(t, anchor_at);
            if fused {
                self.substep_fused(step_x, step_y, &damping_fraction, &max_step);
                if self.any_clamped_between_anchors {
                    self.clamp_between_anchors();
                }
                continue;
            }
            if spring {
                self.integrate::<true>(step_x, step_y, h, &damping_fraction);
            } else {
                self.integrate::<false>(step_x, step_y, h, &damping_fraction);
                self.lambda.fill(ZERO);
                for _ in 0..settings.iterations {
                    if direct {
                        let Self { x, y, inverse_mass, rest, lambda, direct_solve, .. } = self;
                        direct_solve.solve(x, y, inverse_mass, rest, lambda, &alpha_tilde);
                    } else {
                        self.project_links(&alpha_tilde);
                    }
                }
            }
            if self.any_max_distance {
                self.clamp_node_distance();
            }
            if self.any_clamped_between_anchors {
                self.clamp_between_anchors();
            }
            if self.any_max_speed {
                self.clamp_node_speed(&max_step);
            }
        }
    }

    fn move_pinned_nodes(&mut self, t: f64, anchor_at: &impl Fn(usize, f64) -> DVec2) {
        let last = self.nodes - 1;
        for lane in 0..self.lanes_used {
            for (node, anchor) in [(0, self.root_anchor[lane]), (last, self.tip_anchor[lane])] {
                if let Some(slot) = anchor {
                    let target = anchor_at(slot, t);
                    self.previous_x[node][lane] = self.x[node][lane];
                    self.previous_y[node][lane] = self.y[node][lane];
                    self.x[node][lane] = target.x;
                    self.y[node][lane] = target.y;
                }
            }
        }
    }

    /// Position Verlet for the free nodes: `x+ = x + v h + a h^2` with `v h = x - x-` (docs/techniques.md §7.3). The
    /// swing centre is the first node; the radial part of a node's velocity relative to it decays.
    /// With `SPRING`, the link forces join the acceleration (the explicit model).
    fn integrate<const SPRING: bool>(&mut self, step_x: f64, step_y: f64, h: f64, damping_fraction: &Lanes) {
        let mut force_x = Vec::new();
        let mut force_y = Vec::new();
        if SPRING {
            (force_x, force_y) = self.spring_accelerations(h);
        }
        let pivot = self.pivot();
        for node in 0..self.nodes {
            let (mut ax, mut ay) = ([step_x; LANES], [step_y; LANES]);
            if SPRING {
                for lane in 0..LANES {
                    ax[lane] += force_x[node][lane];
                    ay[lane] += force_y[node][lane];
                }
            }
            self.integrate_node(node, &ax, &ay, &pivot, damping_fraction);
        }
    }

    /// The swing centre of this substep (the first node) and its velocity, before integration.
    fn pivot(&self) -> Pivot {
        let mut pivot = Pivot { x: self.x[0], y: self.y[0], vx: ZERO, vy: ZERO, damp: self.any_radial_damping };
        for lane in 0..LANES {
            pivot.vx[lane] = self.x[0][lane] - self.previous_x[0][lane];
            pivot.vy[lane] = self.y[0][lane] - self.previous_y[0][lane];
        }
        pivot
    }

    /// Position Verlet of one node row; `ax`, `ay` are accelerations times `h^2`.
    #[inline(always)]
    fn integrate_node(&mut self, node: usize, ax: &Lanes, ay: &Lanes, pivot: &Pivot, damping_fraction: &Lanes) {
        integrate_row(
            &mut self.x[node],
            &mut self.y[node],
            &mut self.previous_x[node],
            &mut self.previous_y[node],
            &self.inverse_mass[node],
            ax,
            ay,
            pivot,
            damping_fraction,
        );
    }

    /// One substep of the shipped path (XPBD, one Gauss-Seidel iteration) as a single sweep root
    /// to tip: node `i + 1` is integrated just before link `i` is projected, and each node is
    /// clamped (distance, then speed) as soon as nothing later in the sweep changes what its
    /// clamp reads. Every node sees the same operations in the same order as in the separate
    /// passes (integrate, project, clamp distance, clamp speed), so the result is bit-identical
    /// to them, but each row is revisited while it is still in L1.
    fn substep_fused(&mut self, step_x: f64, step_y: f64, damping_fraction: &Lanes, max_step: &Lanes) {
        let pivot = self.pivot();
        let (ax, ay) = ([step_x; LANES], [step_y; LANES]);
        let (distance, speed) = (self.any_max_distance, self.any_max_speed);
        self.integrate_node(0, &ax, &ay, &pivot, damping_fraction);
        let last = self.nodes - 1;
        for link in 0..last {
            self.integrate_node(link + 1, &ax, &ay, &pivot, damping_fraction);
            self.project_link_once(link);
            if link >= 1 {
                // Node `link` is final: clamp it against its (clamped) predecessor, then the
                // predecessor's speed, which that clamp read.
                if distance {
                    self.clamp_distance_node(link);
                }
                if speed {
                    self.clamp_speed_node(link - 1, max_step);
                }
            }
        }
        if distance {
            self.clamp_distance_node(last);
        }
        if speed {
            self.clamp_speed_node(last - 1, max_step);
            self.clamp_speed_node(last, max_step);
        }
    }

    /// [`Self::project_links`] for one link with `lambda = 0` (the first and only iteration).
    #[inline(always)]
    fn project_link_once(&mut self, link: usize) {
        let (head, tail) = self.x.split_at_mut(link + 1);
        let (xa, xb) = (&mut head[link], &mut tail[0]);
        let (head, tail) = self.y.split_at_mut(link + 1);
        let (ya, yb) = (&mut head[link], &mut tail[0]);
        let (wa, wb) = (&self.inverse_mass[link], &self.inverse_mass[link + 1]);
        project_row(xa, ya, xb, yb, wa, wb, &self.rest[link], &self.inverse_denominator[link]);
    }

    /// Spring accelerations times `h^2` per node: `w k (|d| - L) n`, with `k = 1 / compliance`.
    fn spring_accelerations(&self, h: f64) -> (Vec<Lanes>, Vec<Lanes>) {
        let mut ax = vec![ZERO; self.nodes];
        let mut ay = vec![ZERO; self.nodes];
        for link in 0..self.nodes - 1 {
            for lane in 0..LANES {
                let dx = self.x[link + 1][lane] - self.x[link][lane];
                let dy = self.y[link + 1][lane] - self.y[link][lane];
                let length = (dx * dx + dy * dy).sqrt();
                let compliance = self.compliance[lane];
                if length <= DEGENERATE_LENGTH || compliance <= 0.0 {
                    continue;
                }
                let scale = (length - self.rest[link][lane]) / (compliance * length) * h * h;
                ax[link][lane] += self.inverse_mass[link][lane] * scale * dx;
                ay[link][lane] += self.inverse_mass[link][lane] * scale * dy;
                ax[link + 1][lane] -= self.inverse_mass[link + 1][lane] * scale * dx;
                ay[link + 1][lane] -= self.inverse_mass[link + 1][lane] * scale * dy;
            }
        }
        (ax, ay)
    }

    /// One Gauss-Seidel sweep of XPBD distance constraints, root to tip:
    /// `dl = (-C - alpha~ lambda) / (w_a + w_b + alpha~)`, `x_a -= w_a dl n`, `x_b += w_b dl n`.
    fn project_links(&mut self, alpha_tilde: &Lanes) {
        for link in 0..self.nodes - 1 {
            let (head, tail) = self.x.split_at_mut(link + 1);
            let (xa, xb) = (&mut head[link], &mut tail[0]);
            let (head, tail) = self.y.split_at_mut(link + 1);
            let (ya, yb) = (&mut head[link], &mut tail[0]);
            let wa = &self.inverse_mass[link];
            let wb = &self.inverse_mass[link + 1];
            let rest = &self.rest[link];
            let lambda = &mut self.lambda[link];
            let inverse_denominator = &self.inverse_denominator[link];
            for lane in 0..LANES {
                let dx = xb[lane] - xa[lane];
                let dy = yb[lane] - ya[lane];
                let length = (dx * dx + dy * dy).sqrt();
                // A coincident pair has no direction: skip it this substep (its neighbours recover it).
                let inverse_length = if length > DEGENERATE_LENGTH { 1.0 / length } else { 0.0 };
                let violation = length - rest[lane];
                let delta = (-violation - alpha_tilde[lane] * lambda[lane]) * inverse_denominator[lane];
                let delta = if length > DEGENERATE_LENGTH { delta } else { 0.0 };
                lambda[lane] += delta;
                let nx = dx * inverse_length * delta;
                let ny = dy * inverse_length * delta;
                xa[lane] -= wa[lane] * nx;
                ya[lane] -= wa[lane] * ny;
                xb[lane] += wb[lane] * nx;
                yb[lane] += wb[lane] * ny;
            }
        }
    }

    /// Maximum node distance (docs/techniques.md §7.4, FTL-like, Müller, Kim, Chentanez 2012): sweep root to tip and
    /// pull each free node back to `max_stretch * L` from its predecessor, shifting its previous
    /// position by the same vector so the clamp injects no velocity. Shifting alone would keep the
    /// node's outward velocity, which then grows substep after substep (measured: 15-20 m/s hidden
    /// in a chain hanging at rest); so a clamped node also loses the outward part of its velocity
    /// relative to its predecessor, as a taut inextensible thread would.
    fn clamp_node_distance(&mut self) {
        for node in 1..self.nodes {
            self.clamp_distance_node(node);
        }
    }

    /// The maximum node distance of node `node` against node `node - 1`.
    #[inline(always)]
    fn clamp_distance_node(&mut self, node: usize) {
        let (head, tail) = self.x.split_at_mut(node);
        let (xa, xb) = (&head[node - 1], &mut tail[0]);
        let (head, tail) = self.y.split_at_mut(node);
        let (ya, yb) = (&head[node - 1], &mut tail[0]);
        let (head, tail) = self.previous_x.split_at_mut(node);
        let (pxa, pxb) = (&head[node - 1], &mut tail[0]);
        let (head, tail) = self.previous_y.split_at_mut(node);
        let (pya, pyb) = (&head[node - 1], &mut tail[0]);
        let (w, max_distance) = (&self.inverse_mass[node], &self.max_distance[node - 1]);
        clamp_distance_row(xb, yb, pxb, pyb, xa, ya, pxa, pya, w, max_distance);
    }

    /// The maximum node distance of a thread held at both ends. The root-to-tip sweep never moves
    /// the pinned tip, so the link into it was left as long as the solver made it (measured: 277
    /// times its rest length at one substep). Here, in every such lane with a link too long, each
    /// free node root to tip goes to the nearest point that is within its link's maximum of its
    /// (already placed) predecessor and within the maximum length of the rest of the chain of the
    /// tip: both discs always meet while the anchors are no farther apart than the chain's maximum
    /// length, so afterwards every link holds, the last one included. Anchors farther apart than
    /// that cannot be held by any clamp: the nodes are put on the line towards the tip and the
    /// last link takes the excess. The previous positions move with the nodes (no velocity
    /// injected). Scalar: it acts only on lanes the sweep could not fix.
    #[cold]
    #[inline(never)]
    fn clamp_between_anchors(&mut self) {
        let last = self.nodes - 1;
        for lane in 0..self.lanes_used {
            if self.tip_anchor[lane].is_none() || !self.max_distance[0][lane].is_finite() {
                continue;
            }
            let over = (0..last).any(|link| self.link_length(link, lane) > self.max_distance[link][lane]);
            if !over {
                continue;
            }
            let tip = self.position(last, lane);
            let mut remaining: f64 = (0..last).map(|link| self.max_distance[link][lane]).sum();
            for node in 1..last {
                let reach = self.max_distance[node - 1][lane];
                remaining -= reach;
                if self.inverse_mass[node][lane] == 0.0 {
                    continue;
                }
                let here = self.position(node, lane);
                let placed = nearest_in_both_discs(here, self.position(node - 1, lane), reach, tip, remaining);
                let shift = placed - here;
                self.x[node][lane] = placed.x;
                self.y[node][lane] = placed.y;
                self.previous_x[node][lane] += shift.x;
                self.previous_y[node][lane] += shift.y;
            }
        }
    }

    /// Maximum node speed (docs/techniques.md §7.4): `|x - x-| <= v_max h`, by moving the previous position.
    fn clamp_node_speed(&mut self, max_step: &Lanes) {
        for node in 0..self.nodes {
            self.clamp_speed_node(node, max_step);
        }
    }

    #[inline(always)]
    fn clamp_speed_node(&mut self, node: usize, max_step: &Lanes) {
        let (x, y) = (&self.x[node], &self.y[node]);
        let (px, py) = (&mut self.previous_x[node], &mut self.previous_y[node]);
        clamp_speed_row(x, y, px, py, &self.inverse_mass[node], max_step);
    }
}

/// The point nearest `p` within `ra` of `a` and within `rb` of `b`; when the discs do not meet,
/// the point `ra` from `a` towards `b`.
fn nearest_in_both_discs(p: DVec2, a: DVec2, ra: f64, b: DVec2, rb: f64) -> DVec2 {
    let inside = |q: DVec2, c: DVec2, r: f64| q.distance(c) <= r * (1.0 + 1e-12);
    let onto = |q: DVec2, c: DVec2, r: f64| {
        let d = q - c;
        let length = d.length();
        if length <= r || length <= DEGENERATE_LENGTH { q } else { c + d * (r / length) }
    };
    if inside(p, a, ra) && inside(p, b, rb) {
        return p;
    }
    let on_a = onto(p, a, ra);
    if inside(on_a, b, rb) {
        return on_a;
    }
    let on_b = onto(p, b, rb);
    if inside(on_b, a, ra) {
        return on_b;
    }
    let between = b - a;
    let d = between.length();
    if d > ra + rb || d <= DEGENERATE_LENGTH {
        return a + between.normalize_or_zero() * ra;
    }
    // The two points where the circles cross; the nearer one to `p`.
    let along = (ra * ra - rb * rb + d * d) / (2.0 * d);
    let half_chord = (ra * ra - along * along).max(0.0).sqrt();
    let unit = between / d;
    let middle = a + unit * along;
    let (first, second) = (middle + unit.perp() * half_chord, middle - unit.perp() * half_chord);
    if first.distance_squared(p) <= second.distance_squared(p) { first } else { second }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::check::cases::silk as cases;
    use crate::sim::silk::{SilkSystem, spring_omega_h};

    #[test]
    fn the_spring_form_runs_inside_its_stability_limit_and_matches_xpbd() {
        // k = 100 N/m on 1 kg nodes is well inside the limit at 16 substeps.
        let mut chain = cases::laid_out(&cases::canonical_chain(4), DVec2::X);
        chain.masses = vec![1.0; 5];
        chain.compliance = 0.01;
        chain.max_stretch = f64::INFINITY;
        let spring = SolverSettings { model: LinkModel::Spring, substeps: 64, ..SolverSettings::DEFAULT };
        assert!(spring_omega_h(&chain, spring.substep_dt()) < 2.0);
        let xpbd = SolverSettings { model: LinkModel::Xpbd, substeps: 64, ..SolverSettings::DEFAULT };
        let mut a = SilkSystem::new(spring, std::slice::from_ref(&chain), &[DVec2::ZERO]).expect("valid test chain");
        let mut b = SilkSystem::new(xpbd, std::slice::from_ref(&chain), &[DVec2::ZERO]).expect("valid test chain");
        let frame = SilkFrame { gravity: cases::GRAVITY, wind: DVec2::ZERO, anchors: &[DVec2::ZERO] };
        for _ in 0..30 {
            a.step(&frame);
            b.step(&frame);
        }
        let gap = a.positions(0).iter().zip(b.positions(0)).map(|(p, q)| p.distance(q)).fold(0.0, f64::max);
        assert!(a.is_finite() && gap < 0.05, "spring and XPBD differ by {gap} m");
    }

    #[test]
    fn the_fused_sweep_equals_the_separate_passes_bit_for_bit() {
        // Chains of several lengths (partly filled blocks), with and without every trick, pinned
        // at one or both ends, under a swaying anchor, gusty wind and the clamps acting.
        let mut chains = Vec::new();
        for index in 0..40usize {
            let links = 3 + index % 7;
            let from = DVec2::new(index as f64, 0.0);
            let mut chain = ChainSpec::straight(from, from + DVec2::new(0.8, 0.3), links, 0.02, Some(index));
            chain.radial_damping = if index % 3 == 0 { 0.0 } else { 4.0 };
            chain.max_stretch = if index % 4 == 0 { f64::INFINITY } else { 1.02 };
            chain.max_speed = if index % 5 == 0 { f64::INFINITY } else { 3.0 };
            chain.compliance = if index % 2 == 0 { 0.0 } else { 1e-3 };
            if index % 6 == 0 {
                chain.tip = Some(40 + index);
            }
            chains.push(chain);
        }
        let mut anchors: Vec<DVec2> = (0..40).map(|index| DVec2::new(index as f64, 0.0)).collect();
        anchors.extend(chains.iter().map(|chain| *chain.positions.last().expect("nodes")));
        let settings = SolverSettings { substeps: 8, solver: LinkSolver::GaussSeidel, ..SolverSettings::DEFAULT };
        let mut fused = SilkSystem::new(settings, &chains, &anchors).expect("valid test chains");
        let mut separate = fused.clone();
        for frame_index in 0..240 {
            let t = f64::from(frame_index) / 60.0;
            let moved: Vec<DVec2> =
                anchors.iter().map(|anchor| *anchor + DVec2::new((t * 7.0).sin() * 0.3, 0.0)).collect();
            let frame =
                SilkFrame { gravity: cases::GRAVITY, wind: DVec2::new(20.0 * (t * 3.0).sin(), 0.0), anchors: &moved };
            fused.step(&frame);
            separate.step_unfused(&frame);
        }
        let hash = |system: &SilkSystem| {
            let mut hasher = std::collections::hash_map::DefaultHasher::new();
            system.hash_state(&mut hasher);
            std::hash::Hasher::finish(&hasher)
        };
        assert!(fused.is_finite());
        assert_eq!(hash(&fused), hash(&separate));
        assert!((0..40).any(|chain| fused.max_free_speed(chain) > 1.0), "the test must move the chains");
    }
}
