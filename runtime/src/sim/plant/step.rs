//! A plant, its model and its state, and its fixed step: growth, loads, the implicit update of
//! every joint's rate and angle, and the pose.

use std::sync::Arc;

use glam::Vec2;

use super::contact::Ground;
use super::direction::direction_of;
use super::loads::{Loads, RestPose};
use super::model::{LOCK_FRACTION, PlantModel};
use super::pose::pose;
use super::state::{Growth, Joint, PlantState, reach_of};
use super::topology::Topology;
use crate::sim::terrain::Terrain;
use crate::sim::{Environment, StateHasher, growth};

/// Largest turn (rad) a joint makes in one backward-Euler step before the step is split into
/// substeps for it. The step is linearised about the pose at its start (the load's torque as the
/// joint turns); past a fraction of a radian that linearisation no longer describes the load, and a
/// limp or light joint under a gale or a heavy load turned by tens of radians in one step.
pub const SUBSTEP_TURN: f32 = 0.25;

/// Most any segment turns in one step, relative to its parent and absolutely (see
/// `limit_turn`): 60 rad/s at 60 Hz.
pub const MAX_TURN_PER_STEP: f32 = 1.0;

/// Most substeps one joint takes in one step.
pub const MAX_JOINT_SUBSTEPS: u32 = 256;

/// One joint's implicit step, with the load gathered at the start pose: a rigid subtree under a
/// fixed force, whose torque about the joint rotates exactly with the turn `d`:
/// `tau(d) = tau0 cos d - A sin d`, `A(d) = A cos d + tau0 sin d` (`A = sum r . F`).
#[derive(Debug, Clone, Copy)]
struct Substeps {
    inertia: f32,
    stiffness: f32,
    /// Damping and drag, both implicit.
    damping: f32,
    /// The load's torque at the start pose without the drag of the joint's own rate.
    torque: f32,
    along: f32,
}

impl Substeps {
    /// Backward Euler in substeps of at most about [`SUBSTEP_TURN`] each, each linearised about
    /// its own start: returns the turn over the whole step and the rate at its end. `predicted`
    /// is the turn of the single linearised step, which sets the number of substeps.
    #[cold]
    #[inline(never)]
    fn substepped(&self, h: f32, deflection: f32, omega: f32, predicted: f32) -> (f32, f32) {
        let count = ((predicted / SUBSTEP_TURN).ceil() as u32).clamp(2, MAX_JOINT_SUBSTEPS);
        let hs = h / count as f32;
        let (mut turn, mut rate) = (0.0f32, omega);
        for _ in 0..count {
            let Vec2 { x: cos, y: sin } = direction_of(turn);
            let torque = self.torque * cos - self.along * sin;
            let restoring = (self.along * cos + self.torque * sin).max(0.0);
            rate = (self.inertia * rate + hs * (torque - self.stiffness * (deflection + turn)))
                / (self.inertia + hs * self.damping + hs * hs * (self.stiffness + restoring));
            turn += hs * rate;
        }
        (turn, rate)
    }
}

/// How the spring-damper part is integrated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Integrator {
    BackwardEuler,
    /// Symplectic Euler, only reachable through [`SymplecticStepper`](super::SymplecticStepper),
    /// which checks its limit.
    Symplectic,
}

/// A plant: its model and its state.
#[derive(Debug, Clone, PartialEq)]
pub struct Plant {
    pub model: Arc<PlantModel>,
    /// Read through [`Plant::state`]: the step keeps copies of it in `joints`, so it is written only
    /// here.
    state: PlantState,
    /// Each segment's constants, rest-pose inertia, load and scratch (see [`Joint`]).
    pub(super) joints: Vec<Joint>,
    /// The rest pose at the current lengths; recomputed only while growing.
    rest: RestPose,
    growth: Growth,
    /// Every segment at its full length: growth can change nothing any more.
    grown: bool,
    topology: Topology,
    reach: f32,
    loads: Loads,
    terrain_samples: u32,
}

