//! Plants as chains of rigid segments with relative angles, after Anjyo, Usami and Kurihara, "A
//! Simple Method for Extracting the Natural Beauty of Hair", SIGGRAPH 1992 (digest §3.1-§3.5).
//!
//! Each segment i has a relative angle theta_i to its parent segment and obeys
//! `I theta'' = tau_ext - k (theta - theta_rest) - c theta'`. Segments are solved root to tip,
//! each with its parent already moved and held. `tau_ext` is the torque about the segment's base of
//! gravity and wind on the segment *and everything beyond it* (Anjyo's cantilever balance: each
//! element carries the load of the part of the chain beyond it), gathered tip to root in one pass.
//! `I` is the inertia of that same part about the joint, in the rest pose: `m l^2 / 3` for a lone
//! segment or a tip (a rod about its end), the whole branch's for the root. Pairing a joint's
//! subtree load with only its own rod's inertia makes the root answer the whole plant's weight
//! with the inertia of one segment: measured, a 10-segment chain then flips by a radian every
//! step. The rest-pose inertia is constant once a plant is grown, so each joint stays an
//! independent damped oscillator when unloaded and the scheme's energy can never grow.
//!
//! The spring-damper part is integrated by backward Euler, which is unconditionally stable; the
//! part of the load that pulls back towards equilibrium (a hanging branch) and the air drag are
//! linearised into the same implicit step, so nothing explicit is left that a stiff or light
//! segment could make diverge.
//!
//! Positions are kept relative to the plant's root so that f32 keeps its precision far from the
//! world origin.

use std::ops::Range;
use std::sync::Arc;

use glam::Vec2;

use super::terrain::Terrain;
use super::{Environment, StateHasher, growth};
use crate::format::plant::SegmentList;
use crate::format::scene::PlantInstance;
use crate::load::LoadedPlant;

/// Marks a segment that hangs from a fixed anchor rather than from a parent segment.
pub const NO_PARENT: u32 = u32::MAX;

/// A segment shorter than this fraction of its full length is locked at its rest angle: its
/// inertia m l^2 / 3 vanishes at l = 0, and a bud has no business swinging.
pub const LOCK_FRACTION: f32 = 1e-3;

/// Iterations of the terrain push-out per joint (each one a projection along the field normal).
pub const PUSH_OUT_ITERATIONS: usize = 4;

/// The immutable description of one segment, in world units.
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentModel {
    /// Index of the parent segment in the plant, or [`NO_PARENT`].
    pub parent: u32,
    /// Where the base sits along the parent, 0 at its base and 1 at its end.
    pub attach: f32,
    /// Anchor of a parentless segment, relative to the plant root.
    pub anchor: Vec2,
    /// Rest angle relative to the parent's direction (absolute for a parentless segment).
    pub rest_angle: f32,
    /// Full length.
    pub length: f32,
    pub mass: f32,
    pub stiffness: f32,
    pub damping: f32,
    /// Scene time at which growth starts, and its time constant.
    pub growth_start: f64,
    pub growth_tau: f64,
    /// Diameter at the base and at the end.
    pub thickness: [f32; 2],
    /// Texture u (normalised to the strip width) at the base and at the end.
    pub u: [f32; 2],
}

impl SegmentModel {
    /// m l^2 / 3: the segment's own inertia about its base at length `l`.
    pub fn rod_inertia(&self, length: f32) -> f32 {
        self.mass * length * length / 3.0
    }
}

/// A branch for skinning: a run of consecutive segments and where its strip lies in the texture.
#[derive(Debug, Clone, PartialEq)]
pub struct BranchModel {
    pub name: String,
    pub first_segment: u32,
    pub segment_count: u32,
    /// Normalised v of the branch's spine in the strip texture, and how much v changes per world
    /// unit across it (positive towards the branch's right). The strip holds the painted branch
    /// centred on the spine, one texel per part pixel.
    pub v_centre: f32,
    pub v_per_unit: f32,
    /// The part whose strip texture this branch samples.
    pub part: u32,
}

/// Everything about a plant that does not change while it moves. Segments are ordered so that a
/// parent always comes before its children; the segments of a branch are consecutive.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantModel {
    pub name: String,
    /// World position of the root.
    pub root: Vec2,
    pub segments: Vec<SegmentModel>,
    pub branches: Vec<BranchModel>,
}

impl PlantModel {
    /// Flattens a loaded plant assembly into one segment array, placed and scaled by `instance`, with
    /// each part's preset multiplying its segments' mass, stiffness and damping.
    pub fn from_loaded(plant: &LoadedPlant, instance: &PlantInstance) -> Self {
        let lists: Vec<&SegmentList> = plant.parts.iter().map(|part| &part.segments).collect();
        let scales: Vec<f32> = plant.plant.parts.iter().map(|part| part.scale * instance.scale).collect();
        // first[p][b] = flattened index of the first segment of branch b of part p.
        let mut first: Vec<Vec<u32>> = Vec::with_capacity(lists.len());
        let mut segments = Vec::new();
        let mut branches = Vec::new();
        let planted = f64::from(instance.planted_at);
        for (part_index, list) in lists.iter().enumerate() {
            let scale = scales[part_index];
            let preset = plant.plant.parts[part_index].preset;
            let attach = plant.plant.parts[part_index].attach.as_ref();
            let strip_width = list.strip.width.max(1) as f32;
            let strip_height = list.strip.height.max(1) as f32;
            let mut part_first = Vec::with_capacity(list.branches.len());
            let root_branch = &list.branches[0];
            for branch in &list.branches {
                let start = segments.len() as u32;
                part_first.push(start);
                for (k, segment) in branch.segments.iter().enumerate() {
                    let (parent, attach_at, anchor, rest_angle) = if k > 0 {
                        (start + k as u32 - 1, 1.0, Vec2::ZERO, segment.relative_angle)
                    } else if let (Some(parent), Some(parent_segment)) = (branch.parent, branch.parent_segment) {
                        let parent_branch = &list.branches[parent as usize];
                        let parent_model = &parent_branch.segments[parent_segment as usize];
                        let span = parent_model.s_range[1] - parent_model.s_range[0];
                        let at = if span > 0.0 {
                            ((branch.attach_s - parent_model.s_range[0]) / span).clamp(0.0, 1.0)
                        } else {
                            1.0
                        };
                        (part_first[parent as usize] + parent_segment, at, Vec2::ZERO, segment.relative_angle)
                    } else if let Some(attachment) = attach {
                        // A part's root branches hang from the parent part's segment; extra root
                        // branches keep their traced angle to the first one.
                        let parent = first[attachment.part as usize][attachment.branch as usize] + attachment.segment;
                        let offset = segment.angle - root_branch.segments[0].angle;
                        (parent, attachment.at, Vec2::ZERO, attachment.angle + offset)
                    } else {
                        // The plant's own root branches stand on fixed anchors, the first one at the
                        // plant origin.
                        let offset = (Vec2::from(segment.start) - Vec2::from(root_branch.segments[0].start)) * scale;
                        (NO_PARENT, 0.0, offset, segment.relative_angle)
                    };
                    segments.push(SegmentModel {
                        parent,
                        attach: attach_at,
                        anchor,
                        rest_angle,
                        length: segment.length * scale,
                        mass: segment.mass * preset.mass_scale,
                        stiffness: segment.stiffness * preset.stiffness_scale,
                        damping: segment.damping * preset.damping_scale,
                        growth_start: planted + f64::from(segment.growth_start),
                        growth_tau: f64::from(segment.growth_tau),
                        thickness: [segment.thickness_start * scale, segment.thickness_end * scale],
                        u: [segment.u_range[0] / strip_width, segment.u_range[1] / strip_width],
                    });
                }
                let [_, y, _, h] = branch.strip_rect;
                branches.push(BranchModel {
                    name: branch.name.clone(),
                    first_segment: start,
                    segment_count: branch.segments.len() as u32,
                    v_centre: (y as f32 + 0.5 * h as f32) / strip_height,
                    v_per_unit: 1.0 / (scale * strip_height),
                    part: part_index as u32,
                });
            }
            first.push(part_first);
        }
        Self { name: plant.plant.name.clone(), root: Vec2::from(instance.position), segments, branches }
    }

