//! The plain implementations the benchmarks time sprig against compute what sprig computes: the
//! same chains stepped by both stay together to rounding, so a speed ratio between them compares
//! the same work.

#[path = "../benches/common/mod.rs"]
mod common;
mod support;

use std::sync::Arc;

use glam::{DVec2, Vec2};
use sprig_runtime::load::{self, LoadOptions};
use sprig_runtime::sim::plant::{Plant, PlantModel};
use sprig_runtime::sim::silk::{LinkSolver, SilkFrame, SilkSystem, SolverSettings};
use sprig_runtime::sim::terrain::Terrain;
use sprig_runtime::sim::{Environment, WindField};
use sprig_runtime::world::{World, WorldSettings};

/// Frames compared: a swinging chain is chaotic, so the two steps' rounding differences (1e-14 m
/// after a frame) grow about tenfold every ten frames (measured: 5e-12 m at frame 10, 1e-5 m at
/// frame 80); over these frames any difference in what they compute would show far above that.
const FRAMES: u32 = 12;

/// The largest gap allowed after [`FRAMES`] frames, m.
const ROUNDING: f64 = 1e-10;

/// The largest distance between the two steps' nodes, over every chain.
fn largest_gap(sprig: &SilkSystem, plain: &common::plain_silk::PlainSilk) -> f64 {
    (0..sprig.chain_count())
        .flat_map(|chain| sprig.positions(chain).into_iter().zip(plain.positions(chain)))
        .map(|(a, b)| a.distance(b))
        .fold(0.0, f64::max)
}

#[test]
fn the_plain_silk_step_follows_sprigs_shipped_step_to_rounding() {
    for substeps in [1, 8, 16] {
        let (mut sprig, anchors) = common::silk_system(40, substeps);
        let (mut plain, _) = common::plain_silk_system(40, substeps);
        let mut travelled = 0.0_f64;
        for frame in 0..FRAMES {
            let before = sprig.positions(7)[20];
            common::silk_step(&mut sprig, &anchors, frame);
            common::plain_silk_step(&mut plain, &anchors, frame);
            travelled += sprig.positions(7)[20].distance(before);
        }
        // The tips swing, and the two steps agree to rounding.
        assert!(travelled > 0.05, "substeps {substeps}: the tip moved {travelled} m");
        let gap = largest_gap(&sprig, &plain);
        assert!(gap < ROUNDING, "substeps {substeps}: the steps differ by {gap} m");
    }
}

#[test]
fn the_plain_silk_step_follows_sprig_with_compliance_damping_and_both_clamps_acting() {
    let (mut specs, anchors) = common::silk_chains(20);
    for (k, spec) in specs.iter_mut().enumerate() {
        spec.compliance = 1e-4 * k as f64;
        spec.radial_damping = 0.5 * (k % 3) as f64;
        spec.max_speed = 2.0 + k as f64;
        // Heavy tips stretch the links to the clamp.
        *spec.masses.last_mut().expect("nodes") *= 100.0;
    }
    let settings = SolverSettings { substeps: 4, solver: LinkSolver::GaussSeidel, ..SolverSettings::DEFAULT };
    let mut sprig = SilkSystem::new(settings, &specs, &anchors).expect("valid chains");
    let mut plain = common::plain_silk::PlainSilk::new(&specs, &anchors, settings.frame_dt, settings.substeps);
    let gravity = DVec2::new(0.0, 40.0);
    let (mut stretched, mut fastest) = (0.0_f64, 0.0_f64);
    for frame in 0..FRAMES {
        let moved = common::silk_anchors(&anchors, frame);
        sprig.step(&SilkFrame { gravity, wind: common::SILK_WIND, anchors: &moved });
        plain.step(gravity, common::SILK_WIND, &moved);
        stretched = stretched.max(sprig.max_extension(0));
        fastest = fastest.max(sprig.velocities(0).iter().map(|v| v.length()).fold(0.0, f64::max));
    }
    // Both clamps acted: the links of the first chain reached the maximum distance (1.01 of the
    // rest length) and its nodes the maximum speed (2 m/s).
    assert!(stretched > 0.0099, "the distance clamp never acted: {stretched}");
    assert!(fastest > 1.99, "the speed clamp never acted: {fastest} m/s");
    let gap = largest_gap(&sprig, &plain);
    assert!(gap < ROUNDING, "the steps differ by {gap} m");
}

/// The fern of the support garden fully grown, its masses scaled by `mass_scale`, and the garden's
/// terrain (the A8 field, as the world collides against it).
fn grown_fern(mass_scale: f32) -> (PlantModel, Terrain) {
    let out = support::BuildOut::new();
    let path = out.scene(&support::fern_garden(&out, "plain"));
    let loaded = load::load_scene(&path, Some(out.dir.path()), LoadOptions::ALL).expect("load");
    let world = World::from_scene(&loaded, WorldSettings::default());
    let mut model = (*world.plants.as_ref().expect("plants").plants[0].model).clone();
    for segment in &mut model.segments {
        segment.growth_start = f64::NEG_INFINITY;
        segment.mass *= mass_scale;
    }
    (model, world.terrain.expect("terrain"))
}

