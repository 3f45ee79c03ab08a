//! The benchmark workloads, shared by the criterion benches and the `sim_steps` and
//! `plants_profile` examples (which run them under callgrind for instruction counts).

#![allow(dead_code)]

pub mod plain_plant;
pub mod plain_silk;

use std::sync::Arc;

use glam::{DVec2, Vec2};
use sprig_runtime::sim::field::HalfPlane;
use sprig_runtime::sim::particles::{Binning, EmitterSpec, ParticleFrame, ParticleSettings, ParticleSystem};
use sprig_runtime::sim::plant::{self, PlantModel};
use sprig_runtime::sim::rng::SplitMix64;
use sprig_runtime::sim::silk::{ChainSpec, LinkSolver, SilkFrame, SilkSystem, SolverSettings};
use sprig_runtime::sim::terrain::{DistanceField, Terrain};
use sprig_runtime::sim::{Environment, WindField};
use sprig_runtime::world::{World, WorldSettings};

/// Area fraction of the dense and sparse particle workloads.
pub const DENSE: f32 = 0.7;
pub const SPARSE: f32 = 0.35;

/// A system of `count` particles with radii in [0.5, 1] at area fraction `fraction` in a square
/// domain, stirred (random velocities, wind, about 1% dying and respawning per frame) but without
/// gravity, so that the packing stays at `fraction` however long criterion runs; the floor still
/// costs its distance-field sample per particle.
pub fn particle_system(count: usize, fraction: f32, binning: Binning) -> (ParticleSystem, HalfPlane) {
    let mean_area = std::f32::consts::PI * (1.0 + 0.5 + 0.25) / 3.0;
    let side = (count as f32 * mean_area / fraction).sqrt();
    let dt = 1.0 / 60.0;
    let settings = ParticleSettings {
        frame_dt: dt,
        domain_min: Vec2::ZERO,
        domain_max: Vec2::splat(side),
        cell_size: 2.0,
        binning,
        repulsion_stiffness: 0.3 * 1.0 / (dt * dt),
        contact_damping: 0.1 / dt,
        max_speed: 60.0,
        capacity: count,
        ..ParticleSettings::default()
    };
    // Lifetimes around 100 frames: about 1% die each frame, and the emitter refills them.
    let emitter = EmitterSpec {
        position: Vec2::splat(side * 0.5),
        spread: side * 0.45,
        rate: count as f32 * 0.6,
        velocity_spread: 2.0,
        radius: [0.5, 1.0],
        lifetime: [1.0, 2.3],
        ..EmitterSpec::default()
    };
    let mut system = ParticleSystem::new(settings, vec![emitter]).expect("valid settings");
    let mut rng = SplitMix64::new(1);
    for _ in 0..count {
        let position = Vec2::new(rng.next_f32(), rng.next_f32()) * side;
        let velocity = Vec2::new(rng.next_f32() - 0.5, rng.next_f32() - 0.5) * 4.0;
        system.insert(position, velocity, 0.5 + 0.5 * rng.next_f32(), 1.0, false);
    }
    let floor = HalfPlane { point: Vec2::new(0.0, side - 2.0), outward: Vec2::new(0.0, -1.0) };
    (system, floor)
}

/// The mixed-radii workload: radii 0.05-60 with a concentrated emitter of the smallest (the
/// check's `particles.mixed_radii` case), after `warm_up` frames.
pub fn mixed_radii_system(warm_up: usize) -> ParticleSystem {
    let mixed = sprig_runtime::check::cases::particles::mixed_radii_emitters(
        &ParticleSettings::default(),
        [0.05, 60.0],
        3000.0,
    );
    let mut system = ParticleSystem::new(mixed.settings, mixed.emitters).expect("valid settings");
    for _ in 0..warm_up {
        system.step(&mixed_frame(), &sprig_runtime::sim::field::NoTerrain);
    }
    system
}

pub fn mixed_frame() -> ParticleFrame {
    ParticleFrame { gravity: Vec2::new(0.0, 9.81), wind: Vec2::ZERO }
}

pub fn particle_frame() -> ParticleFrame {
    ParticleFrame { gravity: Vec2::ZERO, wind: Vec2::new(1.0, 0.0) }
}

/// `count` chains of 20 links, 1 m long, laid out sideways from anchors on a 2 m grid.
pub fn silk_chains(count: usize) -> (Vec<ChainSpec>, Vec<DVec2>) {
    let anchors: Vec<DVec2> =
        (0..count).map(|index| DVec2::new((index % 50) as f64 * 2.0, (index / 50) as f64 * 2.0)).collect();
    let chains = anchors
        .iter()
        .enumerate()
        .map(|(index, &anchor)| ChainSpec::straight(anchor, anchor + DVec2::new(1.0, 0.0), 20, 0.05, Some(index)))
        .collect();
    (chains, anchors)
}

