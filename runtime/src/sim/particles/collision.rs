//! Particles against the terrain: the swept collision (sphere tracing, slide, projection) and the
//! plain end-of-step projection it is measured against.

use glam::Vec2;

use crate::sim::field::{SignedDistance, outward_normal};

/// Sphere-tracing steps per sweep segment; a sweep that runs out stops where it is (never
/// inside), so the cost per particle is bounded.
pub const MAX_MARCH_STEPS: u32 = 16;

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
    /// than this needs no sample (see [`super::ParticleSystem::step`]).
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

/// A move that met nothing, keeping `clearance`.
#[inline(always)]
pub(super) fn free_move(target: Vec2, clearance: f32) -> Sweep {
    Sweep { position: target, contact: None, penetration: 0.0, samples: 0, truncated: false, clearance }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::check::cases::particles as cases;
    use crate::sim::field::{Disc, HalfPlane, SolidBox, Union};
    use crate::sim::particles::fixtures::{assert_passes, settings};
    use crate::sim::rng::SplitMix64;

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
}