    /// A straight chain of `count` equal segments pointing along `angle` from `root`, with the
    /// stiffness stepping geometrically from `root_stiffness` to `tip_stiffness`, damping at ratio
    /// `zeta` of critical, fully grown from t = 0. The building block of the extreme cases, tests
    /// and benchmarks.
    pub fn chain(name: &str, root: Vec2, angle: f32, spec: &ChainSpec) -> Self {
        let count = spec.count.max(1);
        let segment_length = spec.length / count as f32;
        let mut segments = Vec::with_capacity(count);
        for i in 0..count {
            let t = if count > 1 { i as f32 / (count - 1) as f32 } else { 0.0 };
            let stiffness = spec.root_stiffness * (spec.tip_stiffness / spec.root_stiffness).powf(t);
            let mass = spec.mass / count as f32;
            // Damping against the inertia the joint moves: the rest of the chain about this joint.
            let beyond = (count - i) as f32;
            let inertia = mass * segment_length * segment_length * beyond * beyond * beyond / 3.0;
            segments.push(SegmentModel {
                parent: if i == 0 { NO_PARENT } else { i as u32 - 1 },
                attach: 1.0,
                anchor: Vec2::ZERO,
                rest_angle: if i == 0 { angle } else { spec.curl },
                length: segment_length,
                mass,
                stiffness,
                damping: 2.0 * spec.zeta * (stiffness * inertia).sqrt(),
                growth_start: f64::NEG_INFINITY,
                growth_tau: 1.0,
                thickness: [spec.thickness, spec.thickness],
                u: [i as f32 / count as f32, (i + 1) as f32 / count as f32],
            });
        }
        let branches = vec![BranchModel {
            name: name.to_string(),
            first_segment: 0,
            segment_count: count as u32,
            v_centre: 0.5,
            v_per_unit: 0.5 / spec.thickness.max(f32::MIN_POSITIVE),
            part: 0,
        }];
        Self { name: name.to_string(), root, segments, branches }
    }

    /// Largest sqrt(k / I) h over the segments at full length: an explicit or symplectic step
    /// diverges once it reaches 2.
    pub fn max_explicit_stability(&self, h: f32) -> f32 {
        let lengths: Vec<f64> = self.segments.iter().map(|s| f64::from(s.length)).collect();
        let inertia = rest_inertia(self, &self.rest_directions(), &lengths);
        self.segments
            .iter()
            .zip(&inertia)
            .filter(|(s, _)| s.length > 0.0)
            .map(|(s, &i)| (s.stiffness / i).sqrt() * h)
            .fold(0.0, f32::max)
    }

    /// Direction of every segment in the rest pose.
    pub fn rest_directions(&self) -> Vec<Vec2> {
        let mut absolute = vec![0.0f32; self.segments.len()];
        for (i, segment) in self.segments.iter().enumerate() {
            let parent = if segment.parent == NO_PARENT { 0.0 } else { absolute[segment.parent as usize] };
            absolute[i] = parent + segment.rest_angle;
        }
        absolute.into_iter().map(Vec2::from_angle).collect()
    }

    /// Number of segments from the root to each segment (1 for a root segment).
    pub fn depths(&self) -> Vec<u32> {
        let mut depths = vec![0u32; self.segments.len()];
        for (i, segment) in self.segments.iter().enumerate() {
            depths[i] = if segment.parent == NO_PARENT { 1 } else { depths[segment.parent as usize] + 1 };
        }
        depths
    }

    /// The time by which every segment is fully grown.
    pub fn growth_complete_at(&self) -> f64 {
        self.segments
            .iter()
            .map(|s| growth::completion_time(s.growth_start, s.growth_tau))
            .fold(f64::NEG_INFINITY, f64::max)
    }
}

/// Parameters of [`PlantModel::chain`].
#[derive(Debug, Clone, PartialEq)]
pub struct ChainSpec {
    pub count: usize,
    /// Total length and total mass.
    pub length: f32,
    pub mass: f32,
    pub root_stiffness: f32,
    pub tip_stiffness: f32,
    /// Damping ratio of each joint.
    pub zeta: f32,
    /// Rest angle of every joint after the first, radians (0 = straight).
    pub curl: f32,
    pub thickness: f32,
}

impl Default for ChainSpec {
    fn default() -> Self {
        Self {
            count: 10,
            length: 1.0,
            mass: 0.1,
            root_stiffness: 10.0,
            tip_stiffness: 0.01,
            zeta: 0.1,
            curl: 0.0,
            thickness: 0.02,
        }
    }
}

/// The moving state of a plant, one entry per segment.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantState {
    /// Relative angle theta, unwrapped (never reduced modulo 2 pi, so the spring never sees a jump).
    pub angle: Vec<f32>,
    /// theta', rad/s.
    pub omega: Vec<f32>,
    /// Current length (f64 so that growth is exact to far below f32 resolution).
    pub length: Vec<f64>,
    /// Base of each segment relative to the root, and its direction.
    pub base: Vec<Vec2>,
    pub direction: Vec<Vec2>,
    /// Absolute angle and absolute angular velocity.
    pub absolute: Vec<f32>,
    pub spin: Vec<f32>,
    /// Velocity of each base.
    pub base_velocity: Vec<Vec2>,
}

/// Inertia about each joint of the segment and everything beyond it, in the rest pose with the
/// given lengths: the same tip-to-root shift of moments as the loads, with each rod's own
/// m l^2 / 3.
pub fn rest_inertia(model: &PlantModel, rest_directions: &[Vec2], lengths: &[f64]) -> Vec<f32> {
    let n = model.segments.len();
    let mut base = vec![Vec2::ZERO; n];
    for (i, segment) in model.segments.iter().enumerate() {
        base[i] = if segment.parent == NO_PARENT {
            segment.anchor
        } else {
            let p = segment.parent as usize;
            base[p] + rest_directions[p] * (segment.attach * lengths[p] as f32)
        };
    }
    let mut mass: Vec<f32> = model.segments.iter().map(|s| s.mass).collect();
    let mut first: Vec<Vec2> = model
        .segments
        .iter()
        .enumerate()
        .map(|(i, s)| rest_directions[i] * (0.5 * s.mass * lengths[i] as f32))
        .collect();
    let mut second: Vec<f32> =
        model.segments.iter().enumerate().map(|(i, s)| s.rod_inertia(lengths[i] as f32)).collect();
    for i in (0..n).rev() {
        let parent = model.segments[i].parent;
        if parent == NO_PARENT {
            continue;
        }
        let p = parent as usize;
        let offset = base[i] - base[p];
        second[p] += second[i] + 2.0 * offset.dot(first[i]) + offset.length_squared() * mass[i];
        let moved = first[i] + offset * mass[i];
        first[p] += moved;
        mass[p] += mass[i];
    }
    second
}

