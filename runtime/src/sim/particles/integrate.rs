//! Steps (5) and (6) of the frame: position Verlet with drag toward the wind, gravity and the
//! repulsion, the speed clamp, the terrain and the domain; then aging and compaction into the
//! next front buffer.

use glam::Vec2;
use rayon::prelude::*;

use super::buffer::{Body, Life, ParticleBuffer};
use super::collision::{free_move, project_once, sweep};
use super::settings::{ParticleFrame, ParticleSettings, TerrainCollision};
use crate::sim::field::SignedDistance;
use crate::sim::grid::CellKey;

/// Particles per parallel job.
const CHUNK: usize = 4096;

/// Steps (5) and (6): Verlet with drag toward the wind, gravity and repulsion, the speed
/// clamp, the terrain and the domain; aging and compaction. The deletion flags come from the
/// sort (`dead`, per sorted particle), so every chunk knows where its survivors go and writes them,
/// in order, straight into the next front, each particle read and written once; the rare
/// particle that turns non-finite is removed by a stable compaction afterwards.
#[allow(clippy::too_many_arguments)]
pub(super) fn integrate(
    settings: &ParticleSettings,
    grid: &impl CellKey,
    frame: &ParticleFrame,
    field: &(impl SignedDistance + ?Sized),
    sorted: &ParticleBuffer,
    push: Option<&[Vec2]>,
    dead: &[bool],
    next: &mut ParticleBuffer,
) -> StepTotals {
    let h = settings.frame_dt;
    let count = sorted.len();
    let dead = &dead[..count];
    let survivors: Vec<usize> =
        dead.chunks(CHUNK).map(|flags| flags.iter().map(|&flag| usize::from(!flag)).sum()).collect();
    next.set_len(survivors.iter().sum());
    let mut outputs = Vec::with_capacity(survivors.len());
    let (mut rest_bodies, mut rest_lives) = (&mut next.bodies[..], &mut next.lives[..]);
    for &alive in &survivors {
        let (bodies, tail_bodies) = std::mem::take(&mut rest_bodies).split_at_mut(alive);
        let (lives, tail_lives) = std::mem::take(&mut rest_lives).split_at_mut(alive);
        outputs.push((bodies, lives));
        (rest_bodies, rest_lives) = (tail_bodies, tail_lives);
    }
    let motion = Motion::new(settings, frame, field);
    // One chunk per job (`with_max_len`): a thread descheduled mid-step holds one chunk, and the
    // other can take every chunk it has not started.
    let totals = outputs
        .into_par_iter()
        .with_max_len(1)
        .enumerate()
        .map(|(chunk, (out_bodies, out_lives))| {
            let mut totals = StepTotals::default();
            let range = chunk * CHUNK..((chunk + 1) * CHUNK).min(count);
            let bodies = &sorted.bodies[range.clone()];
            let lives = &sorted.lives[range.clone()];
            let flags = &dead[range.clone()];
            let mut outputs = out_bodies.iter_mut().zip(out_lives.iter_mut());
            for (local, (body, life)) in bodies.iter().zip(lives).enumerate() {
                if flags[local] {
                    totals.died += 1;
                    continue;
                }
                let push = match push {
                    Some(push) => push[range.start + local],
                    None => Vec2::ZERO,
                };
                let Some((out_body, out_life)) = outputs.next() else { break };
                *out_life = Life { age: life.age + h, ..*life };
                *out_body = integrate_one(settings, grid, &motion, field, body, push, &mut totals);
            }
            totals
        })
        .reduce(StepTotals::default, StepTotals::merge);
    if totals.non_finite > 0 {
        let broken: Vec<bool> = next
            .bodies
            .iter()
            .map(|body| !(body.x.is_finite() && body.y.is_finite() && body.previous().is_finite()))
            .collect();
        next.compact(&broken);
    }
    StepTotals { died: totals.died + totals.non_finite, speed: totals.speed.sqrt() / h, ..totals }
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

impl Motion {
    fn new(settings: &ParticleSettings, frame: &ParticleFrame, field: &(impl SignedDistance + ?Sized)) -> Self {
        let h = settings.frame_dt;
        Self {
            keep: (-settings.drag * h).exp(),
            wind_step: frame.wind * h,
            gravity_step: frame.gravity * h * h,
            max_step: settings.max_speed * h,
            skin: 0.1 * field.normal_step(),
        }
    }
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

/// Integrates one particle: what moves (position, previous position, cell, clearance) is
/// computed, the rest carried. The common case, a particle coasting clear of the terrain and
/// the walls, is the short path here; the rest is [`integrate_touching`], out of line so that
/// the short path's loop keeps its values in registers.
#[inline(always)]
fn integrate_one(
    settings: &ParticleSettings,
    grid: &impl CellKey,
    motion: &Motion,
    field: &(impl SignedDistance + ?Sized),
    body: &Body,
    push: Vec2,
    totals: &mut StepTotals,
) -> Body {
    let radius = body.radius;
    let position = body.position();
    let step = position - body.previous();
    let step = motion.wind_step + (step - motion.wind_step) * motion.keep;
    let mut step = step + motion.gravity_step + push * body.inverse_mass;
    let mut travel = step.length();
    if travel > motion.max_step {
        step *= motion.max_step / travel;
        travel = motion.max_step;
    }
    let next = position + step;
    let low = settings.domain_min + Vec2::splat(radius);
    let high = settings.domain_max - Vec2::splat(radius);
    // Farther from any surface than this step reaches: nothing to sample. Each coasting step
    // also gives up a little for the rounding of `position + step`.
    let coasting = settings.terrain != TerrainCollision::Off && body.clearance > travel + motion.skin;
    let inside = next.x >= low.x && next.x <= high.x && next.y >= low.y && next.y <= high.y;
    if !(coasting && inside) {
        return integrate_touching(settings, grid, field, body, step, travel, motion.skin, totals);
    }
    let clearance = body.clearance - travel - 1e-6 * (position.x.abs() + position.y.abs() + 1.0);
    let velocity = next - position;
    finish(grid, body, next, velocity, clearance, totals)
}

/// The rest of [`integrate_one`] for a particle that may touch the terrain or a wall (or when
/// the terrain is off): the sweep or projection, the contact's friction and restitution, and
/// the walls.
#[inline(never)]
#[allow(clippy::too_many_arguments)]
fn integrate_touching(
    settings: &ParticleSettings,
    grid: &impl CellKey,
    field: &(impl SignedDistance + ?Sized),
    body: &Body,
    step: Vec2,
    travel: f32,
    skin: f32,
    totals: &mut StepTotals,
) -> Body {
    let radius = body.radius;
    let position = body.position();
    let target = position + step;
    let clearance = body.clearance;
    let outcome = match settings.terrain {
        TerrainCollision::Off => free_move(target, 0.0),
        _ if clearance > travel + skin => {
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
    finish(grid, body, next, velocity, clearance, totals)
}

/// The moved particle at `next` with `velocity` over the step, its statistics counted.
#[inline(always)]
fn finish(
    grid: &impl CellKey,
    body: &Body,
    next: Vec2,
    velocity: Vec2,
    clearance: f32,
    totals: &mut StepTotals,
) -> Body {
    let previous = next - velocity;
    let finite = next.is_finite() && previous.is_finite();
    totals.non_finite += usize::from(!finite);
    if finite {
        // The squared step: one square root and division for the frame, not one per particle.
        totals.speed = totals.speed.max(velocity.length_squared());
    }
    Body {
        x: next.x,
        y: next.y,
        previous_x: previous.x,
        previous_y: previous.y,
        radius: body.radius,
        inverse_mass: body.inverse_mass,
        clearance: clearance.max(0.0),
        cell: grid.key(next, body.radius),
    }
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

    /// The short path of a coasting particle computes exactly what the full path (sweep, contact,
    /// walls) computes for it: the same bits and the same statistics.
    #[test]
    fn the_coasting_path_equals_the_full_path() {
        use super::*;
        use crate::sim::field::HalfPlane;
        use crate::sim::grid::GridSpec;
        use crate::sim::rng::SplitMix64;

        let settings = ParticleSettings { drag: 0.7, max_speed: 30.0, ..settings() };
        let frame = ParticleFrame { gravity: Vec2::new(0.3, 9.81), wind: Vec2::new(2.0, -1.0) };
        let floor = HalfPlane { point: Vec2::new(0.0, 60.0), outward: Vec2::new(0.0, -1.0) };
        let grid = GridSpec::covering(settings.domain_min, settings.domain_max, 2.0);
        let motion = Motion::new(&settings, &frame, &floor);
        let mut rng = SplitMix64::new(23);
        let mut coasted = 0;
        for _ in 0..20_000 {
            let radius = 0.2 + rng.next_f32();
            let position = Vec2::new(rng.next_f32() * 128.0, rng.next_f32() * 64.0);
            // Up to twice the speed limit, so that the clamp acts too; some at the walls.
            let step = Vec2::new(rng.next_f32() - 0.5, rng.next_f32() - 0.5) * 2.0;
            let body = Body {
                x: position.x,
                y: position.y,
                previous_x: position.x - step.x,
                previous_y: position.y - step.y,
                radius,
                inverse_mass: 0.5 + rng.next_f32(),
                clearance: rng.next_f32() * 4.0,
                cell: 0,
            };
            let push = Vec2::new(rng.next_f32() - 0.5, rng.next_f32() - 0.5) * 0.1;
            let (mut short, mut full) = (StepTotals::default(), StepTotals::default());
            let moved = integrate_one(&settings, &grid, &motion, &floor, &body, push, &mut short);
            // The full path from the same step (what `integrate_one` computes before it chooses).
            let step = motion.wind_step + (body.step() - motion.wind_step) * motion.keep;
            let mut step = step + motion.gravity_step + push * body.inverse_mass;
            let mut travel = step.length();
            if travel > motion.max_step {
                step *= motion.max_step / travel;
                travel = motion.max_step;
            }
            let expected = integrate_touching(&settings, &grid, &floor, &body, step, travel, motion.skin, &mut full);
            let bits = |body: &Body| {
                [body.x, body.y, body.previous_x, body.previous_y, body.radius, body.inverse_mass, body.clearance]
                    .map(f32::to_bits)
            };
            assert_eq!((bits(&moved), moved.cell), (bits(&expected), expected.cell), "{body:?}");
            assert_eq!(short.speed.to_bits(), full.speed.to_bits());
            assert_eq!(
                (short.contacts, short.samples, short.non_finite),
                (full.contacts, full.samples, full.non_finite)
            );
            coasted += usize::from(full.samples == 0 && full.contacts == 0);
        }
        assert!(coasted > 5_000, "only {coasted} coasted");
    }

    #[test]
    fn dense_packing_stays_finite_and_inside() {
        assert_passes(&cases::dense_packing(&settings(), 3000));
    }
}
