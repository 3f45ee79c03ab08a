//! The terrain push-out: a joint whose end is inside the terrain turns about its base until it is
//! out, and the slope bound that lets the pose pass skip joints that cannot be inside.

use glam::Vec2;

use super::direction::direction_of;
use crate::sim::terrain::Terrain;

/// Iterations of the terrain push-out per joint (each one a projection along the field normal).
pub const PUSH_OUT_ITERATIONS: usize = 4;

/// The terrain as the pose pass sees it: the field, and the Lipschitz bound that lets a joint skip
/// sampling when no point within its distance of the last sampled joint can be inside.
#[derive(Debug, Clone, Copy)]
pub(super) struct Ground<'a> {
    pub(super) terrain: &'a Terrain,
    /// Largest change of the sampled depth per world unit moved along the chain.
    pub(super) slope: f32,
    /// A joint is sampled unless its bound is below `-margin`: room for the rounding of the
    /// samples, of the positions far from the origin and of the path lengths.
    pub(super) margin: f32,
}

impl<'a> Ground<'a> {
    pub(super) fn new(terrain: &'a Terrain, root: Vec2, reach: f32) -> Self {
        let field = &terrain.field;
        let slope = if terrain.contains_disc(root, reach) { field.slope_bound_inside() } else { field.slope_bound() };
        let scale = (root - terrain.origin).abs().max_element() + reach;
        Self { terrain, slope: slope * (1.0 + 1e-4), margin: 1e-3 * terrain.texel_size + slope * 1e-5 * scale }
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
pub(super) fn push_out(terrain: &Terrain, world_base: Vec2, length: f32, turned: Turned) -> Turned {
    let depth = terrain.depth(world_base + turned.direction * length);
    if depth <= 0.0 {
        Turned { depth, ..turned }
    } else {
        turn_out(terrain, world_base, length, Turned { depth, ..turned })
    }
}

/// A segment's orientation as the push-out leaves it, and the depth last sampled at its end.
#[derive(Debug, Clone, Copy)]
pub(super) struct Turned {
    pub(super) angle: f32,
    pub(super) absolute: f32,
    pub(super) direction: Vec2,
    pub(super) omega: f32,
    pub(super) depth: f32,
}

/// The push-out proper, from a first sample `depth > 0`; rare, so kept out of the hot loop.
#[cold]
#[inline(never)]
fn turn_out(terrain: &Terrain, world_base: Vec2, length: f32, mut turned: Turned) -> Turned {
    const MAX_TURN: f32 = 0.5;
    let start = turned;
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
    // Newton did not reach the surface: search only when the end is more than a texel in (the
    // check's bound), since the search's larger turn can fold a skin that a shallow contact keeps.
    turned.depth = terrain.depth(world_base + turned.direction * length);
    if turned.depth <= terrain.texel_size { turned } else { search_out(terrain, world_base, length, start, turned) }
}

/// Turns tried each way by [`search_out`], evenly over half a turn.
pub const PUSH_OUT_SEARCH_TURNS: usize = 32;

/// When Newton's method did not reach the surface (deep in a gale, where a clamped field has no
/// gradient, or at a corner): the smallest turn from the segment's own orientation, either way in
/// steps of `pi / 32`, that puts the end outside, refined by bisection against the last turn
/// inside. If no orientation is outside (the base itself is buried), the shallowest one found.
/// The joint stops turning: a contact that pushes this hard is not a bounce.
#[cold]
#[inline(never)]
fn search_out(terrain: &Terrain, world_base: Vec2, length: f32, start: Turned, newton: Turned) -> Turned {
    let depth_at = |turn: f32| terrain.depth(world_base + direction_of(start.absolute + turn) * length);
    let step = std::f32::consts::PI / PUSH_OUT_SEARCH_TURNS as f32;
    let (mut best_turn, mut best_depth) = (newton.angle - start.angle, newton.depth);
    let mut found = None;
    'search: for k in 1..=PUSH_OUT_SEARCH_TURNS {
        for sign in [1.0f32, -1.0] {
            let turn = sign * step * k as f32;
            let depth = depth_at(turn);
            if depth <= 0.0 {
                found = Some((turn, sign * step * (k - 1) as f32, depth));
                break 'search;
            }
            if depth < best_depth {
                (best_turn, best_depth) = (turn, depth);
            }
        }
    }
    if let Some((mut outside, mut inside, mut depth)) = found {
        // Bisection towards the surface, keeping the outside end.
        for _ in 0..8 {
            let middle = 0.5 * (outside + inside);
            let middle_depth = depth_at(middle);
            if middle_depth <= 0.0 {
                (outside, depth) = (middle, middle_depth);
            } else {
                inside = middle;
            }
        }
        (best_turn, best_depth) = (outside, depth);
    }
    let absolute = start.absolute + best_turn;
    Turned {
        angle: start.angle + best_turn,
        absolute,
        direction: direction_of(absolute),
        omega: 0.0,
        depth: best_depth,
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use super::*;
    use crate::sim::plant::model::{ChainSpec, PlantModel};
    use crate::sim::plant::step::{Integrator, Plant};
    use crate::sim::plant::testing::branched_model;
    use crate::sim::terrain::DistanceField;
    use crate::sim::{Environment, WindField};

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
    fn joints_stay_within_a_texel_of_the_surface_in_any_gale() {
        // Plants standing on swelling ground (texels of 0.5 world units, the field clamped at 8
        // texels as an A8 field is), limp and stiff, under winds from 1 to 300 times a breeze
        // blowing down into the ground and along it. Measured before the search: a joint 2.25
        // texels deep at 100 times the sample's wind.
        let terrain = swelling_ground();
        let texel = terrain.texel_size;
        let mut deepest = f32::NEG_INFINITY;
        for (root_stiffness, tip_stiffness) in [(300.0f32, 0.3f32), (3.0, 0.003), (3e5, 3e2)] {
            let spec = ChainSpec {
                count: 20,
                length: 12.0,
                mass: 0.5,
                root_stiffness,
                tip_stiffness,
                zeta: 0.3,
                ..ChainSpec::default()
            };
            for factor in [1.0f32, 10.0, 100.0, 300.0] {
                for direction in [Vec2::new(1.0, 0.0), Vec2::new(-0.6, 0.8), Vec2::new(0.3, 1.0)] {
                    let environment = Environment {
                        gravity: Vec2::new(0.0, 60.0),
                        wind: Some(WindField {
                            velocity: direction * 30.0 * factor,
                            gust: 0.9,
                            gust_period: 0.7,
                            drag: 1.5,
                        }),
                    };
                    let model = Arc::new(PlantModel::chain("c", Vec2::new(20.0, 14.2), -1.4, &spec));
                    let mut plant = Plant::new(model, 0.0);
                    for n in 0..240 {
                        plant.step(1.0 / 60.0, f64::from(n) / 60.0, &environment, Some(&terrain));
                        assert!(plant.is_finite());
                        for i in 0..plant.model.segments.len() {
                            let depth = terrain.depth(plant.world_end(i)) / texel;
                            assert!(
                                depth <= 1.0,
                                "joint {i} {depth} texels deep at step {n}, wind x{factor} {direction}, k {root_stiffness}"
                            );
                            deepest = deepest.max(depth);
                        }
                    }
                }
            }
        }
        assert!(deepest > -0.5, "the gale must press the plants onto the ground: {deepest}");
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
                assert_eq!(skipping.state(), sampling.state(), "step {n}");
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