/// The direction `(cos angle, sin angle)` to within one f32 rounding per component, from basic
/// arithmetic only: inlined in the hot loops (a libm call spills every live float register) and the
/// same on every machine. The angle is reduced by the nearest multiple of pi/2 in f64 (Cody and
/// Waite's two-part pi/2, exact for |angle| < 1.6e6), then the Taylor series of sin to r^9 and of
/// cos to r^10 are summed in f64 on |r| <= pi/4, where the first omitted terms are below 2e-9
/// (a thirtieth of an f32 rounding); beyond that range, and for non-finite angles, it falls back to
/// the f64 library.
#[inline]
pub fn direction_of(angle: f32) -> Vec2 {
    // pi/2 as a 33-bit head (so that k * head is exact for |k| < 2^20) and the rest.
    const HALF_PI_HEAD: f64 = 1.570_796_326_734_125_6;
    const HALF_PI_TAIL: f64 = 6.077_100_506_506_192e-11;
    // Adding and subtracting 1.5 * 2^52 rounds to the nearest integer.
    const ROUND: f64 = 6_755_399_441_055_744.0;
    let x = f64::from(angle);
    if x.abs() >= 1.6e6 || x.is_nan() {
        let (sin, cos) = x.sin_cos();
        return Vec2::new(cos as f32, sin as f32);
    }
    let shifted = x * std::f64::consts::FRAC_2_PI + ROUND;
    let k = shifted - ROUND;
    let r = (x - k * HALF_PI_HEAD) - k * HALF_PI_TAIL;
    let r2 = r * r;
    let sin = r + r * r2 * (-1.0 / 6.0 + r2 * (1.0 / 120.0 + r2 * (-1.0 / 5040.0 + r2 * (1.0 / 362_880.0))));
    let cos =
        1.0 + r2 * (-0.5 + r2 * (1.0 / 24.0 + r2 * (-1.0 / 720.0 + r2 * (1.0 / 40_320.0 + r2 * (-1.0 / 3_628_800.0)))));
    // Rotate (cos r, sin r) by k quarter turns: multiplying by 0 and 1 is exact, and takes no branch.
    const QUARTER_TURNS: [[f64; 2]; 4] = [[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]];
    // The low mantissa bits of `shifted` hold k in two's complement (1.5 * 2^52 is a multiple of 4).
    let [turn_cos, turn_sin] = QUARTER_TURNS[(shifted.to_bits() & 3) as usize];
    Vec2::new((turn_cos * cos - turn_sin * sin) as f32, (turn_sin * cos + turn_cos * sin) as f32)
}

/// The load on a segment and everything beyond it, about the segment's base.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct LoadSum {
    force: Vec2,
    /// Torque of the load, sum r x F.
    torque: f32,
    /// sum r . F: how fast the load torque changes as the subtree turns (positive pulls back).
    along: f32,
    mass: f32,
    /// sum m r and sum m |r|^2, for the drag's rotational damping (and, in the rest pose with each
    /// rod's own m l^2 / 3, the inertia).
    first_moment: Vec2,
    second_moment: f32,
}

impl LoadSum {
    /// Adds `other`, taken about a point `offset` from this sum's point, moving its moments here.
    /// Offsets are between neighbouring joints, so that no large coordinate enters a difference.
    #[inline]
    fn add_shifted(&mut self, other: &LoadSum, offset: Vec2) {
        self.force += other.force;
        self.torque += other.torque + offset.perp_dot(other.force);
        self.along += other.along + offset.dot(other.force);
        self.second_moment +=
            other.second_moment + 2.0 * offset.dot(other.first_moment) + offset.length_squared() * other.mass;
        self.first_moment += other.first_moment + offset * other.mass;
        self.mass += other.mass;
    }
}

/// What the implicit step needs of each joint's load, one array per quantity, and the total of each
/// chain for the chain it hangs from.
#[derive(Debug, Clone, Default, PartialEq)]
struct Loads {
    torque: Vec<f32>,
    along: Vec<f32>,
    second_moment: Vec<f32>,
    chain_totals: Vec<LoadSum>,
}

/// A maximal run of consecutive segments each hanging from the one before it: a branch, or the
/// part of one up to where another chain starts. The passes walk chains and carry the parent's
/// values from one segment to the next instead of looking them up.
#[derive(Debug, Clone, PartialEq)]
struct Chain {
    segments: Range<usize>,
    /// The segment the first one hangs from; `None` for one standing on its anchor.
    parent: Option<usize>,
    /// The chains that hang from this chain's segments, as a range of [`Topology::forks`].
    forks: Range<usize>,
}

/// A chain hanging from a segment of another.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Fork {
    segment: usize,
    chain: usize,
}

/// A plant's segments as chains. Parents come before children, so the chains in order are root to
/// tip and in reverse tip to root: a fork's chain starts after the segment it hangs from.
#[derive(Debug, Clone, PartialEq)]
struct Topology {
    chains: Vec<Chain>,
    /// Grouped by the chain holding their segment, each group in segment order.
    forks: Vec<Fork>,
}

impl Topology {
    fn of(model: &PlantModel) -> Self {
        let mut chains: Vec<Chain> = Vec::new();
        for (i, segment) in model.segments.iter().enumerate() {
            let parent = (segment.parent != NO_PARENT).then_some(segment.parent as usize);
            match chains.last_mut() {
                Some(chain) if parent.is_some() && parent == i.checked_sub(1) => chain.segments.end = i + 1,
                _ => chains.push(Chain { segments: i..i + 1, parent, forks: 0..0 }),
            }
        }
        let mut forks: Vec<(usize, Fork)> = Vec::new();
        for (k, chain) in chains.iter().enumerate() {
            if let Some(segment) = chain.parent {
                let holder = chains.partition_point(|c| c.segments.start <= segment).saturating_sub(1);
                forks.push((holder, Fork { segment, chain: k }));
            }
        }
        forks.sort_by_key(|&(holder, fork)| (holder, fork.segment, fork.chain));
        for (k, chain) in chains.iter_mut().enumerate() {
            let from = forks.partition_point(|&(holder, _)| holder < k);
            let to = forks.partition_point(|&(holder, _)| holder <= k);
            chain.forks = from..to;
        }
        Self { chains, forks: forks.into_iter().map(|(_, fork)| fork).collect() }
    }
}

/// Per-segment constants of the dynamics, copied out of the model's records once so that each pass
/// streams through only the arrays it needs (structure of arrays).
#[derive(Debug, Clone, PartialEq)]
struct Constants {
    rest_angle: Vec<f32>,
    stiffness: Vec<f32>,
    damping: Vec<f32>,
    mass: Vec<f32>,
    attach: Vec<f32>,
    /// At or below this length a segment is locked ([`LOCK_FRACTION`] of its full length).
    lock_length: Vec<f32>,
    full_length: Vec<f64>,
    growth_start: Vec<f64>,
    growth_tau: Vec<f64>,
}

impl Constants {
    fn of(model: &PlantModel) -> Self {
        let each = |f: fn(&SegmentModel) -> f32| model.segments.iter().map(f).collect();
        let each64 = |f: fn(&SegmentModel) -> f64| model.segments.iter().map(f).collect();
        Self {
            rest_angle: each(|s| s.rest_angle),
            stiffness: each(|s| s.stiffness),
            damping: each(|s| s.damping),
            mass: each(|s| s.mass),
            attach: each(|s| s.attach),
            lock_length: each(|s| LOCK_FRACTION * s.length),
            full_length: each64(|s| f64::from(s.length)),
            growth_start: each64(|s| s.growth_start),
            growth_tau: each64(|s| s.growth_tau),
        }
    }
}