/// What a run of both plant steps did, and how far apart they were.
#[derive(Debug, Default)]
struct PlantRun {
    /// Largest distance between the two steps' joints over the run, in f32 roundings of the largest
    /// world coordinate (one rounding of 1020 is 6e-5).
    gap_in_roundings: f32,
    /// Some joint end came within 0.05 of the surface; some joint turned more than a quarter radian
    /// in a step (substeps); some joint turned the limit's full radian.
    touched: bool,
    substepped: bool,
    limited: bool,
}

/// The largest gap allowed, in roundings of the coordinates: measured 2-4.
const PLANT_ROUNDINGS: f32 = 8.0;

/// Steps sprig's plant and the plain one side by side for `steps` steps; with `one_step`, the plain
/// one restarts from sprig's state before every step, so that each step is compared from the same
/// state. Free runs part slowly (contact and gusts amplify rounding: measured 1e-3 after 240 steps
/// of the forest, from 1e-4 after 20), which is why they are compared over 20 steps.
fn run_both(
    model: PlantModel,
    environment: &Environment,
    terrain: Option<&Terrain>,
    steps: u32,
    one_step: bool,
) -> PlantRun {
    let model = Arc::new(model);
    let mut sprig = Plant::new(model.clone(), 0.0);
    let mut plain = common::plain_plant::PlainPlant::new(&model);
    assert_eq!(plain.segment_count(), model.segments.len());
    let h = 1.0 / 60.0;
    let mut run = PlantRun::default();
    for n in 0..steps {
        let before = sprig.state().angle.clone();
        let time = f64::from(n) * f64::from(h);
        if one_step {
            plain.set_state(sprig.state());
        }
        sprig.step(h, time, environment, terrain);
        plain.step(h, time, environment, terrain);
        for (i, before) in before.iter().enumerate() {
            let turn = (sprig.state().angle[i] - before).abs();
            run.substepped |= turn > 0.25;
            run.limited |= turn > 0.999;
            if let Some(terrain) = terrain {
                run.touched |= terrain.depth(sprig.world_end(i)) > -0.05;
            }
            for (a, b) in [(sprig.world_end(i), plain.world_end(i)), (sprig.world_base(i), plain.world_base(i))] {
                let rounding = f32::EPSILON * a.abs().max_element().max(1.0);
                run.gap_in_roundings = run.gap_in_roundings.max(a.distance(b) / rounding);
            }
        }
    }
    run
}

#[test]
fn the_plain_plant_step_follows_sprigs_step_on_ground_in_a_gale_under_a_heavy_load_and_in_the_forest() {
    // The fern (two parts, side branches, one part hanging from the other) pressed into its rolling
    // ground by a gale: the push-out acts.
    let (fern, terrain) = grown_fern(1.0);
    let gale = Environment {
        gravity: Vec2::new(0.0, 98.1),
        wind: Some(WindField { velocity: Vec2::new(300.0, 90.0), gust: 0.7, gust_period: 1.1, drag: 1.5 }),
    };
    // A million times heavier, under 300 g in a gusty half-g wind (the preset sweep's heaviest runs
    // where wind 100 meets 300 g): the joints substep and hit the turn limit.
    let (heavy, _) = grown_fern(1e6);
    let heavy_gravity = Environment {
        gravity: Vec2::new(0.0, 3000.0),
        wind: Some(WindField { velocity: Vec2::new(1500.0, 0.0), gust: 0.8, gust_period: 2.0, drag: 1.0 }),
    };
    // Two plants of the benchmark forest on its ground, one far from the origin.
    let forest_ground = common::plant_ground();
    let tree = |x: f32| PlantModel::chain("p", Vec2::new(x, common::PLANT_GROUND), -1.5, &common::plant_spec());
    let cases = [
        ("fern on the ground", fern, gale, Some(&terrain), 120),
        ("heavy fern", heavy, heavy_gravity, None, 120),
        ("forest near the origin", tree(20.0), common::plant_environment(), Some(&forest_ground), 240),
        ("forest at x = 1020", tree(1020.0), common::plant_environment(), Some(&forest_ground), 240),
    ];
    for (name, model, environment, terrain, steps) in cases {
        let each = run_both(model.clone(), &environment, terrain, steps, true);
        assert!(each.gap_in_roundings <= PLANT_ROUNDINGS, "{name}, step by step: {each:?}");
        let free = run_both(model, &environment, terrain, 20, false);
        assert!(free.gap_in_roundings <= PLANT_ROUNDINGS, "{name}, 20 free steps: {free:?}");
        // The paths the plain step reproduces were taken. (The push-out's search, for a joint Newton
        // leaves more than a texel deep, is not: none of these runs needed it, nor winds of 3,000
        // to 30,000 tried on the fern and a forest plant.)
        assert!(each.substepped, "{name}: {each:?}");
        assert!(terrain.is_none() || each.touched, "{name}: {each:?}");
        assert!(terrain.is_some() || each.limited, "{name}: {each:?}");
    }
}
