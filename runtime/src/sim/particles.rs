//! Particles (digest §8): position Verlet with gravity, wind and mutual repulsion on a uniform
//! grid, a speed clamp, lifetimes, swept collision against the terrain's distance field, and the
//! frame of §8.7: (1) append new particles, (2) bin, (3)-(4) repulsion per cell and per particle,
//! (5) terrain collision and integration, (6) compaction with the deletion flags in a separate
//! array. The particle array is double-buffered: [`ParticleSystem::front`] is the last finished
//! frame, which a reader (the preview) can use while the next one is computed in the back buffer.
//!
//! Units: world units (metres in the samples), seconds, kilograms. Layout: structure of arrays,
//! f32, reordered into cell order every frame by the default binning so that the pair phase
//! reads neighbours from contiguous memory.
//!
//! Determinism: every parallel phase writes disjoint outputs in fixed chunks and sums in a fixed
//! order, so the state is bit-identical at any thread count.

use glam::Vec2;
use rayon::prelude::*;
use thiserror::Error;

use super::field::{SignedDistance, outward_normal};
use super::grid::{GridSpec, MultiCellBins, counting_sort, forward_ranges};
use super::rng::{SplitMix64, mix};

/// Largest accepted `kappa = k h^2 / m` of the repulsion force. A dense hexagonal pile is stable
/// below 2/3 (lattice analysis; measured: 0.3 settles, 0.5 jitters, 0.7 explodes); sprig keeps
/// half of that as its margin.
pub const MAX_REPULSION_KAPPA: f32 = 0.3;
/// Largest accepted `beta = c h / m` of the contact damping: each of up to 6 contacts removes at
/// most this fraction of the relative normal velocity per step, so the Jacobi sum stays below 1.
pub const MAX_CONTACT_DAMPING_BETA: f32 = 0.15;
/// Centres closer than this (world units) have no direction: the pair pushes apart along a
/// direction drawn from the two particles' ids instead.
pub const COINCIDENT_DISTANCE: f32 = 1e-6;
/// Sphere-tracing steps per sweep segment; a sweep that runs out stops where it is (never
/// inside), so the cost per particle is bounded.
pub const MAX_MARCH_STEPS: u32 = 16;
/// Particles per parallel job.
const CHUNK: usize = 4096;

/// Which binning the repulsion uses (see [`super::grid`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Binning {
    /// Counting sort by centre cell, state reordered into cell order, 3x3 gather. The default:
    /// measured faster (see the README).
    #[default]
    SortGather,
    /// The talk's insert into every overlapped cell, pairs computed in their owner cell, the
    /// per-cell accelerations summed per particle afterwards; memory order is left as it is.
    MultiCell,
}

/// How particles meet the terrain.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TerrainCollision {
    /// Sphere tracing along the step, then one projection: nothing tunnels.
    #[default]
    Swept,
    /// One projection at the end of the step (the plain method): tunnels once
    /// `v h >= wall thickness / 2 + r`. Kept to measure that.
    Projection,
    Off,
}

/// Everything fixed about a particle system.
#[derive(Debug, Clone, PartialEq)]
pub struct ParticleSettings {
    /// Fixed frame step, s.
    pub frame_dt: f32,
    /// The domain nothing leaves, world units.
    pub domain_min: Vec2,
    pub domain_max: Vec2,
    /// Grid cell size; at least the largest particle diameter.
    pub cell_size: f32,
    pub binning: Binning,
    /// Repulsion force per unit of overlap, N per world unit (`f = k (r_a + r_b - d)`); 0 disables.
    pub repulsion_stiffness: f32,
    /// Damping of the relative normal velocity of touching particles, N s per world unit (the
    /// dashpot of Green's DEM contact). Without it a pile is a frictionless gas and never settles.
    pub contact_damping: f32,
    /// Speed limit, world units per second.
    pub max_speed: f32,
    /// Rate (1/s) at which a particle's velocity relaxes to the wind's.
    pub drag: f32,
    /// Normal velocity kept after a terrain contact, 0..=1.
    pub restitution: f32,
    /// Tangential velocity lost at a terrain contact, 0..=1.
    pub friction: f32,
    pub terrain: TerrainCollision,
    /// Most particles alive at once; emitters wait while it is full.
    pub capacity: usize,
}

impl Default for ParticleSettings {
    fn default() -> Self {
        Self {
            frame_dt: 1.0 / 60.0,
            domain_min: Vec2::ZERO,
            domain_max: Vec2::splat(256.0),
            cell_size: 2.0,
            binning: Binning::SortGather,
            repulsion_stiffness: 0.0,
            contact_damping: 0.0,
            max_speed: 60.0,
            drag: 0.0,
            restitution: 0.0,
            friction: 0.0,
            terrain: TerrainCollision::Swept,
            capacity: 100_000,
        }
    }
}

/// A source of particles.
#[derive(Debug, Clone, PartialEq)]
pub struct EmitterSpec {
    /// Centre of the spawn disc, world units.
    pub position: Vec2,
    /// Radius of the spawn disc.
    pub spread: f32,
    /// Particles per second while active.
    pub rate: f32,
    /// Particles spawned at once when the emitter starts.
    pub burst: u32,
    /// Active from `start` (s) to `stop` (s, infinity for ever).
    pub start: f32,
    pub stop: f32,
    /// Mean initial velocity and the radius of the uniform disc around it.
    pub velocity: Vec2,
    pub velocity_spread: f32,
    /// Particle radius range, world units.
    pub radius: [f32; 2],
    /// Mass of each particle, kg.
    pub mass: f32,
    /// Lifetime range, s (infinity lives for ever).
    pub lifetime: [f32; 2],
    /// Coins are queryable by the prefetch (digest §8.2).
    pub coin: bool,
    pub seed: u64,
}

impl Default for EmitterSpec {
    fn default() -> Self {
        Self {
            position: Vec2::ZERO,
            spread: 0.0,
            rate: 0.0,
            burst: 0,
            start: 0.0,
            stop: f32::INFINITY,
            velocity: Vec2::ZERO,
            velocity_spread: 0.0,
            radius: [0.5, 0.5],
            mass: 1.0,
            lifetime: [f32::INFINITY, f32::INFINITY],
            coin: false,
            seed: 1,
        }
    }
}

/// Why a particle system cannot be built.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ParticleError {
    #[error("particles: {what} must be {rule}, is {value}")]
    BadParameter { what: &'static str, rule: &'static str, value: f32 },
    #[error("particle emitter {emitter}: {what} must be {rule}, is {value}")]
    BadEmitter { emitter: usize, what: &'static str, rule: &'static str, value: f32 },
    #[error(
        "particles: repulsion stiffness {stiffness} N/unit with mass {mass} kg at dt {dt} s gives kappa = k h^2 / m = {kappa:.3}, \
         above the stable {MAX_REPULSION_KAPPA} (a dense pile jitters from 0.5 and explodes from 0.67); lower the stiffness or raise the mass"
    )]
    RepulsionTooStiff { stiffness: f32, mass: f32, dt: f32, kappa: f32 },
    #[error(
        "particles: contact damping {damping} N s/unit with mass {mass} kg at dt {dt} s gives beta = c h / m = {beta:.3}, above the stable {MAX_CONTACT_DAMPING_BETA}"
    )]
    DampingTooStrong { damping: f32, mass: f32, dt: f32, beta: f32 },
    #[error("particles: cell size {cell_size} is smaller than the largest particle diameter {diameter}")]
    CellTooSmall { cell_size: f32, diameter: f32 },
}

/// Particle state, structure of arrays; index `i` across all arrays is one particle.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ParticleBuffer {
    pub x: Vec<f32>,
    pub y: Vec<f32>,
    /// Position at the previous step (Verlet keeps no velocity).
    pub previous_x: Vec<f32>,
    pub previous_y: Vec<f32>,
    pub radius: Vec<f32>,
    pub inverse_mass: Vec<f32>,
    pub age: Vec<f32>,
    pub lifetime: Vec<f32>,
    /// Unique and stable for the particle's life: spawn order across the system.
    pub id: Vec<u32>,
    pub coin: Vec<bool>,
    /// Grid cell of the centre when the step that wrote the particle ended: the next frame's
    /// sort key ([`UNKNOWN_CELL`] until a step computes it).
    cell: Vec<u32>,
    /// A lower bound on the free distance between the disc and the terrain, world units (0 when
    /// unknown): while a particle moves less than this, it cannot touch anything and needs no
    /// field sample. Valid for the field of the step that wrote it (the terrain is static).
    clearance: Vec<f32>,
}