/// How far any joint of the plant can be from its root: the largest anchor offset plus every
/// segment's full length and attachment offset along the way (lengths never exceed their full
/// length, growth never overshoots).
fn reach_of(model: &PlantModel) -> f32 {
    let mut reach_at_base = vec![0f32; model.segments.len()];
    let mut reach = 0f32;
    for (i, segment) in model.segments.iter().enumerate() {
        reach_at_base[i] = match segment.parent {
            NO_PARENT => segment.anchor.length(),
            p => reach_at_base[p as usize] + segment.attach.abs() * model.segments[p as usize].length,
        };
        reach = reach.max(reach_at_base[i] + segment.length);
    }
    reach
}

/// How the spring-damper part is integrated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Integrator {
    BackwardEuler,
    /// Symplectic Euler, only reachable through [`SymplecticStepper`], which checks its limit.
    Symplectic,
}

/// What a segment hangs from while the pose pass walks a chain: the parent segment's new pose, or
/// for a chain standing on its anchor, the anchor (no direction, no length, at rest).
#[derive(Debug, Clone, Copy)]
struct Frame {
    absolute: f32,
    spin: f32,
    base: Vec2,
    base_velocity: Vec2,
    direction: Vec2,
    length: f32,
    /// An upper bound on the terrain depth at the frame's end (infinite when unknown).
    end_depth: f32,
}

/// The terrain as the pose pass sees it: the field, and the Lipschitz bound that lets a joint skip
/// sampling when no point within its distance of the last sampled joint can be inside.
#[derive(Debug, Clone, Copy)]
struct Ground<'a> {
    terrain: &'a Terrain,
    /// Largest change of the sampled depth per world unit moved along the chain.
    slope: f32,
    /// A joint is sampled unless its bound is below `-margin`: room for the rounding of the
    /// samples, of the positions far from the origin and of the path lengths.
    margin: f32,
}

impl<'a> Ground<'a> {
    fn new(terrain: &'a Terrain, root: Vec2, reach: f32) -> Self {
        let field = &terrain.field;
        let slope = if terrain.contains_disc(root, reach) { field.slope_bound_inside() } else { field.slope_bound() };
        let scale = (root - terrain.origin).abs().max_element() + reach;
        Self { terrain, slope: slope * (1.0 + 1e-4), margin: 1e-3 * terrain.texel_size + slope * 1e-5 * scale }
    }
}