impl Plant {
    /// A plant at rest in its rest pose at time `time`: segments already past their growth start
    /// have the length the growth curve gives them then.
    pub fn new(model: Arc<PlantModel>, time: f64) -> Self {
        let n = model.segments.len();
        let length = model
            .segments
            .iter()
            .map(|s| {
                if s.growth_start == f64::NEG_INFINITY {
                    f64::from(s.length)
                } else {
                    growth::length_at(f64::from(s.length), s.growth_start, s.growth_tau, time)
                }
            })
            .collect();
        let state = PlantState {
            angle: model.segments.iter().map(|s| s.rest_angle).collect(),
            omega: vec![0.0; n],
            length,
            base: vec![Vec2::ZERO; n],
            direction: vec![Vec2::X; n],
            absolute: vec![0.0; n],
            spin: vec![0.0; n],
            base_velocity: vec![Vec2::ZERO; n],
        };
        let topology = Topology::of(&model);
        let loads = Loads::new(topology.chains.len());
        let growth = Growth::of(&model);
        let mut plant = Self {
            joints: Joint::of(&model, &state.length),
            grown: fully_grown(&state.length, &growth.full_length),
            state,
            rest: RestPose::new(&model),
            growth,
            topology,
            reach: reach_of(&model),
            loads,
            terrain_samples: 0,
            model,
        };
        plant.refresh_inertia();
        plant.update_pose();
        plant
    }

    /// Sets each joint's relative angle and rate (`set(i, angle, rate)`), then the pose that
    /// follows from them: the way to start a plant off its rest pose.
    pub fn set_motion(&mut self, mut set: impl FnMut(usize, &mut f32, &mut f32)) {
        for (i, (angle, omega)) in self.state.angle.iter_mut().zip(&mut self.state.omega).enumerate() {
            set(i, angle, omega);
        }
        self.update_pose();
    }

    /// Recomputes absolute angles, directions, bases and their velocities from the relative
    /// angles, rates and lengths.
    fn update_pose(&mut self) {
        let (model, topology) = (&*self.model, &self.topology);
        self.terrain_samples = pose(model, topology, &mut self.joints, &mut self.state, None, |_, _, _, _| {});
    }

    /// End of segment `i`, relative to the root.
    pub fn end(&self, i: usize) -> Vec2 {
        self.state.base[i] + self.state.direction[i] * self.state.length[i] as f32
    }

    /// World position of the base of segment `i`.
    pub fn world_base(&self, i: usize) -> Vec2 {
        self.model.root + self.state.base[i]
    }

    /// World position of the end of segment `i`.
    pub fn world_end(&self, i: usize) -> Vec2 {
        self.model.root + self.end(i)
    }

    /// One step of `h` seconds starting at scene time `time` (backward Euler; cannot fail).
    pub fn step(&mut self, h: f32, time: f64, environment: &Environment, terrain: Option<&Terrain>) {
        self.step_with(Integrator::BackwardEuler, h, time, environment, terrain);
    }

    pub(super) fn step_with(
        &mut self,
        integrator: Integrator,
        h: f32,
        time: f64,
        environment: &Environment,
        terrain: Option<&Terrain>,
    ) {
        let ground = terrain.map(|terrain| Ground::new(terrain, self.model.root, self.reach));
        self.step_on(integrator, h, time, environment, ground);
    }

    pub(super) fn step_on(
        &mut self,
        integrator: Integrator,
        h: f32,
        time: f64,
        environment: &Environment,
        ground: Option<Ground>,
    ) {
        if !self.grown {
            self.grow(time, f64::from(h));
        }
        self.gather_loads(time, environment);
        let drag_rate = environment.wind.as_ref().map_or(0.0, |wind| wind.drag);
        // Each joint's new rate and angle, its turn limit, then its pose, in one pass root to tip.
        let (model, topology) = (&*self.model, &self.topology);
        self.terrain_samples = match integrator {
            Integrator::BackwardEuler => {
                pose(model, topology, &mut self.joints, &mut self.state, ground, |joint, parent_turn, angle, omega| {
                    let start = *angle;
                    backward_euler(joint, h, drag_rate, angle, omega);
                    limit_turn(joint, h, start, parent_turn, angle, omega);
                })
            }
            Integrator::Symplectic => {
                pose(model, topology, &mut self.joints, &mut self.state, ground, |joint, _, angle, omega| {
                    symplectic_euler(joint, h, angle, omega);
                })
            }
        };
    }

    /// Every segment's length, angle, rate and pose after the last step.
    pub fn state(&self) -> &PlantState {
        &self.state
    }

    /// How many joints the last step sampled the terrain at; the slope bound ruled out the others.
    pub fn terrain_samples(&self) -> u32 {
        self.terrain_samples
    }

    /// Lengths change only here, and only while below their full length: once none is, this would
    /// change nothing, and the step skips it.
    fn grow(&mut self, time: f64, h: f64) {
        let g = &self.growth;
        let mut changed = false;
        let lengths = self.state.length.iter_mut().zip(&mut self.joints).zip(&g.full_length).zip(&g.start).zip(&g.tau);
        for ((((length, joint), &target), &start), &tau) in lengths {
            if *length < target {
                let next = growth::advance(*length, target, start, tau, time, h);
                changed |= next != *length;
                *length = next;
                joint.length = next as f32;
            }
        }
        self.grown = fully_grown(&self.state.length, &g.full_length);
        if changed {
            self.refresh_inertia();
        }
    }