/// The sort key of a particle whose cell no step has computed yet.
const UNKNOWN_CELL: u32 = u32::MAX;

/// Mutable views of one range of every array of a [`ParticleBuffer`], for the parallel passes
/// that write disjoint ranges of it.
struct BufferSlices<'a> {
    x: &'a mut [f32],
    y: &'a mut [f32],
    previous_x: &'a mut [f32],
    previous_y: &'a mut [f32],
    radius: &'a mut [f32],
    inverse_mass: &'a mut [f32],
    age: &'a mut [f32],
    lifetime: &'a mut [f32],
    id: &'a mut [u32],
    coin: &'a mut [bool],
    cell: &'a mut [u32],
    clearance: &'a mut [f32],
}

impl<'a> BufferSlices<'a> {
    fn split_at(self, middle: usize) -> (Self, Self) {
        let (x, x_rest) = self.x.split_at_mut(middle);
        let (y, y_rest) = self.y.split_at_mut(middle);
        let (previous_x, previous_x_rest) = self.previous_x.split_at_mut(middle);
        let (previous_y, previous_y_rest) = self.previous_y.split_at_mut(middle);
        let (radius, radius_rest) = self.radius.split_at_mut(middle);
        let (inverse_mass, inverse_mass_rest) = self.inverse_mass.split_at_mut(middle);
        let (age, age_rest) = self.age.split_at_mut(middle);
        let (lifetime, lifetime_rest) = self.lifetime.split_at_mut(middle);
        let (id, id_rest) = self.id.split_at_mut(middle);
        let (coin, coin_rest) = self.coin.split_at_mut(middle);
        let (cell, cell_rest) = self.cell.split_at_mut(middle);
        let (clearance, clearance_rest) = self.clearance.split_at_mut(middle);
        (
            Self { x, y, previous_x, previous_y, radius, inverse_mass, age, lifetime, id, coin, cell, clearance },
            Self {
                x: x_rest,
                y: y_rest,
                previous_x: previous_x_rest,
                previous_y: previous_y_rest,
                radius: radius_rest,
                inverse_mass: inverse_mass_rest,
                age: age_rest,
                lifetime: lifetime_rest,
                id: id_rest,
                coin: coin_rest,
                cell: cell_rest,
                clearance: clearance_rest,
            },
        )
    }

    /// Copies particle `index` of `source` into `slot`.
    #[inline(always)]
    fn copy_from(&mut self, slot: usize, source: &ParticleBuffer, index: usize) {
        self.x[slot] = source.x[index];
        self.y[slot] = source.y[index];
        self.previous_x[slot] = source.previous_x[index];
        self.previous_y[slot] = source.previous_y[index];
        self.radius[slot] = source.radius[index];
        self.inverse_mass[slot] = source.inverse_mass[index];
        self.age[slot] = source.age[index];
        self.lifetime[slot] = source.lifetime[index];
        self.id[slot] = source.id[index];
        self.coin[slot] = source.coin[index];
        self.cell[slot] = source.cell[index];
        self.clearance[slot] = source.clearance[index];
    }
}

impl ParticleBuffer {
    pub fn len(&self) -> usize {
        self.x.len()
    }

    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    pub fn position(&self, index: usize) -> Vec2 {
        Vec2::new(self.x[index], self.y[index])
    }

    /// Velocity over the last step, world units per second.
    pub fn velocity(&self, index: usize, dt: f32) -> Vec2 {
        Vec2::new(self.x[index] - self.previous_x[index], self.y[index] - self.previous_y[index]) / dt
    }

    fn float_arrays(&mut self) -> [&mut Vec<f32>; 9] {
        [
            &mut self.x,
            &mut self.y,
            &mut self.previous_x,
            &mut self.previous_y,
            &mut self.radius,
            &mut self.inverse_mass,
            &mut self.age,
            &mut self.lifetime,
            &mut self.clearance,
        ]
    }

    fn truncate(&mut self, count: usize) {
        for values in self.float_arrays() {
            values.truncate(count);
        }
        self.id.truncate(count);
        self.coin.truncate(count);
        self.cell.truncate(count);
    }

    /// Sets the length to `count` (new entries are overwritten by the caller). A buffer reused
    /// frame after frame keeps about its length, so this writes almost nothing.
    fn set_len(&mut self, count: usize) {
        for values in self.float_arrays() {
            values.resize(count, 0.0);
        }
        self.id.resize(count, 0);
        self.coin.resize(count, false);
        self.cell.resize(count, 0);
    }

    fn slices(&mut self) -> BufferSlices<'_> {
        BufferSlices {
            x: &mut self.x,
            y: &mut self.y,
            previous_x: &mut self.previous_x,
            previous_y: &mut self.previous_y,
            radius: &mut self.radius,
            inverse_mass: &mut self.inverse_mass,
            age: &mut self.age,
            lifetime: &mut self.lifetime,
            id: &mut self.id,
            coin: &mut self.coin,
            cell: &mut self.cell,
            clearance: &mut self.clearance,
        }
    }

    fn clear(&mut self) {
        self.truncate(0);
    }

    fn push_from(&mut self, source: &ParticleBuffer, index: usize) {
        self.x.push(source.x[index]);
        self.y.push(source.y[index]);
        self.previous_x.push(source.previous_x[index]);
        self.previous_y.push(source.previous_y[index]);
        self.radius.push(source.radius[index]);
        self.inverse_mass.push(source.inverse_mass[index]);
        self.age.push(source.age[index]);
        self.lifetime.push(source.lifetime[index]);
        self.id.push(source.id[index]);
        self.coin.push(source.coin[index]);
        self.cell.push(source.cell[index]);
        self.clearance.push(source.clearance[index]);
    }

    /// Appends a particle at rest or moving with `velocity`.
    #[allow(clippy::too_many_arguments)]
    pub fn push(
        &mut self,
        position: Vec2,
        velocity_step: Vec2,
        radius: f32,
        mass: f32,
        lifetime: f32,
        id: u32,
        coin: bool,
    ) {
        self.x.push(position.x);
        self.y.push(position.y);
        self.previous_x.push(position.x - velocity_step.x);
        self.previous_y.push(position.y - velocity_step.y);
        self.radius.push(radius);
        self.inverse_mass.push(1.0 / mass);
        self.age.push(0.0);
        self.lifetime.push(lifetime);
        self.id.push(id);
        self.coin.push(coin);
        self.cell.push(UNKNOWN_CELL);
        self.clearance.push(0.0);
    }

    /// Keeps the particles whose flag is false, in order (digest §8.7 step 6): a stable write
    /// index, so the spatial order survives and the result is deterministic.
    pub fn compact(&mut self, dead: &[bool]) -> usize {
        let mut write = 0;
        for (read, _) in dead.iter().enumerate().take(self.len()).filter(|(_, dead)| !**dead) {
            if write != read {
                self.x[write] = self.x[read];
                self.y[write] = self.y[read];
                self.previous_x[write] = self.previous_x[read];
                self.previous_y[write] = self.previous_y[read];
                self.radius[write] = self.radius[read];
                self.inverse_mass[write] = self.inverse_mass[read];
                self.age[write] = self.age[read];
                self.lifetime[write] = self.lifetime[read];
                self.id[write] = self.id[read];
                self.coin[write] = self.coin[read];
                self.cell[write] = self.cell[read];
                self.clearance[write] = self.clearance[read];
            }
            write += 1;
        }
        let removed = self.len() - write;
        self.truncate(write);
        removed
    }

    /// Feeds every value's bits to a hasher, in memory order.
    pub fn hash_state<H: std::hash::Hasher>(&self, hasher: &mut H) {
        hasher.write_usize(self.len());
        for values in [&self.x, &self.y, &self.previous_x, &self.previous_y, &self.radius, &self.age] {
            for value in values {
                hasher.write_u32(value.to_bits());
            }
        }
        for id in &self.id {
            hasher.write_u32(*id);
        }
    }
}