/// A plant: its model and its state.
#[derive(Debug, Clone, PartialEq)]
pub struct Plant {
    pub model: Arc<PlantModel>,
    pub state: PlantState,
    /// Rest-pose inertia of each joint at the current lengths; recomputed only while growing.
    inertia: Vec<f32>,
    rest_directions: Vec<Vec2>,
    constants: Constants,
    topology: Topology,
    reach: f32,
    loads: Loads,
    /// Scratch: the bound on the terrain depth at each segment's end from the last pose pass, and
    /// the rest-pose bases for the inertia.
    end_depths: Vec<f32>,
    rest_bases: Vec<Vec2>,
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
        let loads = Loads {
            torque: vec![0.0; n],
            along: vec![0.0; n],
            second_moment: vec![0.0; n],
            chain_totals: vec![LoadSum::default(); topology.chains.len()],
        };
        let mut plant = Self {
            state,
            inertia: vec![0.0; n],
            rest_directions: model.rest_directions(),
            constants: Constants::of(&model),
            topology,
            reach: reach_of(&model),
            loads,
            end_depths: vec![f32::INFINITY; n],
            rest_bases: vec![Vec2::ZERO; n],
            terrain_samples: 0,
            model,
        };
        plant.refresh_inertia();
        plant.update_pose();
        plant
    }

    /// Recomputes absolute angles, directions, bases and their velocities from the relative
    /// angles, rates and lengths.
    pub fn update_pose(&mut self) {
        self.pose(None);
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

    fn step_with(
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

    fn step_on(
        &mut self,
        integrator: Integrator,
        h: f32,
        time: f64,
        environment: &Environment,
        ground: Option<Ground>,
    ) {
        self.grow(time, f64::from(h));
        self.gather_loads(time, environment);
        let drag_rate = environment.wind.as_ref().map_or(0.0, |wind| wind.drag);
        self.update_rates(integrator, h, drag_rate);
        self.pose(ground);
    }

    /// How many joints the last step sampled the terrain at; the slope bound ruled out the others.
    pub fn terrain_samples(&self) -> u32 {
        self.terrain_samples
    }

    fn grow(&mut self, time: f64, h: f64) {
        let c = &self.constants;
        let mut changed = false;
        let lengths = self.state.length.iter_mut().zip(&c.full_length).zip(&c.growth_start).zip(&c.growth_tau);
        for (((length, &target), &start), &tau) in lengths {
            if *length < target {
                let next = growth::advance(*length, target, start, tau, time, h);
                changed |= next != *length;
                *length = next;
            }
        }
        if changed {
            self.refresh_inertia();
        }
    }

    /// The inertia each joint currently moves (see the module documentation).
    pub fn inertia(&self) -> &[f32] {
        &self.inertia
    }

    /// [`rest_inertia`] at the current lengths, chain by chain into the plant's own buffers.
    fn refresh_inertia(&mut self) {
        let (state, c) = (&self.state, &self.constants);
        for chain in &self.topology.chains {
            let start = chain.segments.start;
            let (mut base, mut direction, mut length) = match chain.parent {
                Some(p) => (self.rest_bases[p], self.rest_directions[p], state.length[p] as f32),
                None => (self.model.segments[start].anchor, Vec2::ZERO, 0.0),
            };
            for i in chain.segments.clone() {
                base += direction * (c.attach[i] * length);
                self.rest_bases[i] = base;
                (direction, length) = (self.rest_directions[i], state.length[i] as f32);
            }
        }
        let totals = &mut self.loads.chain_totals;
        for (k, chain) in self.topology.chains.iter().enumerate().rev() {
            let forks = &self.topology.forks[chain.forks.clone()];
            let mut pending = forks.len();
            let mut carry = LoadSum::default();
            let mut carry_base = self.rest_bases[chain.segments.end - 1];
            for i in chain.segments.clone().rev() {
                let (mass, length, base) = (c.mass[i], state.length[i] as f32, self.rest_bases[i]);
                let mut total = LoadSum {
                    mass,
                    first_moment: self.rest_directions[i] * (0.5 * mass * length),
                    second_moment: mass * length * length / 3.0,
                    ..LoadSum::default()
                };
                total.add_shifted(&carry, carry_base - base);
                while let Some(fork) = pending.checked_sub(1).map(|f| forks[f]).filter(|f| f.segment == i) {
                    let fork_base = self.rest_bases[self.topology.chains[fork.chain].segments.start];
                    total.add_shifted(&totals[fork.chain], fork_base - base);
                    pending -= 1;
                }
                self.inertia[i] = total.second_moment;
                (carry, carry_base) = (total, base);
            }
            totals[k] = carry;
        }
    }

    /// Tip to root, chain by chain: the load on each segment and everything beyond it, about the
    /// segment's base. Each segment adds its own load to what the next one carries back, moved
    /// from that one's base to its own; a chain's total joins its parent's where it forks off.
    fn gather_loads(&mut self, time: f64, environment: &Environment) {
        let model = &*self.model;
        let state = &self.state;
        let loads = &mut self.loads;
        let (wind, drag) = match &environment.wind {
            Some(wind) => (wind.velocity_at(time, model.root), wind.drag),
            None => (Vec2::ZERO, 0.0),
        };
        let gravity = environment.gravity;
        for (k, chain) in self.topology.chains.iter().enumerate().rev() {
            let range = chain.segments.clone();
            let base = &state.base[range.clone()];
            let m = base.len();
            let direction = &state.direction[range.clone()][..m];
            let length = &state.length[range.clone()][..m];
            let base_velocity = &state.base_velocity[range.clone()][..m];
            let spin = &state.spin[range.clone()][..m];
            let mass = &self.constants.mass[range.clone()][..m];
            let torque = &mut loads.torque[range.clone()][..m];
            let along = &mut loads.along[range.clone()][..m];
            let second_moment = &mut loads.second_moment[range.clone()][..m];
            let forks = &self.topology.forks[chain.forks.clone()];
            let mut pending = forks.len();
            let mut carry = LoadSum::default();
            let mut carry_base = base[m - 1];
            for j in (0..m).rev() {
                let half = direction[j] * (0.5 * length[j] as f32);
                let centre_velocity = base_velocity[j] + half.perp() * spin[j];
                let force = mass[j] * (gravity + drag * (wind - centre_velocity));
                let mut total = LoadSum {
                    force,
                    torque: half.perp_dot(force),
                    along: half.dot(force),
                    mass: mass[j],
                    first_moment: half * mass[j],
                    second_moment: mass[j] * half.length_squared(),
                };
                total.add_shifted(&carry, carry_base - base[j]);
                while let Some(fork) = pending.checked_sub(1).map(|f| forks[f]).filter(|f| f.segment == range.start + j)
                {
                    let fork_base = state.base[self.topology.chains[fork.chain].segments.start];
                    total.add_shifted(&loads.chain_totals[fork.chain], fork_base - base[j]);
                    pending -= 1;
                }
                (torque[j], along[j], second_moment[j]) = (total.torque, total.along, total.second_moment);
                (carry, carry_base) = (total, base[j]);
            }
            loads.chain_totals[k] = carry;
        }
    }

    /// Every joint's new rate and angle, independently of the others: each needs only its own
    /// state and the load gathered from the pose at the start of the step.
    fn update_rates(&mut self, integrator: Integrator, h: f32, drag_rate: f32) {
        let c = &self.constants;
        let n = c.rest_angle.len();
        let (rest_angle, stiffness, damping, lock_length) =
            (&c.rest_angle[..n], &c.stiffness[..n], &c.damping[..n], &c.lock_length[..n]);
        let (torque, along, second_moment) =
            (&self.loads.torque[..n], &self.loads.along[..n], &self.loads.second_moment[..n]);
        let (angle, omega, length, inertia) =
            (&mut self.state.angle[..n], &mut self.state.omega[..n], &self.state.length[..n], &self.inertia[..n]);
        for i in 0..n {
            let length = length[i] as f32;
            let locked = length <= lock_length[i] || length == 0.0;
            let deflection = angle[i] - rest_angle[i];
            let next = match integrator {
                Integrator::BackwardEuler => {
                    // omega+ = (I omega + h (tau + C omega - k (theta - theta0)))
                    //        / (I + h (c + C) + h^2 (k + K)),
                    // the backward Euler with the restoring load K and the drag C folded in.
                    let restoring = along[i].max(0.0);
                    let drag = drag_rate * second_moment[i];
                    (inertia[i] * omega[i] + h * (torque[i] + drag * omega[i] - stiffness[i] * deflection))
                        / (inertia[i] + h * (damping[i] + drag) + h * h * (stiffness[i] + restoring))
                }
                Integrator::Symplectic => {
                    omega[i] + h * (torque[i] - stiffness[i] * deflection - damping[i] * omega[i]) / inertia[i]
                }
            };
            // A locked segment holds its rest angle; what `next` computed for it is discarded.
            (omega[i], angle[i]) = if locked { (0.0, rest_angle[i]) } else { (next, angle[i] + h * next) };
        }
    }

    /// Root to tip, chain by chain: each segment's absolute angle, direction, base and base
    /// velocity from its parent's, then the terrain push-out of its end. A joint is sampled only
    /// when the depth bound carried from the last sampled joint (its depth plus the field's slope
    /// bound times the path length since) does not rule the terrain out.
    fn pose(&mut self, ground: Option<Ground<'_>>) {
        let model = &*self.model;
        let state = &mut self.state;
        let slope = ground.map_or(0.0, |g| g.slope);
        let mut samples = 0;
        for chain in &self.topology.chains {
            let range = chain.segments.clone();
            let mut parent = match chain.parent {
                Some(p) => Frame {
                    absolute: state.absolute[p],
                    spin: state.spin[p],
                    base: state.base[p],
                    base_velocity: state.base_velocity[p],
                    direction: state.direction[p],
                    length: state.length[p] as f32,
                    end_depth: self.end_depths[p],
                },
                None => Frame {
                    absolute: 0.0,
                    spin: 0.0,
                    base: model.segments[range.start].anchor,
                    base_velocity: Vec2::ZERO,
                    direction: Vec2::ZERO,
                    length: 0.0,
                    end_depth: f32::INFINITY,
                },
            };
            let angle = &mut state.angle[range.clone()];
            let m = angle.len();
            let omega = &mut state.omega[range.clone()][..m];
            let length = &state.length[range.clone()][..m];
            let attach = &self.constants.attach[range.clone()][..m];
            let absolute = &mut state.absolute[range.clone()][..m];
            let direction = &mut state.direction[range.clone()][..m];
            let base = &mut state.base[range.clone()][..m];
            let base_velocity = &mut state.base_velocity[range.clone()][..m];
            let spin = &mut state.spin[range.clone()][..m];
            let end_depth = &mut self.end_depths[range][..m];
            for j in 0..m {
                let along_parent = parent.direction * (attach[j] * parent.length);
                let segment_length = length[j] as f32;
                let mut frame = Frame {
                    absolute: parent.absolute + angle[j],
                    spin: 0.0,
                    base: parent.base + along_parent,
                    base_velocity: parent.base_velocity + along_parent.perp() * parent.spin,
                    direction: Vec2::ZERO,
                    length: segment_length,
                    // From the parent's end back along it to this base, then out along this segment.
                    end_depth: parent.end_depth + slope * ((1.0 - attach[j]).abs() * parent.length + segment_length),
                };
                frame.direction = direction_of(frame.absolute);
                if let Some(ground) = &ground
                    && segment_length > 0.0
                    // NaN never rules the terrain out.
                    && (frame.end_depth >= -ground.margin || frame.end_depth.is_nan())
                {
                    let turned = Turned {
                        angle: angle[j],
                        absolute: frame.absolute,
                        direction: frame.direction,
                        omega: omega[j],
                        depth: 0.0,
                    };
                    let turned = push_out(ground.terrain, model.root + frame.base, segment_length, turned);
                    (angle[j], omega[j]) = (turned.angle, turned.omega);
                    (frame.absolute, frame.direction, frame.end_depth) =
                        (turned.absolute, turned.direction, turned.depth);
                    samples += 1;
                }
                frame.spin = parent.spin + omega[j];
                (absolute[j], direction[j], base[j], base_velocity[j], spin[j], end_depth[j]) =
                    (frame.absolute, frame.direction, frame.base, frame.base_velocity, frame.spin, frame.end_depth);
                parent = frame;
            }
        }
        self.terrain_samples = samples;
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
            energy += 0.5 * f64::from(self.inertia[i]) * omega * omega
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

/// Turns a segment about its base until its end is out of the terrain (or the iterations run out)
/// and returns the depth last sampled at the end, infinite when the last turn was not sampled.
/// Turning rather than moving the joint keeps every length exact. Newton's method on the turn
/// angle: f(phi) = depth of the end, f'(phi) = -n . (l perp(u)) with n the outward normal (the
/// field's gradient has unit length), so each step lands the end on the surface to first order and
/// smooth terrain converges quadratically. Steps are capped at half a radian, so a segment pointing
/// straight into the ground still turns out of it. An angular velocity that drives the end further
/// in is cancelled.
#[inline]
fn push_out(terrain: &Terrain, world_base: Vec2, length: f32, turned: Turned) -> Turned {
    let depth = terrain.depth(world_base + turned.direction * length);
    if depth <= 0.0 {
        Turned { depth, ..turned }
    } else {
        turn_out(terrain, world_base, length, Turned { depth, ..turned })
    }
}

/// A segment's orientation as the push-out leaves it, and the depth last sampled at its end.
#[derive(Debug, Clone, Copy)]
struct Turned {
    angle: f32,
    absolute: f32,
    direction: Vec2,
    omega: f32,
    depth: f32,
}

/// The push-out proper, from a first sample `depth > 0`; rare, so kept out of the hot loop.
#[cold]
#[inline(never)]
fn turn_out(terrain: &Terrain, world_base: Vec2, length: f32, mut turned: Turned) -> Turned {
    const MAX_TURN: f32 = 0.5;
    for iteration in 0..PUSH_OUT_ITERATIONS {
        if iteration > 0 {
            turned.depth = terrain.depth(world_base + turned.direction * length);
            if turned.depth <= 0.0 {
                return turned;
            }
        }
        let depth = turned.depth;
        let world = world_base + turned.direction * length;
        let normal = terrain.outward_normal(world);
        let slope = normal.dot(turned.direction.perp() * length);
        // Turning towards +angle moves the end along perp(u): out of the terrain when slope > 0.
        let turn = if slope.abs() > depth / MAX_TURN {
            depth / slope
        } else {
            MAX_TURN * if slope < 0.0 { -1.0 } else { 1.0 }
        };
        turned.angle += turn;
        turned.absolute += turn;
        turned.direction = direction_of(turned.absolute);
        if turned.omega * turn < 0.0 {
            turned.omega = 0.0;
        }
    }
    Turned { depth: f32::INFINITY, ..turned }
}

/// Symplectic Euler on the same model, kept to measure what the implicit step buys. Every term is
/// explicit, so for each joint, seen as x'' = -w^2 x - g x' with w^2 = (k + K) / I and
/// g = (c + C) / I, it is stable only while h^2 w^2 + 2 h g < 4 (K and C bound the load's
/// stiffness and the drag: subtree mass times the largest acceleration times the subtree's reach,
/// and drag times mass times reach squared). It refuses a plant beyond that, and a plant still
/// growing (I -> 0 makes the limit unbounded). Without load this is the familiar sqrt(k / I) h < 2.
#[derive(Debug)]
pub struct SymplecticStepper {
    h: f32,
}

/// Why [`SymplecticStepper::new`] refused.
#[derive(Debug, Clone, PartialEq)]
pub enum ExplicitRefusal {
    /// h^2 w^2 + 2 h g of the worst segment (stable below 4), and its index.
    BeyondStabilityLimit {
        margin: f32,
        segment: usize,
    },
    StillGrowing {
        segment: usize,
    },
}

impl std::fmt::Display for ExplicitRefusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::BeyondStabilityLimit { margin, segment } => write!(
                f,
                "segment {segment} has h^2 w^2 + 2 h g = {margin:.3}; an explicit step diverges from 4, use the implicit one"
            ),
            Self::StillGrowing { segment } => {
                write!(f, "segment {segment} is still growing; its inertia has no lower bound")
            }
        }
    }
}