    /// The inertia joint `i` currently moves (see the module documentation).
    pub fn inertia(&self, i: usize) -> f32 {
        self.joints[i].inertia
    }

    /// [`rest_inertia`](super::rest_inertia) at the current lengths, chain by chain into the
    /// joints' records.
    fn refresh_inertia(&mut self) {
        let totals = &mut self.loads.chain_totals;
        self.rest.refresh(&self.model, &self.topology, &mut self.joints, totals);
    }

    /// The load on every joint from the pose at the start of the step.
    pub(super) fn gather_loads(&mut self, time: f64, environment: &Environment) {
        self.loads.gather(&self.model, &self.topology, &mut self.joints, time, environment);
    }

    /// Model energy: sum of 1/2 I theta'^2 + 1/2 k (theta - theta_rest)^2 over the segments that
    /// are free to move. With no load it is the Lyapunov function of the scheme: backward Euler
    /// never lets it grow.
    pub fn energy(&self) -> f64 {
        let mut energy = 0.0;
        for (i, segment) in self.model.segments.iter().enumerate() {
            let length = self.state.length[i] as f32;
            if length <= LOCK_FRACTION * segment.length || length == 0.0 {
                continue;
            }
            let omega = f64::from(self.state.omega[i]);
            let deflection = f64::from(self.state.angle[i] - segment.rest_angle);
            energy += 0.5 * f64::from(self.joints[i].inertia) * omega * omega
                + 0.5 * f64::from(segment.stiffness) * deflection * deflection;
        }
        energy
    }

    /// Folds the state into `hasher` (angles, rates and lengths determine everything else).
    pub fn hash_state(&self, hasher: &mut StateHasher) {
        hasher.write_f32s(&self.state.angle);
        hasher.write_f32s(&self.state.omega);
        hasher.write_f64s(&self.state.length);
    }

    /// True when every number of the state is finite.
    pub fn is_finite(&self) -> bool {
        let state = &self.state;
        state.angle.iter().chain(&state.omega).chain(&state.absolute).chain(&state.spin).all(|v| v.is_finite())
            && state.length.iter().all(|v| v.is_finite())
            && state.base.iter().chain(&state.direction).chain(&state.base_velocity).all(|v| v.is_finite())
    }
}

/// True when no length is below its full length (a NaN one is not: growth leaves it alone).
fn fully_grown(lengths: &[f64], full_lengths: &[f64]) -> bool {
    !lengths.iter().zip(full_lengths).any(|(length, full)| length < full)
}

/// A joint's new rate and angle by backward Euler, independently of the others: it needs only its
/// own state and the load gathered from the pose at the start of the step.
#[inline(always)]
fn backward_euler(joint: &Joint, h: f32, drag_rate: f32, angle: &mut f32, omega: &mut f32) {
    let length = joint.length;
    let locked = length <= joint.lock_length || length == 0.0;
    let deflection = *angle - joint.rest_angle;
    // omega+ = (I omega + h (tau + C omega - k (theta - theta0)))
    //        / (I + h (c + C) + h^2 (k + K)),
    // backward Euler with the restoring load K and the drag C folded in.
    let restoring = joint.along.max(0.0);
    let drag = drag_rate * joint.second_moment;
    let next = (joint.inertia * *omega + h * (joint.torque + drag * *omega - joint.stiffness * deflection))
        / (joint.inertia + h * (joint.damping + drag) + h * h * (joint.stiffness + restoring));
    if (h * next).abs() <= SUBSTEP_TURN || locked {
        // A locked segment holds its rest angle; what `next` computed for it is discarded.
        (*omega, *angle) = if locked { (0.0, joint.rest_angle) } else { (next, *angle + h * next) };
    } else {
        let substeps = Substeps {
            inertia: joint.inertia,
            stiffness: joint.stiffness,
            damping: joint.damping + drag,
            torque: joint.torque + drag * *omega,
            along: joint.along,
        };
        // The substeps' own turn, not h times the end rate.
        let (turn, rate) = substeps.substepped(h, deflection, *omega, (h * next).abs());
        (*omega, *angle) = (rate, *angle + turn);
    }
}