/// The reference compaction: a filter into a new buffer.
pub fn compact_reference(buffer: &ParticleBuffer, dead: &[bool]) -> ParticleBuffer {
    let mut kept = ParticleBuffer::default();
    for index in (0..buffer.len()).filter(|&index| !dead[index]) {
        kept.push_from(buffer, index);
    }
    kept
}

/// Per-frame input.
#[derive(Debug, Clone, Copy)]
pub struct ParticleFrame {
    /// Gravity, world units per s^2.
    pub gravity: Vec2,
    /// Wind velocity the drag pulls toward, world units per s.
    pub wind: Vec2,
}

/// What one frame did, for the check.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct StepStats {
    pub spawned: usize,
    pub died: usize,
    pub alive: usize,
    /// Particles in contact with the terrain at the end of the step.
    pub terrain_contacts: usize,
    /// Deepest penetration of any particle into the terrain after the step, world units.
    pub max_penetration: f32,
    /// Sweeps that ran out of march steps (they stop short, never inside).
    pub truncated_sweeps: usize,
    /// Distance-field samples taken.
    pub field_samples: usize,
    /// Particles whose position or previous position was not finite (and were removed).
    pub non_finite: usize,
    /// Largest speed after the step, world units per second.
    pub max_speed: f32,
}

/// Outcome of sweeping one particle along its step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sweep {
    pub position: Vec2,
    /// Outward normal at the contact, if the particle touched the terrain.
    pub contact: Option<Vec2>,
    /// `r - clearance` at the end, world units (positive means inside).
    pub penetration: f32,
    pub samples: u32,
    pub truncated: bool,
    /// A lower bound on the free clearance of the disc at `position` (world units beyond the
    /// field's error bound), 0 when the sweep does not know one: a particle that then moves less
    /// than this needs no sample (see [`ParticleSystem::step`]).
    pub clearance: f32,
}

/// Moves a disc of `radius` from `start` toward `end` without passing through the solid.
///
/// 1. Approach: sphere tracing (each step advances by the free clearance, which a distance field
///    guarantees is empty) until the disc is within a skin of the surface or the step is done. A
///    start clear by more than the whole step takes a single sample.
/// 2. Slide: the rest of the step loses its component into the surface (normal from 4 samples)
///    and is traced again with a disc of half the radius.
/// 3. Projection out along the 4-sample normal (repeated up to 3 times at concave corners).
///
/// The skin is a tenth of the normal step (a twentieth of a texel). Each part takes at most
/// [`MAX_MARCH_STEPS`] samples; a sweep that runs out stops where it is, short but never through.
pub fn sweep(field: &(impl SignedDistance + ?Sized), start: Vec2, end: Vec2, radius: f32) -> Sweep {
    let margin = field.error_bound();
    let skin = 0.1 * field.normal_step();
    let clearance_at = |point: Vec2| -field.distance(point) - radius - margin;
    let mut samples = 0u32;
    let mut truncated = false;
    let mut position = start;
    let mut contact = None;
    // 1. Approach.
    let delta = end - start;
    let length = delta.length();
    let mut travelled = 0.0_f32;
    let mut touched = false;
    let mut clearance_left = 0.0_f32;
    if length > 0.0 {
        let direction = delta / length;
        for step in 0..=MAX_MARCH_STEPS {
            let clearance = clearance_at(position);
            samples += 1;
            if clearance <= skin {
                touched = true;
                break;
            }
            if step == MAX_MARCH_STEPS {
                truncated = true;
                break;
            }
            let advance = clearance.min(length - travelled);
            travelled += advance;
            if travelled >= length {
                // Clear all the way: land exactly on the end, with what is left of the clearance.
                position = end;
                clearance_left = clearance - advance;
                break;
            }
            position = start + direction * travelled;
        }
    }
    // 2. Slide along the surface for the rest of the step, tracing a disc of half the radius: it
    // advances by at least half a radius per sample along a flat surface, and since that smaller
    // disc never enters the solid, the centre can never cross a wall; the overlap of the full disc
    // (at most half its radius) is what the projection below removes.
    if touched && travelled < length {
        samples += 4;
        if let Some(normal) = outward_normal(field, position) {
            contact = Some(normal);
            let left = (end - position) - normal * (end - position).dot(normal).min(0.0);
            let slide = left.length();
            let inner = 0.5 * radius;
            if slide > 0.0 {
                let direction = left / slide;
                let from = position;
                let mut slid = 0.0_f32;
                for step in 0..=MAX_MARCH_STEPS {
                    let clearance = -field.distance(position) - inner - margin;
                    samples += 1;
                    if clearance <= skin {
                        break;
                    }
                    if step == MAX_MARCH_STEPS {
                        truncated = true;
                        break;
                    }
                    slid = (slid + clearance).min(slide);
                    position = from + direction * slid;
                    if slid >= slide {
                        break;
                    }
                }
            }
        }
    }
    // 3. Project out of whatever overlap is left: once on smooth terrain, up to three times where
    // two walls meet (a concave corner pushes out of one into the other).
    let mut penetration = 0.0;
    if touched || samples > 1 {
        for _ in 0..3 {
            let depth = radius + field.distance(position);
            samples += 1;
            penetration = depth;
            if depth <= 1e-6 * radius {
                if contact.is_none() && depth > -skin - margin {
                    // Resting within the skin counts as contact (its velocity into the surface goes).
                    samples += 4;
                    contact = outward_normal(field, position);
                }
                break;
            }
            samples += 4;
            let Some(normal) = outward_normal(field, position) else { break };
            position += normal * depth;
            contact.get_or_insert(normal);
            penetration = radius + field.distance(position);
        }
    }
    let clearance = if touched || samples > 1 { 0.0 } else { clearance_left.max(0.0) };
    Sweep { position, contact, penetration: penetration.max(0.0), samples, truncated, clearance }
}

/// The plain method for comparison: move to `end`, then project out once if inside.
pub fn project_once(field: &(impl SignedDistance + ?Sized), end: Vec2, radius: f32) -> Sweep {
    let depth = radius + field.distance(end);
    if depth <= 0.0 {
        let clearance = (-depth - field.error_bound()).max(0.0);
        return Sweep { position: end, contact: None, penetration: 0.0, samples: 1, truncated: false, clearance };
    }
    let Some(normal) = outward_normal(field, end) else {
        return Sweep {
            position: end,
            contact: None,
            penetration: depth,
            samples: 5,
            truncated: false,
            clearance: 0.0,
        };
    };
    let position = end + normal * depth;
    let penetration = (radius + field.distance(position)).max(0.0);
    Sweep { position, contact: Some(normal), penetration, samples: 6, truncated: false, clearance: 0.0 }
}

#[derive(Debug, Clone)]
struct EmitterState {
    spec: EmitterSpec,
    /// Fractional particles owed by the rate.
    owed: f64,
    burst_done: bool,
    rng: SplitMix64,
}

/// A particle system.
#[derive(Debug, Clone)]
pub struct ParticleSystem {
    settings: ParticleSettings,
    grid: GridSpec,
    /// Grid rows per band of the pair phase (fixed by the grid, so the schedule and therefore
    /// every sum are the same at any thread count).
    band_rows: u32,
    /// The last finished frame; untouched while the next one is computed.
    front: ParticleBuffer,
    /// This frame's particles in cell order (the sort's output, the pair phase's input).
    sorted: ParticleBuffer,
    /// The integration's output, which becomes the front.
    next: ParticleBuffer,
    spawned: ParticleBuffer,
    emitters: Vec<EmitterState>,
    next_id: u32,
    time: f64,
    /// `cell_start[c]..cell_start[c + 1]` are cell `c`'s slots in `sorted`.
    cell_start: Vec<u32>,
    bins: MultiCellBins,
    /// Repulsion displacement per sorted particle before its inverse mass, world units.
    push_x: Vec<f32>,
    push_y: Vec<f32>,
    /// The deletion flags of this frame (digest §8.7 step 6), per sorted particle.
    dead: Vec<bool>,
    last: StepStats,
}