impl std::error::Error for ExplicitRefusal {}

impl SymplecticStepper {
    /// The bound on h^2 w^2 + 2 h g.
    pub const LIMIT: f32 = 4.0;

    pub fn new(plant: &Plant, h: f32, environment: &Environment) -> Result<Self, ExplicitRefusal> {
        let model = &*plant.model;
        let n = model.segments.len();
        let (mut mass, mut reach) = (vec![0f32; n], vec![0f32; n]);
        for i in (0..n).rev() {
            mass[i] += model.segments[i].mass;
            reach[i] += model.segments[i].length;
            let parent = model.segments[i].parent;
            if parent != NO_PARENT {
                mass[parent as usize] += mass[i];
                reach[parent as usize] += reach[i];
            }
        }
        let (wind, drag) =
            environment.wind.as_ref().map_or((0.0, 0.0), |w| (w.velocity.length() * (1.0 + w.gust), w.drag));
        let acceleration = environment.gravity.length() + drag * wind;
        for (i, segment) in model.segments.iter().enumerate() {
            if plant.state.length[i] != f64::from(segment.length) {
                return Err(ExplicitRefusal::StillGrowing { segment: i });
            }
            if segment.length == 0.0 {
                continue;
            }
            let inertia = plant.inertia[i];
            let stiffness = segment.stiffness + mass[i] * acceleration * reach[i];
            let damping = segment.damping + drag * mass[i] * reach[i] * reach[i];
            let margin = h * h * stiffness / inertia + 2.0 * h * damping / inertia;
            if margin.is_nan() || margin >= Self::LIMIT {
                return Err(ExplicitRefusal::BeyondStabilityLimit { margin, segment: i });
            }
        }
        Ok(Self { h })
    }

    pub fn step(&self, plant: &mut Plant, time: f64, environment: &Environment, terrain: Option<&Terrain>) {
        plant.step_with(Integrator::Symplectic, self.h, time, environment, terrain);
    }