/// The explicit step of [`Integrator::Symplectic`].
#[inline(always)]
fn symplectic_euler(joint: &Joint, h: f32, angle: &mut f32, omega: &mut f32) {
    let length = joint.length;
    let locked = length <= joint.lock_length || length == 0.0;
    let deflection = *angle - joint.rest_angle;
    let next = *omega + h * (joint.torque - joint.stiffness * deflection - joint.damping * *omega) / joint.inertia;
    (*omega, *angle) = if locked { (0.0, joint.rest_angle) } else { (next, *angle + h * next) };
}

/// Bounds what a segment turns in one step, relative to its parent and absolutely, to
/// [`MAX_TURN_PER_STEP`], root to tip (`parent_turn` is the parent's absolute turn of this step,
/// already limited): the plants' counterpart of silk's maximum node speed (docs/techniques.md §7.4).
/// A limp chain under a gale is an undamped multiple pendulum whose tip whips round: measured
/// without it, 4.7 rad of turn at a joint and 8 rad of absolute turn in one step, steps no picture
/// can show. A limited joint keeps the rate of the motion it made, so the limit only ever takes
/// energy out. Joints within it are left bit for bit.
#[inline(always)]
fn limit_turn(joint: &mut Joint, h: f32, start: f32, parent_turn: f32, angle: &mut f32, omega: &mut f32) {
    let turn = *angle - start;
    let mut turned = parent_turn + turn;
    if turn.abs() > MAX_TURN_PER_STEP || turned.abs() > MAX_TURN_PER_STEP {
        let limited = turn.clamp(-MAX_TURN_PER_STEP, MAX_TURN_PER_STEP);
        turned = (parent_turn + limited).clamp(-MAX_TURN_PER_STEP, MAX_TURN_PER_STEP);
        let turn = turned - parent_turn;
        (*angle, *omega) = (start + turn, turn / h);
    }
    joint.turned = turned;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::WindField;
    use crate::sim::plant::model::ChainSpec;
    use crate::sim::plant::testing::run;

    #[test]
    fn joint_distances_equal_segment_lengths() {
        let model =
            Arc::new(PlantModel::chain("c", Vec2::ZERO, -1.2, &ChainSpec { curl: 0.2, ..ChainSpec::default() }));
        let mut plant = Plant::new(model, 0.0);
        let environment = Environment::still(Vec2::new(0.0, 9.81));
        run(&mut plant, &environment, 1.0 / 60.0, 2.0, |plant| {
            for i in 1..plant.model.segments.len() {
                let joint = (plant.state.base[i] - plant.state.base[i - 1]).length();
                assert!((joint - plant.state.length[i - 1] as f32).abs() < 1e-5);
            }
        });
    }

    #[test]
    fn unforced_damped_energy_never_grows() {
        let spec = ChainSpec { count: 12, root_stiffness: 1e3, tip_stiffness: 1.0, ..ChainSpec::default() };
        let model = Arc::new(PlantModel::chain("c", Vec2::ZERO, 0.0, &spec));
        let mut plant = Plant::new(model, 0.0);
        for (i, omega) in plant.state.omega.iter_mut().enumerate() {
            *omega = if i % 2 == 0 { 3.0 } else { -2.0 };
        }
        let environment = Environment::still(Vec2::ZERO);
        let mut previous = plant.energy();
        assert!(previous > 0.0);
        run(&mut plant, &environment, 1.0 / 60.0, 10.0, |plant| {
            let energy = plant.energy();
            assert!(energy <= previous * (1.0 + 1e-6), "{previous} -> {energy}");
            previous = energy;
        });
        assert!(previous < 1e-3 * 3.0);
    }

    #[test]
    fn one_segment_settles_where_the_spring_balances_gravity() {
        // k (theta* - theta0) = (l/2) u(theta*) x m g, solved by Newton for the reference.
        let (k, m, l, g, rest) = (2.0f64, 0.5f64, 1.2f64, 9.81f64, -0.3f64);
        let mut expected = rest;
        for _ in 0..50 {
            let residual = k * (expected - rest) - 0.5 * l * m * g * expected.cos();
            let slope = k + 0.5 * l * m * g * expected.sin();
            expected -= residual / slope;
        }
        let spec = ChainSpec {
            count: 1,
            length: l as f32,
            mass: m as f32,
            root_stiffness: k as f32,
            tip_stiffness: k as f32,
            zeta: 0.7,
            ..ChainSpec::default()
        };
        let model = Arc::new(PlantModel::chain("one", Vec2::ZERO, rest as f32, &spec));
        let mut plant = Plant::new(model, 0.0);
        run(&mut plant, &Environment::still(Vec2::new(0.0, g as f32)), 1.0 / 60.0, 20.0, |_| {});
        let settled = f64::from(plant.state.angle[0]);
        assert!((settled - expected).abs() <= 1e-4, "settled {settled}, expected {expected}");
    }

    /// Largest turn of any joint in one step and largest jump of any absolute angle, over a run
    /// of `plant` in `environment`; false when anything went non-finite.
    fn worst_turns(plant: &mut Plant, environment: &Environment, seconds: f32) -> (f32, f32, bool) {
        let h = 1.0 / 60.0;
        let (mut turn, mut jump, mut finite) = (0f32, 0f32, true);
        let mut previous = plant.state.absolute.clone();
        let mut angles = plant.state.angle.clone();
        run(plant, environment, h, seconds, |plant| {
            for (before, now) in angles.iter_mut().zip(&plant.state.angle) {
                turn = turn.max((now - *before).abs());
                *before = *now;
            }
            for (before, now) in previous.iter_mut().zip(&plant.state.absolute) {
                jump = jump.max((now - *before).abs());
                *before = *now;
            }
            finite &= plant.is_finite();
        });
        (turn, jump, finite)
    }

    #[test]
    fn no_segment_turns_more_than_a_radian_per_step_at_any_stiffness_mass_or_wind() {
        // Plants of different sizes and units (a 1 m chain, a 300-texel one, a branched one), their
        // stiffness scaled by 1e-6 to 1e6 and their mass by 1e-6 to 1e6, under gravity alone, a
        // gusty half-g wind and a 50 g gale. Before the substeps a limp or heavy plant in the gale
        // turned a joint by hundreds of radians in one step.
        let texel = ChainSpec::texel_sized();
        let models = [
            (PlantModel::chain("metre", Vec2::ZERO, -1.3, &ChainSpec { count: 12, ..ChainSpec::default() }), 9.81),
            (PlantModel::chain("texels", Vec2::ZERO, -1.5, &texel), 98.1),
            (crate::sim::plant::testing::branched_model(), 9.81),
        ];
        let mut worst = (0f32, 0f32);
        for (model, g) in models {
            for stiffness_scale in [1e-6f32, 1e-3, 1.0, 1e3, 1e6] {
                for mass_scale in [1e-6f32, 1.0, 1e6] {
                    let mut scaled = model.clone();
                    for segment in &mut scaled.segments {
                        segment.stiffness *= stiffness_scale;
                        segment.mass *= mass_scale;
                    }
                    let scaled = Arc::new(scaled);
                    for wind in [0.0f32, 0.5, 50.0] {
                        let environment = Environment {
                            gravity: Vec2::new(0.0, g),
                            wind: (wind > 0.0).then(|| WindField {
                                velocity: Vec2::new(wind * g, 0.0),
                                gust: 0.6,
                                gust_period: 1.3,
                                drag: 1.0,
                            }),
                        };
                        let mut plant = Plant::new(scaled.clone(), 0.0);
                        let (turn, jump, finite) = worst_turns(&mut plant, &environment, 3.0);
                        let case = format!("{} x{stiffness_scale} stiffness x{mass_scale} mass, {wind} g", model.name);
                        assert!(finite, "{case}: not finite");
                        assert!(turn <= MAX_TURN_PER_STEP * 1.0001, "{case}: a joint turned {turn} rad in a step");
                        assert!(jump <= std::f32::consts::FRAC_PI_2, "{case}: an angle jumped {jump} rad in a step");
                        worst = (worst.0.max(turn), worst.1.max(jump));
                    }
                }
            }
        }
        // The sweep must reach the regime the substeps and the limit are for.
        assert!(worst.0 > SUBSTEP_TURN && worst.1 > 0.99 * MAX_TURN_PER_STEP, "{worst:?}");
    }

    #[test]
    fn zero_length_segments_are_locked_not_divided_by() {
        let mut model = PlantModel::chain("c", Vec2::ZERO, -1.5, &ChainSpec::default());
        model.segments[3].length = 0.0;
        for segment in &mut model.segments {
            segment.growth_start = 0.5;
        }
        let mut plant = Plant::new(Arc::new(model), 0.0);
        assert!(plant.state.length.iter().all(|&l| l == 0.0));
        run(&mut plant, &Environment::still(Vec2::new(0.0, 9.81)), 1.0 / 60.0, 3.0, |plant| {
            assert!(plant.is_finite());
            assert_eq!(plant.state.angle[3], plant.model.segments[3].rest_angle);
        });
    }
}