/// Bands the pair phase splits the grid rows into.
const PAIR_BANDS: u32 = 32;

fn check(condition: bool, what: &'static str, rule: &'static str, value: f32) -> Result<(), ParticleError> {
    if condition { Ok(()) } else { Err(ParticleError::BadParameter { what, rule, value }) }
}

/// `kappa = k h^2 / m` of the repulsion force for the lightest particle.
pub fn repulsion_kappa(stiffness: f32, lightest_mass: f32, dt: f32) -> f32 {
    stiffness * dt * dt / lightest_mass
}

impl ParticleSystem {
    /// Validates the settings and emitters.
    pub fn new(settings: ParticleSettings, emitters: Vec<EmitterSpec>) -> Result<Self, ParticleError> {
        let finite_positive = |value: f32| value.is_finite() && value > 0.0;
        let unit = |value: f32| (0.0..=1.0).contains(&value);
        check(finite_positive(settings.frame_dt), "frame_dt", "finite and > 0", settings.frame_dt)?;
        check(finite_positive(settings.cell_size), "cell_size", "finite and > 0", settings.cell_size)?;
        check(finite_positive(settings.max_speed), "max_speed", "finite and > 0", settings.max_speed)?;
        check(
            settings.repulsion_stiffness.is_finite() && settings.repulsion_stiffness >= 0.0,
            "repulsion_stiffness",
            "finite and >= 0",
            settings.repulsion_stiffness,
        )?;
        check(
            settings.contact_damping.is_finite() && settings.contact_damping >= 0.0,
            "contact_damping",
            "finite and >= 0",
            settings.contact_damping,
        )?;
        check(settings.drag.is_finite() && settings.drag >= 0.0, "drag", "finite and >= 0", settings.drag)?;
        check(unit(settings.restitution), "restitution", "in [0, 1]", settings.restitution)?;
        check(unit(settings.friction), "friction", "in [0, 1]", settings.friction)?;
        let extent = settings.domain_max - settings.domain_min;
        check(settings.domain_min.is_finite() && settings.domain_max.is_finite(), "domain", "finite", extent.x)?;
        check(extent.x > 0.0 && extent.y > 0.0, "domain size", "> 0 on both axes", extent.x.min(extent.y))?;
        let mut largest_radius: f32 = 0.0;
        let mut lightest: f32 = f32::INFINITY;
        for (emitter, spec) in emitters.iter().enumerate() {
            let bad = |what, rule, value| ParticleError::BadEmitter { emitter, what, rule, value };
            if !(spec.position.is_finite() && spec.velocity.is_finite()) {
                return Err(bad("position and velocity", "finite", spec.position.x + spec.velocity.x));
            }
            for (what, value) in
                [("spread", spec.spread), ("rate", spec.rate), ("velocity_spread", spec.velocity_spread)]
            {
                if !(value.is_finite() && value >= 0.0) {
                    return Err(bad(what, "finite and >= 0", value));
                }
            }
            if !(finite_positive(spec.radius[0]) && finite_positive(spec.radius[1]) && spec.radius[0] <= spec.radius[1])
            {
                return Err(bad("radius", "a range of finite values > 0, min <= max", spec.radius[0]));
            }
            if !finite_positive(spec.mass) {
                return Err(bad("mass", "finite and > 0", spec.mass));
            }
            if !(spec.lifetime[0] > 0.0 && spec.lifetime[0] <= spec.lifetime[1]) {
                return Err(bad("lifetime", "a range of values > 0, min <= max", spec.lifetime[0]));
            }
            if !(spec.start.is_finite() && spec.start >= 0.0 && spec.stop >= spec.start) {
                return Err(bad("start and stop", "finite start >= 0 and stop >= start", spec.start));
            }
            largest_radius = largest_radius.max(spec.radius[1]);
            lightest = lightest.min(spec.mass);
        }
        if 2.0 * largest_radius > settings.cell_size {
            return Err(ParticleError::CellTooSmall { cell_size: settings.cell_size, diameter: 2.0 * largest_radius });
        }
        if settings.repulsion_stiffness > 0.0 && lightest.is_finite() {
            let kappa = repulsion_kappa(settings.repulsion_stiffness, lightest, settings.frame_dt);
            if kappa > MAX_REPULSION_KAPPA {
                return Err(ParticleError::RepulsionTooStiff {
                    stiffness: settings.repulsion_stiffness,
                    mass: lightest,
                    dt: settings.frame_dt,
                    kappa,
                });
            }
        }
        if settings.contact_damping > 0.0 && lightest.is_finite() {
            let beta = settings.contact_damping * settings.frame_dt / lightest;
            if beta > MAX_CONTACT_DAMPING_BETA {
                return Err(ParticleError::DampingTooStrong {
                    damping: settings.contact_damping,
                    mass: lightest,
                    dt: settings.frame_dt,
                    beta,
                });
            }
        }
        let grid = GridSpec::covering(settings.domain_min, settings.domain_max, settings.cell_size);
        let emitters = emitters
            .into_iter()
            .map(|spec| EmitterState { rng: SplitMix64::new(mix(spec.seed)), spec, owed: 0.0, burst_done: false })
            .collect();
        Ok(Self {
            settings,
            grid,
            band_rows: grid.rows.div_ceil(PAIR_BANDS).max(1),
            front: ParticleBuffer::default(),
            sorted: ParticleBuffer::default(),
            next: ParticleBuffer::default(),
            spawned: ParticleBuffer::default(),
            emitters,
            next_id: 0,
            time: 0.0,
            cell_start: Vec::new(),
            bins: MultiCellBins::default(),
            push_x: Vec::new(),
            push_y: Vec::new(),
            dead: Vec::new(),
            last: StepStats::default(),
        })
    }

    pub fn settings(&self) -> &ParticleSettings {
        &self.settings
    }

    pub fn grid(&self) -> &GridSpec {
        &self.grid
    }

    /// The last finished frame (the front buffer).
    pub fn front(&self) -> &ParticleBuffer {
        &self.front
    }

