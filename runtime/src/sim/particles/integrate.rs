//! Steps (5) and (6) of the frame: position Verlet with drag toward the wind, gravity and the
//! repulsion, the speed clamp, the terrain and the domain; then aging and compaction into the
//! next front buffer.

use glam::Vec2;
use rayon::prelude::*;

use super::buffer::{BufferSlices, ParticleBuffer};
use super::collision::{free_move, project_once, sweep};
use super::settings::{ParticleFrame, ParticleSettings, TerrainCollision};
use crate::sim::field::SignedDistance;
use crate::sim::grid::CellKey;

/// Particles per parallel job.
const CHUNK: usize = 4096;

/// Steps (5) and (6): Verlet with drag toward the wind, gravity and repulsion, the speed
/// clamp, the terrain and the domain; aging and compaction. The deletion flags come first
/// (one cheap pass over ages), so every chunk knows where its survivors go and writes them,
/// in order, straight into the next front; the rare particle that turns non-finite is
/// removed by a stable compaction afterwards.
#[allow(clippy::too_many_arguments)]
pub(super) fn integrate(
    settings: &ParticleSettings,
    grid: &impl CellKey,
    frame: &ParticleFrame,
    field: &(impl SignedDistance + ?Sized),
    sorted: &ParticleBuffer,
    push: Option<(&[f32], &[f32])>,
    dead: &mut Vec<bool>,
    next: &mut ParticleBuffer,
) -> StepTotals {
    let h = settings.frame_dt;
    let count = sorted.len();
    dead.clear();
    dead.resize(count, false);
    // One serial pass (a parallel one costs a barrier more than it saves at these sizes).
    let survivors: Vec<usize> = dead
        .chunks_mut(CHUNK)
        .zip(sorted.age.chunks(CHUNK).zip(sorted.lifetime.chunks(CHUNK)))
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
    let dead = &*dead;
    let totals = outputs
        .into_par_iter()
        .enumerate()
        .map(|(chunk, mut out)| {
            let mut totals = StepTotals::default();
            let mut slot = 0;
            let range = chunk * CHUNK..((chunk + 1) * CHUNK).min(count);
            // What the step does not change, copied array by array, run by run of survivors.
            let runs = survivor_runs(range.start, &dead[range.clone()]);
            copy_survivors(out.radius, &sorted.radius, &runs);
            copy_survivors(out.inverse_mass, &sorted.inverse_mass, &runs);
            copy_survivors(out.lifetime, &sorted.lifetime, &runs);
            copy_survivors(out.id, &sorted.id, &runs);
            copy_survivors(out.coin, &sorted.coin, &runs);
            copy_survivors(out.age, &sorted.age, &runs);
            for age in out.age.iter_mut() {
                *age += h;
            }
            let input = ChunkInput::new(sorted, push, dead, range);
            for local in 0..input.len {
                if input.dead[local] {
                    totals.died += 1;
                    continue;
                }
                integrate_one(settings, grid, &motion, field, &input, local, &mut out, slot, &mut totals);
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
    StepTotals { died: totals.died + totals.non_finite, speed: totals.speed.sqrt() / h, ..totals }
}

/// The index ranges of the survivors among particles `first..` flagged by `dead`.
fn survivor_runs(first: usize, dead: &[bool]) -> Vec<std::ops::Range<usize>> {
    let mut runs = Vec::new();
    let mut start = 0;
    for (index, _) in dead.iter().enumerate().filter(|(_, dead)| **dead) {
        if index > start {
            runs.push(first + start..first + index);
        }
        start = index + 1;
    }
    if dead.len() > start {
        runs.push(first + start..first + dead.len());
    }
    runs
}

/// The `runs` of `source`, one after another, into `target` (exactly as long as they are).
fn copy_survivors<T: Copy>(target: &mut [T], source: &[T], runs: &[std::ops::Range<usize>]) {
    let mut written = 0;
    for run in runs {
        target[written..written + run.len()].copy_from_slice(&source[run.clone()]);
        written += run.len();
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
pub(super) struct StepTotals {
    pub(super) died: usize,
    pub(super) contacts: usize,
    pub(super) penetration: f32,
    pub(super) truncated: usize,
    pub(super) samples: usize,
    pub(super) non_finite: usize,
    pub(super) speed: f32,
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

/// What the integration reads of one chunk of sorted particles, each array sliced to the chunk
/// (`len` long): indexing by the chunk's own index then needs no bounds checks and the loop
/// keeps the arrays' addresses in registers.
struct ChunkInput<'a> {
    len: usize,
    x: &'a [f32],
    y: &'a [f32],
    previous_x: &'a [f32],
    previous_y: &'a [f32],
    radius: &'a [f32],
    inverse_mass: &'a [f32],
    clearance: &'a [f32],
    push: Option<(&'a [f32], &'a [f32])>,
    dead: &'a [bool],
}

impl<'a> ChunkInput<'a> {
    fn new(
        sorted: &'a ParticleBuffer,
        push: Option<(&'a [f32], &'a [f32])>,
        dead: &'a [bool],
        range: std::ops::Range<usize>,
    ) -> Self {
        let len = range.len();
        let slice = |values: &'a [f32]| &values[range.start..][..len];
        Self {
            len,
            x: slice(&sorted.x),
            y: slice(&sorted.y),
            previous_x: slice(&sorted.previous_x),
            previous_y: slice(&sorted.previous_y),
            radius: slice(&sorted.radius),
            inverse_mass: slice(&sorted.inverse_mass),
            clearance: slice(&sorted.clearance),
            push: push.map(|(push_x, push_y)| (slice(push_x), slice(push_y))),
            dead: &dead[range.start..][..len],
        }
    }
}

/// Integrates chunk particle `index` and writes what moves (position, previous position, cell,
/// clearance) to `slot` of `out`.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn integrate_one(
    settings: &ParticleSettings,
    grid: &impl CellKey,
    motion: &Motion,
    field: &(impl SignedDistance + ?Sized),
    input: &ChunkInput<'_>,
    index: usize,
    out: &mut BufferSlices<'_>,
    slot: usize,
    totals: &mut StepTotals,
) {
    let radius = input.radius[index];
    let inverse_mass = input.inverse_mass[index];
    let position = Vec2::new(input.x[index], input.y[index]);
    let push = match input.push {
        Some((push_x, push_y)) => Vec2::new(push_x[index], push_y[index]),
        None => Vec2::ZERO,
    };
    let step = position - Vec2::new(input.previous_x[index], input.previous_y[index]);
    let step = motion.wind_step + (step - motion.wind_step) * motion.keep;
    let mut step = step + motion.gravity_step + push * inverse_mass;
    let mut travel = step.length();
    if travel > motion.max_step {
        step *= motion.max_step / travel;
        travel = motion.max_step;
    }
    let target = position + step;
    let clearance = input.clearance[index];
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
        // The squared step: one square root and division for the frame, not one per particle.
        totals.speed = totals.speed.max(velocity.length_squared());
    }
    out.x[slot] = next.x;
    out.y[slot] = next.y;
    out.previous_x[slot] = previous.x;
    out.previous_y[slot] = previous.y;
    out.cell[slot] = grid.key(next, radius);
    out.clearance[slot] = clearance.max(0.0);
}

#[cfg(test)]
mod tests {
    use glam::Vec2;

    use crate::check::cases::particles as cases;
    use crate::sim::field::NoTerrain;
    use crate::sim::particles::fixtures::{assert_passes, settings};
    use crate::sim::particles::{EmitterSpec, ParticleFrame, ParticleSettings, ParticleSystem};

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
    fn dense_packing_stays_finite_and_inside() {
        assert_passes(&cases::dense_packing(&settings(), 3000));
    }
}