    /// The same step without the check, to show what the check prevents.
    #[cfg(test)]
    pub(crate) fn step_unchecked(plant: &mut Plant, h: f32, time: f64, environment: &Environment) {
        plant.step_with(Integrator::Symplectic, h, time, environment, None);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::WindField;
    use crate::sim::terrain::DistanceField;

    fn run(plant: &mut Plant, environment: &Environment, h: f32, seconds: f32, mut each: impl FnMut(&Plant)) {
        let steps = (seconds / h).round() as usize;
        for n in 0..steps {
            plant.step(h, n as f64 * f64::from(h), environment, None);
            each(plant);
        }
    }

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

    #[test]
    fn implicit_step_stays_bounded_where_symplectic_diverges() {
        // 10 segments, root:tip stiffness 1000:1, 60 Hz, picked so the stiffest has omega h near 2.
        let h = 1.0 / 60.0;
        let base = ChainSpec { count: 10, length: 1.0, mass: 0.1, zeta: 0.1, ..ChainSpec::default() };
        let unit = PlantModel::chain(
            "c",
            Vec2::ZERO,
            -1.5,
            &ChainSpec { root_stiffness: 1.0, tip_stiffness: 1e-3, ..base.clone() },
        );
        let root_stiffness = (2.04 / unit.max_explicit_stability(h)).powi(2);
        let spec = ChainSpec { root_stiffness, tip_stiffness: root_stiffness * 1e-3, ..base };
        let model = Arc::new(PlantModel::chain("c", Vec2::ZERO, -1.5, &spec));
        assert!((model.max_explicit_stability(h) - 2.04).abs() < 1e-3);
        let environment = Environment {
            gravity: Vec2::new(0.0, 9.81),
            wind: Some(WindField { velocity: Vec2::new(2.0, 0.0), gust: 0.8, gust_period: 1.7, drag: 0.5 }),
        };
        let mut symplectic = Plant::new(model.clone(), 0.0);
        assert!(matches!(
            SymplecticStepper::new(&symplectic, h, &environment),
            Err(ExplicitRefusal::BeyondStabilityLimit { .. })
        ));
        let mut blew_up = false;
        for n in 0..600 {
            SymplecticStepper::step_unchecked(&mut symplectic, h, f64::from(n) * f64::from(h), &environment);
            if !symplectic.is_finite() || symplectic.state.omega.iter().any(|w| w.abs() > 1e6) {
                blew_up = true;
                break;
            }
        }
        assert!(blew_up, "symplectic Euler should diverge at omega h = 2.04");
        let mut implicit = Plant::new(model, 0.0);
        run(&mut implicit, &environment, h, 10.0, |plant| {
            assert!(plant.is_finite());
            assert!(plant.state.omega.iter().all(|w| w.abs() * h < std::f32::consts::PI));
        });
    }

    #[test]
    fn implicit_step_stays_bounded_at_any_stiffness_and_symplectic_below_its_limit() {
        let h = 1.0 / 60.0;
        let base = ChainSpec { count: 10, length: 1.0, mass: 0.1, zeta: 0.1, ..ChainSpec::default() };
        let unit = PlantModel::chain(
            "c",
            Vec2::ZERO,
            -1.5,
            &ChainSpec { root_stiffness: 1.0, tip_stiffness: 1e-3, ..base.clone() },
        );
        let environment = Environment {
            gravity: Vec2::new(0.0, 9.81),
            wind: Some(WindField { velocity: Vec2::new(2.0, 0.0), gust: 0.8, gust_period: 1.7, drag: 0.5 }),
        };
        for omega_h in [1.9f32, 10.0, 100.0, 1000.0] {
            let root_stiffness = (omega_h / unit.max_explicit_stability(h)).powi(2);
            let spec = ChainSpec { root_stiffness, tip_stiffness: root_stiffness * 1e-3, ..base.clone() };
            let model = Arc::new(PlantModel::chain("c", Vec2::ZERO, -1.5, &spec));
            let mut implicit = Plant::new(model.clone(), 0.0);
            run(&mut implicit, &environment, h, 10.0, |plant| {
                assert!(plant.is_finite() && plant.state.omega.iter().all(|w| w.abs() * h < 1.0), "omega h {omega_h}");
            });
        }
        // Whatever the explicit stepper accepts stays bounded; it must accept something.
        let mut accepted = 0;
        for root_stiffness in [1e-4f32, 1e-3, 1e-2, 0.1, 1.0, 10.0] {
            let spec = ChainSpec { root_stiffness, tip_stiffness: root_stiffness * 1e-3, ..base.clone() };
            let mut symplectic = Plant::new(Arc::new(PlantModel::chain("c", Vec2::ZERO, -1.5, &spec)), 0.0);
            let Ok(stepper) = SymplecticStepper::new(&symplectic, h, &environment) else { continue };
            accepted += 1;
            for n in 0..600 {
                stepper.step(&mut symplectic, f64::from(n) * f64::from(h), &environment, None);
                assert!(
                    symplectic.is_finite() && symplectic.state.omega.iter().all(|w| w.abs() * h < 1.0),
                    "k {root_stiffness}"
                );
            }
        }
        assert!(accepted > 0);
    }

    #[test]
    fn symplectic_stepper_accepts_a_plant_within_its_limit() {
        let spec = ChainSpec { root_stiffness: 0.05, tip_stiffness: 5e-5, ..ChainSpec::default() };
        let model = Arc::new(PlantModel::chain("c", Vec2::ZERO, -1.5, &spec));
        let plant = Plant::new(model.clone(), 0.0);
        assert!(model.max_explicit_stability(1.0 / 60.0) < 2.0);
        assert!(SymplecticStepper::new(&plant, 1.0 / 60.0, &Environment::still(Vec2::ZERO)).is_ok());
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

    #[test]
    fn a_joint_that_meets_the_terrain_is_pushed_out() {
        // Flat ground: inside (positive) below y = 20 texels; a soft branch sags into it.
        let size = 64u32;
        let distances = (0..size * size).map(|k| (k / size) as f32 + 0.5 - 20.0).collect();
        let field = DistanceField::from_distances(size, size, distances).expect("field");
        let terrain = Terrain::new(field, 1.0, Vec2::ZERO);
        let spec = ChainSpec {
            count: 8,
            length: 16.0,
            mass: 1.0,
            root_stiffness: 50.0,
            tip_stiffness: 0.5,
            zeta: 0.5,
            ..ChainSpec::default()
        };
        let model = Arc::new(PlantModel::chain("c", Vec2::new(10.0, 18.0), 0.0, &spec));
        let mut plant = Plant::new(model, 0.0);
        let environment = Environment::still(Vec2::new(0.0, 100.0));
        let mut touched = false;
        for n in 0..600 {
            plant.step(1.0 / 60.0, f64::from(n) / 60.0, &environment, Some(&terrain));
            for i in 0..plant.model.segments.len() {
                let depth = terrain.depth(plant.world_end(i));
                assert!(depth <= 1.0, "joint {i} is {depth} texels deep at step {n}");
                touched |= depth > -0.05;
            }
        }
        assert!(touched, "the branch should rest on the ground");
    }

    /// A trunk of 8 with a twig of 4 on its tip (hanging from the segment just before it, so one
    /// chain with the trunk), a twig of 4 from the middle of segment 3, a twig of 2 from the second
    /// segment of that one, and a second root on its own anchor.
    fn branched_model() -> PlantModel {
        let mut model = PlantModel::chain(
            "trunk",
            Vec2::new(3.0, 2.0),
            -1.4,
            &ChainSpec { count: 8, curl: 0.05, ..ChainSpec::default() },
        );
        let twig = |count| {
            PlantModel::chain(
                "twig",
                Vec2::ZERO,
                0.6,
                &ChainSpec { count, length: 0.4, mass: 0.03, curl: -0.1, ..ChainSpec::default() },
            )
        };
        for (parent, attach, count) in [(7u32, 1.0f32, 4usize), (3, 0.5, 4), (13, 0.3, 2), (NO_PARENT, 0.0, 3)] {
            let first = model.segments.len() as u32;
            for (k, segment) in twig(count).segments.into_iter().enumerate() {
                let mut segment = segment;
                if k == 0 {
                    (segment.parent, segment.attach) = (parent, attach);
                    if parent == NO_PARENT {
                        (segment.anchor, segment.rest_angle) = (Vec2::new(0.3, 0.0), -1.7);
                    }
                } else {
                    segment.parent = first + k as u32 - 1;
                }
                model.segments.push(segment);
            }
            model.branches.push(BranchModel {
                first_segment: first,
                segment_count: count as u32,
                ..model.branches[0].clone()
            });
        }
        model
    }

    fn gusty() -> Environment {
        Environment {
            gravity: Vec2::new(0.0, 9.81),
            wind: Some(WindField { velocity: Vec2::new(3.0, -1.0), gust: 0.8, gust_period: 1.3, drag: 1.5 }),
        }
    }

    #[test]
    fn a_branched_plant_is_walked_as_chains_with_forks_in_segment_order() {
        let topology = Topology::of(&branched_model());
        let starts: Vec<(Range<usize>, Option<usize>)> =
            topology.chains.iter().map(|chain| (chain.segments.clone(), chain.parent)).collect();
        assert_eq!(starts, vec![(0..12, None), (12..16, Some(3)), (16..18, Some(13)), (18..21, None)]);
        assert_eq!(topology.chains[0].forks, 0..1);
        assert_eq!(topology.forks[0], Fork { segment: 3, chain: 1 });
        assert_eq!(topology.forks[topology.chains[1].forks.clone()], [Fork { segment: 13, chain: 2 }]);
        assert!(topology.chains[2].forks.is_empty() && topology.chains[3].forks.is_empty());
    }

    /// Every joint's load as the direct sum over the segments beyond it, each one's load at its
    /// centre: torque and `r . F` of the forces, and the second moment of the masses, about the
    /// joint.
    fn loads_reference(plant: &Plant, time: f64, environment: &Environment) -> Vec<[f64; 3]> {
        let (model, state) = (&*plant.model, &plant.state);
        let wind = environment.wind.as_ref().map_or(Vec2::ZERO, |w| w.velocity_at(time, model.root));
        let drag = environment.wind.as_ref().map_or(0.0, |w| w.drag);
        let beyond = |i: usize, mut j: usize| loop {
            if j == i {
                return true;
            }
            match model.segments[j].parent {
                NO_PARENT => return false,
                p => j = p as usize,
            }
        };
        (0..model.segments.len())
            .map(|i| {
                let mut sums = [0f64; 3];
                for (j, segment) in model.segments.iter().enumerate().filter(|&(j, _)| beyond(i, j)) {
                    let half = state.direction[j] * (0.5 * state.length[j] as f32);
                    let velocity = state.base_velocity[j] + half.perp() * state.spin[j];
                    let force = (segment.mass * (environment.gravity + drag * (wind - velocity))).as_dvec2();
                    let r = (state.base[j] + half - state.base[i]).as_dvec2();
                    sums[0] += r.perp_dot(force);
                    sums[1] += r.dot(force);
                    sums[2] += f64::from(segment.mass) * r.length_squared();
                }
                sums
            })
            .collect()
    }

    #[test]
    fn loads_gathered_chain_by_chain_match_the_direct_sums_over_each_subtree() {
        let mut plant = Plant::new(Arc::new(branched_model()), 0.0);
        let environment = gusty();
        for n in 0..90 {
            plant.step(1.0 / 60.0, f64::from(n) / 60.0, &environment, None);
        }
        let time = 1.5;
        plant.gather_loads(time, &environment);
        let expected = loads_reference(&plant, time, &environment);
        let scale = expected.iter().map(|e| e[0].abs().max(e[1].abs())).fold(0.0, f64::max);
        for (i, e) in expected.iter().enumerate() {
            let got = [plant.loads.torque[i], plant.loads.along[i], plant.loads.second_moment[i]].map(f64::from);
            assert!((got[0] - e[0]).abs() <= 1e-5 * scale, "torque {i}: {} vs {}", got[0], e[0]);
            assert!((got[1] - e[1]).abs() <= 1e-5 * scale, "along {i}: {} vs {}", got[1], e[1]);
            assert!((got[2] - e[2]).abs() <= 1e-5 * e[2].max(1e-9), "second moment {i}: {} vs {}", got[2], e[2]);
        }
    }

    #[test]
    fn inertia_refreshed_chain_by_chain_matches_the_rest_pose_reference_while_growing() {
        let mut model = branched_model();
        for (i, segment) in model.segments.iter_mut().enumerate() {
            (segment.growth_start, segment.growth_tau) = (0.05 * i as f64, 0.3);
        }
        let model = Arc::new(model);
        let mut plant = Plant::new(model.clone(), 0.0);
        for n in 0..120 {
            plant.step(1.0 / 60.0, f64::from(n) / 60.0, &gusty(), None);
            let reference = rest_inertia(&model, &model.rest_directions(), &plant.state.length);
            for (i, (&got, &expected)) in plant.inertia().iter().zip(&reference).enumerate() {
                assert!(
                    (got - expected).abs() <= 1e-5 * expected.max(1e-12),
                    "step {n} joint {i}: {got} vs {expected}"
                );
            }
        }
    }

    #[test]
    fn direction_of_is_within_one_rounding_of_the_exact_direction() {
        let mut angles: Vec<f32> = (-20_000..=20_000).map(|k| k as f32 * 1.37e-3).collect();
        // Near multiples of pi/2, where one component is tiny and only relative error tells.
        for k in -8..=8 {
            let at = k as f32 * std::f32::consts::FRAC_PI_2;
            angles.extend([at, f32::from_bits(at.to_bits() + 1), f32::from_bits(at.to_bits().saturating_sub(1))]);
        }
        angles.extend([1e3, -7.5e4, 1.2e6, 3e6, -1e9, 0.0, -0.0]);
        for angle in angles {
            let exact = (f64::from(angle).cos(), f64::from(angle).sin());
            let got = direction_of(angle);
            for (value, exact) in [(got.x, exact.0), (got.y, exact.1)] {
                let error = (f64::from(value) - exact).abs();
                assert!(error <= f64::from(f32::EPSILON) * exact.abs().max(1e-30), "angle {angle}: {value} vs {exact}");
            }
        }
        assert!(direction_of(f32::NAN).is_nan() && direction_of(f32::INFINITY).is_nan());
    }

    /// Ground in swells: inside below y = 30 + 4 sin(x / 5), as a field of distances in texels.
    fn swelling_ground() -> Terrain {
        let (width, height) = (160u32, 64u32);
        let distances = (0..width * height)
            .map(|k| {
                let (x, y) = ((k % width) as f32 + 0.5, (k / width) as f32 + 0.5);
                (y - 30.0 - 4.0 * (x / 5.0).sin()).clamp(-8.0, 8.0) * 0.9
            })
            .collect();
        Terrain::new(DistanceField::from_distances(width, height, distances).expect("field"), 0.5, Vec2::new(-4.0, 0.0))
    }

    #[test]
    fn skipping_joints_under_the_slope_bound_changes_nothing_but_the_work() {
        let terrain = swelling_ground();
        let spec = ChainSpec {
            count: 30,
            length: 14.0,
            mass: 0.5,
            root_stiffness: 300.0,
            tip_stiffness: 0.3,
            zeta: 0.3,
            ..ChainSpec::default()
        };
        let environment = Environment {
            gravity: Vec2::new(0.0, 60.0),
            wind: Some(WindField { velocity: Vec2::new(12.0, 0.0), gust: 0.9, gust_period: 1.1, drag: 1.0 }),
        };
        let mut branched = branched_model();
        branched.root = Vec2::new(40.0, 12.0);
        let models = [
            Arc::new(PlantModel::chain("standing", Vec2::new(20.0, 14.5), -1.5, &spec)),
            Arc::new(PlantModel::chain("leaning", Vec2::new(60.0, 14.0), -0.4, &spec)),
            Arc::new(branched),
        ];
        let (mut sampled, mut total, mut pushed) = (0u64, 0u64, false);
        for model in models {
            let mut skipping = Plant::new(model.clone(), 0.0);
            let mut sampling = Plant::new(model, 0.0);
            for n in 0..300 {
                let time = f64::from(n) / 60.0;
                skipping.step(1.0 / 60.0, time, &environment, Some(&terrain));
                let every_joint = Ground { terrain: &terrain, slope: 0.0, margin: f32::INFINITY };
                sampling.step_on(Integrator::BackwardEuler, 1.0 / 60.0, time, &environment, Some(every_joint));
                assert_eq!(skipping.state, sampling.state, "step {n}");
                sampled += u64::from(skipping.terrain_samples());
                total += u64::from(sampling.terrain_samples());
                pushed |= (0..skipping.model.segments.len()).any(|i| terrain.depth(skipping.world_end(i)) > -0.05);
            }
        }
        assert!(pushed, "some joint should rest on the ground");
        // Here the plants lean on the ground most of the time; over a quarter of the joints skip.
        assert!(4 * sampled < 3 * total, "the bound should rule out many joints: {sampled} of {total} sampled");
    }
}