    /// Statistics of the last step.
    pub fn last_stats(&self) -> StepStats {
        self.last
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Adds particles directly (tests, scripted placements); they join at the next step. A
    /// particle outside the validated ranges is still simulated: callers own their values.
    pub fn insert(&mut self, position: Vec2, velocity: Vec2, radius: f32, mass: f32, coin: bool) -> u32 {
        let id = self.next_id;
        self.next_id = self.next_id.wrapping_add(1);
        self.spawned.push(position, velocity * self.settings.frame_dt, radius, mass, f32::INFINITY, id, coin);
        id
    }

    /// Advances one fixed frame. Never fails.
    ///
    /// The passes (digest §8.7): (1) the emitters append to a small spawn buffer; (2) a stable
    /// counting sort by the cell each particle ended the last step in moves the front and the
    /// spawned particles into cell order in one scatter; (3)-(4) each particle meets the forward
    /// half of its 3x3 neighbourhood as two contiguous ranges of the sorted arrays, each pair
    /// once, the push added to one side and subtracted from the other; (5)-(6) integration,
    /// terrain and compaction in one pass that writes the survivors, in order, into the next
    /// front and computes their cells for the next sort.
    ///
    /// `field` must be the same every step (the terrain is static): a particle keeps a lower
    /// bound on its clearance from the last sample and skips sampling while it moves less.
    pub fn step(&mut self, frame: &ParticleFrame, field: &(impl SignedDistance + ?Sized)) -> StepStats {
        let spawned = self.emit();
        self.sort();
        let repulsion = self.repulsion();
        let totals = self.integrate(frame, field, repulsion);
        std::mem::swap(&mut self.front, &mut self.next);
        let stats = StepStats {
            spawned,
            died: totals.died,
            alive: self.front.len(),
            terrain_contacts: totals.contacts,
            max_penetration: totals.penetration,
            truncated_sweeps: totals.truncated,
            field_samples: totals.samples,
            non_finite: totals.non_finite,
            max_speed: totals.speed,
        };
        self.time += f64::from(self.settings.frame_dt);
        self.last = stats;
        stats
    }

    /// Step (1): append what the emitters owe this frame, deterministically.
    fn emit(&mut self) -> usize {
        let dt = f64::from(self.settings.frame_dt);
        let time = self.time;
        let room = self.settings.capacity.saturating_sub(self.front.len() + self.spawned.len());
        let mut spawned = 0;
        let mut room_left = room;
        let h = self.settings.frame_dt;
        for emitter in &mut self.emitters {
            let spec = &emitter.spec;
            let active_from = f64::from(spec.start);
            let active_to = f64::from(spec.stop);
            let mut count = 0usize;
            if !emitter.burst_done && time + dt > active_from {
                count += spec.burst as usize;
                emitter.burst_done = true;
            }
            let overlap = (time + dt).min(active_to) - time.max(active_from);
            if overlap > 0.0 {
                emitter.owed += f64::from(spec.rate) * overlap;
                let whole = emitter.owed.floor();
                emitter.owed -= whole;
                count += whole as usize;
            }
            for _ in 0..count.min(room_left) {
                let rng = &mut emitter.rng;
                let offset = disc_point(rng) * spec.spread;
                let velocity = spec.velocity + disc_point(rng) * spec.velocity_spread;
                let radius = spec.radius[0] + (spec.radius[1] - spec.radius[0]) * rng.next_f32();
                let lifetime = if spec.lifetime[1].is_finite() {
                    spec.lifetime[0] + (spec.lifetime[1] - spec.lifetime[0]) * rng.next_f32()
                } else {
                    f32::INFINITY
                };
                let id = self.next_id;
                self.next_id = self.next_id.wrapping_add(1);
                self.spawned.push(spec.position + offset, velocity * h, radius, spec.mass, lifetime, id, spec.coin);
                spawned += 1;
            }
            room_left = room_left.saturating_sub(count);
        }
        spawned
    }

    /// Step (2): the front and the newly spawned particles into `sorted`: in cell order by a
    /// stable counting sort on the cells the last integration stored (sort and gather), or as
    /// they are (multi-cell).
    fn sort(&mut self) {
        let grid = self.grid;
        let Self { front, spawned, sorted, cell_start, .. } = self;
        for index in 0..spawned.len() {
            let (column, row) = grid.cell_of(spawned.position(index));
            spawned.cell[index] = grid.index(column, row) as u32;
        }
        sorted.set_len(front.len() + spawned.len());
        let mut out = sorted.slices();
        match self.settings.binning {
            Binning::SortGather => {
                counting_sort(grid.cell_count(), &[&front.cell, &spawned.cell], cell_start, |part, index, slot| {
                    out.copy_from(slot, if part == 0 { front } else { spawned }, index);
                });
            }
            Binning::MultiCell => {
                let (mut into_front, mut into_spawned) = out.split_at(front.len());
                for (out, source) in [(&mut into_front, &*front), (&mut into_spawned, &*spawned)] {
                    out.x.copy_from_slice(&source.x);
                    out.y.copy_from_slice(&source.y);
                    out.previous_x.copy_from_slice(&source.previous_x);
                    out.previous_y.copy_from_slice(&source.previous_y);
                    out.radius.copy_from_slice(&source.radius);
                    out.inverse_mass.copy_from_slice(&source.inverse_mass);
                    out.age.copy_from_slice(&source.age);
                    out.lifetime.copy_from_slice(&source.lifetime);
                    out.id.copy_from_slice(&source.id);
                    out.coin.copy_from_slice(&source.coin);
                    out.cell.copy_from_slice(&source.cell);
                    out.clearance.copy_from_slice(&source.clearance);
                }
            }
        }
        spawned.clear();
    }

    /// Steps (3) and (4): the repulsion displacement of every sorted particle before its inverse
    /// mass, into `push_x`, `push_y`. False when there is no repulsion at all.
    fn repulsion(&mut self) -> bool {
        let count = self.sorted.len();
        let stiffness = self.settings.repulsion_stiffness;
        let damping = self.settings.contact_damping;
        if (stiffness == 0.0 && damping == 0.0) || count < 2 {
            return false;
        }
        for sums in [&mut self.push_x, &mut self.push_y] {
            sums.clear();
            sums.resize(count, 0.0);
        }
        let h = self.settings.frame_dt;
        let gains = ContactGains { stiffness: stiffness * h * h, damping: damping * h };
        let Self { grid, sorted, cell_start, bins, push_x, push_y, band_rows, .. } = self;
        let (grid, sorted, band_rows) = (&*grid, &*sorted, *band_rows);
        match self.settings.binning {
            Binning::SortGather => {
                // Bands of rows: a band writes its own particles and the row below it, so bands
                // of one parity never overlap. Even bands run first, then odd ones; the order
                // of every sum is fixed by the bands alone, whatever runs them.
                let columns = grid.columns as usize;
                let bands = grid.rows.div_ceil(band_rows);
                for parity in 0..2 {
                    let mut jobs = Vec::new();
                    let (mut rest_x, mut rest_y) = (&mut push_x[..], &mut push_y[..]);
                    let mut consumed = 0;
                    for band in (parity..bands).step_by(2) {
                        let rows = band * band_rows..((band + 1) * band_rows).min(grid.rows);
                        let low = cell_start[rows.start as usize * columns] as usize;
                        let high = cell_start[(rows.end + 1).min(grid.rows) as usize * columns] as usize;
                        let (_, tail_x) = std::mem::take(&mut rest_x).split_at_mut(low - consumed);
                        let (_, tail_y) = std::mem::take(&mut rest_y).split_at_mut(low - consumed);
                        let (out_x, tail_x) = tail_x.split_at_mut(high - low);
                        let (out_y, tail_y) = tail_y.split_at_mut(high - low);
                        (rest_x, rest_y, consumed) = (tail_x, tail_y, high);
                        jobs.push((rows, low, out_x, out_y));
                    }
                    jobs.into_par_iter().for_each(|(rows, base, out_x, out_y)| {
                        band_pairs(grid, cell_start, sorted, rows, base, out_x, out_y, gains);
                    });
                }
            }
            Binning::MultiCell => {
                bins.build(grid, &sorted.x, &sorted.y, &sorted.radius);
                let bins = &*bins;
                let contributions: Vec<Vec<(u32, Vec2)>> = bins
                    .busy_cells
                    .par_chunks(256)
                    .map(|cells| {
                        let mut out = Vec::new();
                        for &cell in cells {
                            bins.for_each_owned_pair(grid, cell, &sorted.x, &sorted.y, &sorted.radius, |a, b| {
                                if let Some((push, damp)) = pair_push(sorted, a, b) {
                                    let total = push * gains.stiffness + damp * gains.damping;
                                    out.push((a as u32, total));
                                    out.push((b as u32, -total));
                                }
                            });
                        }
                        out
                    })
                    .collect();
                for (index, total) in contributions.iter().flatten() {
                    push_x[*index as usize] += total.x;
                    push_y[*index as usize] += total.y;
                }
            }
        }
        true
    }

    /// Steps (5) and (6): Verlet with drag toward the wind, gravity and repulsion, the speed
    /// clamp, the terrain and the domain; aging and compaction. The deletion flags come first
    /// (one cheap pass over ages), so every chunk knows where its survivors go and writes them,
    /// in order, straight into the next front; the rare particle that turns non-finite is
    /// removed by a stable compaction afterwards.
    fn integrate(
        &mut self,
        frame: &ParticleFrame,
        field: &(impl SignedDistance + ?Sized),
        repulsion: bool,
    ) -> StepTotals {
        let settings = &self.settings;
        let grid = self.grid;
        let h = settings.frame_dt;
        let count = self.sorted.len();
        let Self { sorted, next, dead, push_x, push_y, .. } = self;
        let sorted = &*sorted;
        dead.clear();
        dead.resize(count, false);
        let survivors: Vec<usize> = dead
            .par_chunks_mut(CHUNK)
            .zip(sorted.age.par_chunks(CHUNK).zip(sorted.lifetime.par_chunks(CHUNK)))
            .map(|(flags, (age, lifetime))| {
                let mut alive = 0;
                for ((flag, &age), &lifetime) in flags.iter_mut().zip(age).zip(lifetime) {
                    *flag = age + h >= lifetime;
                    alive += usize::from(!*flag);
                }
                alive
            })
            .collect();
        next.set_len(survivors.iter().sum());
        let mut outputs = Vec::with_capacity(survivors.len());
        let mut rest = next.slices();
        for &alive in &survivors {
            let (mine, tail) = rest.split_at(alive);
            outputs.push(mine);
            rest = tail;
        }
        let motion = Motion {
            keep: (-settings.drag * h).exp(),
            wind_step: frame.wind * h,
            gravity_step: frame.gravity * h * h,
            max_step: settings.max_speed * h,
            skin: 0.1 * field.normal_step(),
        };
        let (dead, push_x, push_y) = (&*dead, &*push_x, &*push_y);
        let totals = outputs
            .into_par_iter()
            .enumerate()
            .map(|(chunk, mut out)| {
                let mut totals = StepTotals::default();
                let mut slot = 0;
                for index in chunk * CHUNK..((chunk + 1) * CHUNK).min(count) {
                    if dead[index] {
                        totals.died += 1;
                        continue;
                    }
                    let push = if repulsion { Vec2::new(push_x[index], push_y[index]) } else { Vec2::ZERO };
                    integrate_one(settings, &grid, &motion, field, sorted, index, push, &mut out, slot, &mut totals);
                    slot += 1;
                }
                totals
            })
            .reduce(StepTotals::default, StepTotals::merge);
        if totals.non_finite > 0 {
            let broken: Vec<bool> = (0..next.len())
                .map(|index| {
                    !(next.x[index].is_finite()
                        && next.y[index].is_finite()
                        && next.previous_x[index].is_finite()
                        && next.previous_y[index].is_finite())
                })
                .collect();
            next.compact(&broken);
        }
        StepTotals { died: totals.died + totals.non_finite, ..totals }
    }

    /// Feeds the front buffer's exact state to a hasher.
    pub fn hash_state<H: std::hash::Hasher>(&self, hasher: &mut H) {
        self.front.hash_state(hasher);
    }
}

/// The per-frame constants of the integration.
#[derive(Debug, Clone, Copy)]
struct Motion {
    /// Fraction of the velocity relative to the wind kept over one step (`exp(-drag h)`).
    keep: f32,
    wind_step: Vec2,
    gravity_step: Vec2,
    max_step: f32,
    /// The sweep's skin: a particle whose clearance exceeds its step by more may skip the field.
    skin: f32,
}

/// What the integration counted; merged over chunks (sums, maxima: order-independent).
#[derive(Debug, Clone, Copy, Default)]
struct StepTotals {
    died: usize,
    contacts: usize,
    penetration: f32,
    truncated: usize,
    samples: usize,
    non_finite: usize,
    speed: f32,
}

impl StepTotals {
    fn merge(self, other: Self) -> Self {
        Self {
            died: self.died + other.died,
            contacts: self.contacts + other.contacts,
            penetration: self.penetration.max(other.penetration),
            truncated: self.truncated + other.truncated,
            samples: self.samples + other.samples,
            non_finite: self.non_finite + other.non_finite,
            speed: self.speed.max(other.speed),
        }
    }
}

/// Integrates sorted particle `index` and writes it to `slot` of `out`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn integrate_one(
    settings: &ParticleSettings,
    grid: &GridSpec,
    motion: &Motion,
    field: &(impl SignedDistance + ?Sized),
    sorted: &ParticleBuffer,
    index: usize,
    push: Vec2,
    out: &mut BufferSlices<'_>,
    slot: usize,
    totals: &mut StepTotals,
) {
    let h = settings.frame_dt;
    let radius = sorted.radius[index];
    let inverse_mass = sorted.inverse_mass[index];
    let position = Vec2::new(sorted.x[index], sorted.y[index]);
    let step = position - Vec2::new(sorted.previous_x[index], sorted.previous_y[index]);
    let step = motion.wind_step + (step - motion.wind_step) * motion.keep;
    let mut step = step + motion.gravity_step + push * inverse_mass;
    let mut travel = step.length();
    if travel > motion.max_step {
        step *= motion.max_step / travel;
        travel = motion.max_step;
    }
    let target = position + step;
    let clearance = sorted.clearance[index];
    let outcome = match settings.terrain {
        TerrainCollision::Off => free_move(target, 0.0),
        // Farther from any surface than this step reaches: nothing to sample. Each coasting step
        // also gives up a little for the rounding of `position + step`.
        _ if clearance > travel + motion.skin => {
            free_move(target, clearance - travel - 1e-6 * (position.x.abs() + position.y.abs() + 1.0))
        }
        TerrainCollision::Swept => sweep(field, position, target, radius),
        TerrainCollision::Projection => project_once(field, target, radius),
    };
    let mut next = outcome.position;
    let mut velocity = next - position;
    if let Some(normal) = outcome.contact {
        totals.contacts += 1;
        let normal_part = step.dot(normal);
        let tangent = velocity - normal * velocity.dot(normal);
        velocity = tangent * (1.0 - settings.friction);
        if normal_part < 0.0 {
            velocity -= normal * (normal_part * settings.restitution);
        }
    }
    totals.penetration = totals.penetration.max(outcome.penetration);
    totals.truncated += usize::from(outcome.truncated);
    totals.samples += outcome.samples as usize;
    // The domain's walls: clamp inside and drop the outward velocity.
    let low = settings.domain_min + Vec2::splat(radius);
    let high = settings.domain_max - Vec2::splat(radius);
    let mut clearance = outcome.clearance;
    if next.x < low.x || next.x > high.x || next.y < low.y || next.y > high.y {
        let swept = next;
        if next.x < low.x || next.x > high.x {
            next.x = next.x.clamp(low.x, high.x.max(low.x));
            velocity.x = 0.0;
        }
        if next.y < low.y || next.y > high.y {
            next.y = next.y.clamp(low.y, high.y.max(low.y));
            velocity.y = 0.0;
        }
        clearance -= (next - swept).length();
    }
    let previous = next - velocity;
    let finite = next.is_finite() && previous.is_finite();
    totals.non_finite += usize::from(!finite);
    if finite {
        totals.speed = totals.speed.max(velocity.length() / h);
    }
    let (column, row) = grid.cell_of(next);
    out.x[slot] = next.x;
    out.y[slot] = next.y;
    out.previous_x[slot] = previous.x;
    out.previous_y[slot] = previous.y;
    out.radius[slot] = radius;
    out.inverse_mass[slot] = inverse_mass;
    out.age[slot] = sorted.age[index] + h;
    out.lifetime[slot] = sorted.lifetime[index];
    out.id[slot] = sorted.id[index];
    out.coin[slot] = sorted.coin[index];
    out.cell[slot] = grid.index(column, row) as u32;
    out.clearance[slot] = clearance.max(0.0);
}