pub fn silk_system(count: usize, substeps: u32) -> (SilkSystem, Vec<DVec2>) {
    let (specs, anchors) = silk_chains(count);
    let settings = SolverSettings { substeps, solver: LinkSolver::Auto, ..SolverSettings::DEFAULT };
    (SilkSystem::new(settings, &specs, &anchors).expect("valid chains"), anchors)
}

/// Gravity and wind of the silk frames.
pub const SILK_GRAVITY: DVec2 = DVec2::new(0.0, 9.81);
pub const SILK_WIND: DVec2 = DVec2::new(2.0, 0.0);

/// Where the anchors are at the end of frame `frame_index`: they sway sideways.
pub fn silk_anchors(anchors: &[DVec2], frame_index: u32) -> Vec<DVec2> {
    let sway = (f64::from(frame_index) * 0.05).sin() * 0.2;
    anchors.iter().map(|a| *a + DVec2::new(sway, 0.0)).collect()
}

/// One silk frame: the anchors sway sideways.
pub fn silk_step(system: &mut SilkSystem, anchors: &[DVec2], frame_index: u32) {
    let moved = silk_anchors(anchors, frame_index);
    let frame = SilkFrame { gravity: SILK_GRAVITY, wind: SILK_WIND, anchors: &moved };
    system.step(&frame);
}

/// The plain silk step on the same chains as [`silk_system`].
pub fn plain_silk_system(count: usize, substeps: u32) -> (plain_silk::PlainSilk, Vec<DVec2>) {
    let (specs, anchors) = silk_chains(count);
    (plain_silk::PlainSilk::new(&specs, &anchors, SolverSettings::DEFAULT.frame_dt, substeps), anchors)
}

/// One frame of the plain silk step, as [`silk_step`].
pub fn plain_silk_step(system: &mut plain_silk::PlainSilk, anchors: &[DVec2], frame_index: u32) {
    system.step(SILK_GRAVITY, SILK_WIND, &silk_anchors(anchors, frame_index));
}

/// Height of the plant garden's ground: solid below it, the distances clamped to 8 texels.
pub const PLANT_GROUND: f32 = 200.0;

/// Segments per plant of the garden.
pub const PLANT_SEGMENTS: usize = 50;

/// Steps the garden runs before it is timed, into the swaying regime.
pub const PLANT_WARM_UP: usize = 120;

/// Flat ground 2048 units wide under the garden, one unit per texel.
pub fn plant_ground() -> Terrain {
    let (width, height) = (2048u32, 256u32);
    let distances = (0..width * height).map(|k| ((k / width) as f32 + 0.5 - PLANT_GROUND).clamp(-8.0, 8.0)).collect();
    Terrain::new(DistanceField::from_distances(width, height, distances).expect("field"), 1.0, Vec2::ZERO)
}

/// Gravity and a gusty wind strong enough to bend every plant into the ground.
pub fn plant_environment() -> Environment {
    Environment {
        gravity: Vec2::new(0.0, 98.1),
        wind: Some(WindField { velocity: Vec2::new(30.0, 0.0), gust: 0.7, gust_period: 2.5, drag: 0.8 }),
    }
}

/// One plant of the garden: 50 segments, 60 units tall, stiff at the root and soft at the tip.
pub fn plant_spec() -> plant::ChainSpec {
    plant::ChainSpec {
        count: PLANT_SEGMENTS,
        length: 60.0,
        mass: 0.5,
        root_stiffness: 4e4,
        tip_stiffness: 40.0,
        zeta: 0.3,
        curl: 0.01,
        thickness: 3.0,
    }
}

/// `plants` plants spread over 2000 units of the ground, in the plant environment, after
/// [`PLANT_WARM_UP`] steps.
pub fn plant_garden(plants: usize) -> World {
    let spacing = 2000.0 / plants as f32;
    let models = (0..plants)
        .map(|k| {
            Arc::new(PlantModel::chain(
                "p",
                Vec2::new(20.0 + spacing * k as f32, PLANT_GROUND),
                -1.5 + 0.001 * k as f32,
                &plant_spec(),
            ))
        })
        .collect();
    let mut world =
        World::new(WorldSettings::default(), plant_environment()).with_terrain(plant_ground()).with_plants(models);
    for _ in 0..PLANT_WARM_UP {
        world.step();
    }
    world
}