/// A move that met nothing, keeping `clearance`.
#[inline(always)]
fn free_move(target: Vec2, clearance: f32) -> Sweep {
    Sweep { position: target, contact: None, penetration: 0.0, samples: 0, truncated: false, clearance }
}

/// The gains that turn a contact's push and damping terms into a displacement (before the
/// inverse mass): `k h^2` and `c h`.
#[derive(Debug, Clone, Copy)]
struct ContactGains {
    stiffness: f32,
    damping: f32,
}

/// The pair phase of one band of grid rows: every sorted particle of the band against the
/// forward half of its neighbourhood (see [`forward_ranges`]). `out_x`, `out_y` cover the
/// band's particles and the row below it, from sorted slot `base`.
#[allow(clippy::too_many_arguments)]
fn band_pairs(
    grid: &GridSpec,
    cell_start: &[u32],
    sorted: &ParticleBuffer,
    rows: std::ops::Range<u32>,
    base: usize,
    out_x: &mut [f32],
    out_y: &mut [f32],
    gains: ContactGains,
) {
    let columns = grid.columns;
    for row in rows {
        let row_base = row * columns;
        let first = cell_start[row_base as usize] as usize;
        let last = cell_start[(row_base + columns) as usize] as usize;
        for index in first..last {
            let column = sorted.cell[index] - row_base;
            let (xi, yi, ri) = (sorted.x[index], sorted.y[index], sorted.radius[index]);
            let (sxi, syi) = (xi - sorted.previous_x[index], yi - sorted.previous_y[index]);
            let (mut sum_x, mut sum_y) = (0.0_f32, 0.0_f32);
            for range in forward_ranges(grid, cell_start, column, row, index) {
                let start = range.start;
                let candidates =
                    sorted.x[range.clone()].iter().zip(&sorted.y[range.clone()]).zip(&sorted.radius[range]);
                for (offset, ((&xj, &yj), &rj)) in candidates.enumerate() {
                    let (dx, dy) = (xi - xj, yi - yj);
                    let distance_squared = dx * dx + dy * dy;
                    let reach = ri + rj;
                    if distance_squared < reach * reach {
                        let other = start + offset;
                        let (tx, ty) = if distance_squared > COINCIDENT_DISTANCE * COINCIDENT_DISTANCE {
                            // The push `(reach - d) / d * delta` and the damping of the relative
                            // normal step `((s_j - s_i) . delta) / d^2 * delta`.
                            let inverse = 1.0 / distance_squared.sqrt();
                            let relative = ((xj - sorted.previous_x[other] - sxi) * dx
                                + (yj - sorted.previous_y[other] - syi) * dy)
                                * (inverse * inverse);
                            let factor = (reach * inverse - 1.0) * gains.stiffness + relative * gains.damping;
                            (dx * factor, dy * factor)
                        } else {
                            let push =
                                tie_break_direction(sorted.id[index], sorted.id[other]) * (reach * gains.stiffness);
                            (push.x, push.y)
                        };
                        sum_x += tx;
                        sum_y += ty;
                        out_x[other - base] -= tx;
                        out_y[other - base] -= ty;
                    }
                }
            }
            out_x[index - base] += sum_x;
            out_y[index - base] += sum_y;
        }
    }
}

/// A uniform point in the unit disc (rejection sampling: exact and deterministic).
fn disc_point(rng: &mut SplitMix64) -> Vec2 {
    loop {
        let point = Vec2::new(rng.next_f32() * 2.0 - 1.0, rng.next_f32() * 2.0 - 1.0);
        if point.length_squared() <= 1.0 {
            return point;
        }
    }
}

/// A unit direction for a coincident pair, the same for `(a, b)` and `(b, a)`, pointing from
/// the lower id to the higher.
#[inline]
pub fn tie_break_direction(id_a: u32, id_b: u32) -> Vec2 {
    let (low, high) = (id_a.min(id_b), id_a.max(id_b));
    let angle =
        (mix((u64::from(low) << 32) | u64::from(high)) >> 40) as f32 * (std::f32::consts::TAU / (1u64 << 24) as f32);
    let direction = Vec2::from_angle(angle);
    if id_a <= id_b { -direction } else { direction }
}

/// The push on `a` from `b`, `(r_a + r_b - d) n` with `n` from `b` to `a`, and the projection of
/// their relative step on `n` (`((s_b - s_a) . n) n`, for the damping); `None` when apart.
#[inline]
fn pair_push(buffer: &ParticleBuffer, a: usize, b: usize) -> Option<(Vec2, Vec2)> {
    let delta = buffer.position(a) - buffer.position(b);
    let reach = buffer.radius[a] + buffer.radius[b];
    let distance_squared = delta.length_squared();
    if distance_squared >= reach * reach {
        return None;
    }
    if distance_squared <= COINCIDENT_DISTANCE * COINCIDENT_DISTANCE {
        return Some((tie_break_direction(buffer.id[a], buffer.id[b]) * reach, Vec2::ZERO));
    }
    let distance = distance_squared.sqrt();
    let step_a = Vec2::new(buffer.x[a] - buffer.previous_x[a], buffer.y[a] - buffer.previous_y[a]);
    let step_b = Vec2::new(buffer.x[b] - buffer.previous_x[b], buffer.y[b] - buffer.previous_y[b]);
    let relative = (step_b - step_a).dot(delta) / distance_squared;
    Some((delta * ((reach - distance) / distance), delta * relative))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::check::cases::CaseReport;
    use crate::check::cases::particles as cases;
    use crate::sim::field::{Disc, HalfPlane, NoTerrain, SolidBox, Union};

    fn assert_passes(report: &CaseReport) {
        assert!(report.passed, "{report}");
    }

    fn settings() -> ParticleSettings {
        ParticleSettings { domain_max: Vec2::new(128.0, 64.0), ..ParticleSettings::default() }
    }

    /// The repulsion displacement of every particle by testing all pairs: the reference.
    fn repulsion_reference(buffer: &ParticleBuffer, settings: &ParticleSettings) -> Vec<Vec2> {
        let h = settings.frame_dt;
        (0..buffer.len())
            .map(|a| {
                let mut total = Vec2::ZERO;
                for b in (0..buffer.len()).filter(|&b| b != a) {
                    if let Some((push, damp)) = pair_push(buffer, a, b) {
                        total += push * (settings.repulsion_stiffness * h * h) + damp * (settings.contact_damping * h);
                    }
                }
                total * buffer.inverse_mass[a]
            })
            .collect()
    }

    #[test]
    fn both_binnings_push_every_particle_as_the_brute_force_sum_does() {
        let mut rng = SplitMix64::new(5);
        for binning in [Binning::SortGather, Binning::MultiCell] {
            let settings = ParticleSettings {
                binning,
                repulsion_stiffness: cases::stiffness_for_kappa(0.3, 1.0, 1.0 / 60.0),
                contact_damping: 0.1 * 60.0,
                terrain: TerrainCollision::Off,
                max_speed: 1e6,
                domain_min: Vec2::splat(-10.0),
                domain_max: Vec2::new(50.0, 40.0),
                ..settings()
            };
            let mut system = ParticleSystem::new(settings.clone(), Vec::new()).expect("valid settings");
            let mut start = ParticleBuffer::default();
            for id in 0..600 {
                let position = Vec2::new(1.0 + rng.next_f32() * 38.0, 1.0 + rng.next_f32() * 28.0);
                let velocity = Vec2::new(rng.next_f32() - 0.5, rng.next_f32() - 0.5) * 3.0;
                let radius = 0.3 + 0.7 * rng.next_f32();
                let mass = 1.0 + rng.next_f32();
                system.insert(position, velocity, radius, mass, false);
                start.push(position, velocity * settings.frame_dt, radius, mass, f32::INFINITY, id, false);
            }
            let expected = repulsion_reference(&start, &settings);
            system.step(&ParticleFrame { gravity: Vec2::ZERO, wind: Vec2::ZERO }, &NoTerrain);
            let front = system.front();
            let mut worst = 0.0_f32;
            for index in 0..front.len() {
                let id = front.id[index] as usize;
                let inertial = start.position(id) * 2.0 - Vec2::new(start.previous_x[id], start.previous_y[id]);
                let pushed = front.position(index) - inertial;
                worst = worst.max((pushed - expected[id]).length());
            }
            assert!(worst < 1e-5, "{binning:?}: largest difference {worst}");
        }
    }

    #[test]
    fn a_hundred_coincident_particles_separate_within_sixty_frames() {
        assert_passes(&cases::coincident_particles_separate(&settings()));
    }

    #[test]
    fn the_tie_break_direction_is_antisymmetric_and_unit() {
        for (a, b) in [(0, 1), (7, 3), (100, 1_000_000)] {
            let forward = tie_break_direction(a, b);
            assert_eq!(forward, -tie_break_direction(b, a));
            assert!((forward.length() - 1.0).abs() < 1e-6);
        }
    }

    #[test]
    fn repulsion_beyond_kappa_point_three_is_refused_by_name_and_a_pile_settles() {
        let too_stiff =
            ParticleSettings { repulsion_stiffness: cases::stiffness_for_kappa(0.5, 2.0, 1.0 / 60.0), ..settings() };
        let emitter = EmitterSpec { mass: 2.0, ..EmitterSpec::default() };
        let error = ParticleSystem::new(too_stiff, vec![emitter]).expect_err("kappa 0.5 must be refused");
        assert!(matches!(error, ParticleError::RepulsionTooStiff { .. }), "{error}");
        assert!(error.to_string().contains("kappa"), "{error}");
        assert_passes(&cases::pile_settles(&settings()));
    }

    #[test]
    fn swept_collision_never_ends_inside_an_exact_field() {
        let floor = HalfPlane { point: Vec2::new(0.0, 50.0), outward: Vec2::new(0.0, -1.0) };
        let boulder = Disc { centre: Vec2::new(30.0, 30.0), radius: 6.0 };
        let post = SolidBox { min: Vec2::new(60.0, 20.0), max: Vec2::new(61.0, 50.0) };
        let terrain = Union(Union(floor, boulder), post);
        let mut rng = SplitMix64::new(17);
        let mut worst = 0.0_f32;
        for _ in 0..20_000 {
            let radius = 0.25 + rng.next_f32();
            let start = Vec2::new(rng.next_f32() * 90.0, rng.next_f32() * 48.0);
            if terrain.distance(start) > -radius {
                continue;
            }
            let end = start + Vec2::from_angle(rng.next_f32() * std::f32::consts::TAU) * (rng.next_f32() * 8.0);
            let outcome = sweep(&terrain, start, end, radius);
            worst = worst.max(radius + terrain.distance(outcome.position));
        }
        // The texel of these exact fields is 1 world unit: smooth surfaces allow 0.01 texel.
        assert!(worst <= 0.01, "deepest end {worst}");
    }

    #[test]
    fn plain_projection_tunnels_exactly_when_the_step_reaches_half_the_wall_plus_the_radius() {
        for (wall, radius) in [(1.0_f32, 0.5_f32), (2.0, 0.25), (4.0, 1.0)] {
            let solid = SolidBox { min: Vec2::new(-wall / 2.0, -100.0), max: Vec2::new(wall / 2.0, 100.0) };
            let start = Vec2::new(-wall / 2.0 - radius, 0.0);
            let threshold = wall / 2.0 + radius;
            let through = |step: f32| project_once(&solid, start + Vec2::new(step, 0.0), radius).position.x > 0.0;
            assert!(!through(threshold * 0.99), "wall {wall}, r {radius}");
            assert!(through(threshold * 1.01), "wall {wall}, r {radius}");
            assert!(sweep(&solid, start, start + Vec2::new(threshold * 1.01, 0.0), radius).position.x < 0.0);
        }
    }

    #[test]
    fn ten_thousand_shots_at_the_speed_limit_never_cross_a_thin_wall() {
        for wall in [0.25, 0.5, 1.0] {
            let report = cases::thin_wall_shots(&settings(), wall, 10_000);
            assert_passes(&report);
            assert!(report.get("tunnelled_plain_projection").expect("measured") > 0.0 || wall >= 1.0);
        }
    }

    #[test]
    fn a_resting_particle_slides_along_the_floor() {
        let floor = HalfPlane { point: Vec2::new(0.0, 50.0), outward: Vec2::new(0.0, -1.0) };
        let start = Vec2::new(10.0, 49.5);
        let outcome = sweep(&floor, start, start + Vec2::new(1.0, 0.2), 0.5);
        assert!((outcome.position.x - 11.0).abs() < 1e-4, "{outcome:?}");
        assert!(outcome.position.y <= 49.5 + 1e-5, "{outcome:?}");
    }

    #[test]
    fn no_particle_exceeds_the_speed_limit_or_leaves_the_domain() {
        let settings = ParticleSettings { max_speed: 20.0, ..settings() };
        let emitter = EmitterSpec {
            position: Vec2::new(64.0, 32.0),
            rate: 3000.0,
            velocity: Vec2::new(100.0, -40.0),
            velocity_spread: 80.0,
            ..EmitterSpec::default()
        };
        let mut system = ParticleSystem::new(settings.clone(), vec![emitter]).expect("valid");
        for _ in 0..120 {
            let stats = system.step(&ParticleFrame { gravity: cases::GRAVITY, wind: Vec2::ZERO }, &NoTerrain);
            assert!(stats.max_speed <= 20.0 * 1.0001, "{stats:?}");
            let front = system.front();
            for index in 0..front.len() {
                let p = front.position(index);
                assert!(p.x >= 0.0 && p.y >= 0.0 && p.x <= 128.0 && p.y <= 64.0, "{p}");
            }
        }
    }

    #[test]
    fn emitters_spawn_their_rate_and_burst_and_respect_capacity() {
        let emitter = EmitterSpec { rate: 1000.0, burst: 50, lifetime: [0.5, 0.5], ..EmitterSpec::default() };
        let settings =
            ParticleSettings { domain_min: Vec2::splat(-100.0), domain_max: Vec2::splat(100.0), ..settings() };
        let mut system = ParticleSystem::new(settings.clone(), vec![emitter.clone()]).expect("valid");
        let mut spawned = 0;
        for _ in 0..60 {
            spawned += system.step(&ParticleFrame { gravity: Vec2::ZERO, wind: Vec2::ZERO }, &NoTerrain).spawned;
        }
        assert_eq!(spawned, 1050);
        // Lifetime 0.5 s at 1000/s: about 500 alive (the burst died long ago).
        // (29 or 30 frames' worth, depending on how the f32 ages round.)
        assert!((480..=505).contains(&system.front().len()), "{}", system.front().len());
        let small = ParticleSettings { capacity: 100, ..settings };
        let mut system = ParticleSystem::new(small, vec![emitter]).expect("valid");
        for _ in 0..60 {
            system.step(&ParticleFrame { gravity: Vec2::ZERO, wind: Vec2::ZERO }, &NoTerrain);
            assert!(system.front().len() <= 100);
        }
    }

    #[test]
    fn compaction_keeps_the_live_particles_in_order_at_zero_and_full_death() {
        assert_passes(&cases::compaction_extremes());
    }

    #[test]
    fn dense_packing_stays_finite_and_inside() {
        assert_passes(&cases::dense_packing(&settings(), 3000));
    }

    #[test]
    fn a_million_particles_stay_finite_and_inside_the_domain() {
        assert_passes(&cases::stress(&ParticleSettings::default(), 1_000_000, 2));
    }

    #[test]
    fn the_state_hash_is_the_same_at_one_and_two_threads() {
        let settings = ParticleSettings {
            repulsion_stiffness: cases::stiffness_for_kappa(0.3, 1.0, 1.0 / 60.0),
            contact_damping: 6.0,
            ..settings()
        };
        let emitters = vec![EmitterSpec {
            position: Vec2::new(64.0, 10.0),
            spread: 5.0,
            rate: 3000.0,
            velocity: Vec2::new(3.0, 0.0),
            velocity_spread: 5.0,
            radius: [0.5, 1.0],
            lifetime: [1.0, 3.0],
            ..EmitterSpec::default()
        }];
        let floor = HalfPlane { point: Vec2::new(0.0, 50.0), outward: Vec2::new(0.0, -1.0) };
        assert_passes(&cases::same_hash_at_one_and_two_threads(&settings, &emitters, &floor, 90));
    }

    #[test]
    fn bad_parameters_are_refused_with_a_named_error() {
        let nan = ParticleSettings { max_speed: f32::NAN, ..settings() };
        assert!(matches!(
            ParticleSystem::new(nan, Vec::new()),
            Err(ParticleError::BadParameter { what: "max_speed", .. })
        ));
        let big = EmitterSpec { radius: [0.5, 1.5], ..EmitterSpec::default() };
        assert!(matches!(ParticleSystem::new(settings(), vec![big]), Err(ParticleError::CellTooSmall { .. })));
        let negative = EmitterSpec { mass: -1.0, ..EmitterSpec::default() };
        assert!(matches!(
            ParticleSystem::new(settings(), vec![negative]),
            Err(ParticleError::BadEmitter { emitter: 0, what: "mass", .. })
        ));
    }
}
