//! Silk hanging from plants, particles with coins and picking, together in one World: the silk
//! follows the plants, the prefetch equals brute force, the picks hit, and the whole state hash is
//! the same at one and two threads.

use std::sync::Arc;

use glam::Vec2;
use sprig_runtime::format::effects::{
    EmitterDesc, ParticlesDesc, PickPointDesc, PickingDesc, QueryDesc, SilkAttachment, SilkDesc, SilkSolverKind,
    SilkThread,
};
use sprig_runtime::format::scene::{SCENE_FORMAT, SCENE_VERSION, Scene};
use sprig_runtime::sim::plant::{ChainSpec, PlantModel};
use sprig_runtime::sim::query::{Aabb, resolve_reference};
use sprig_runtime::sim::{Environment, WindField};
use sprig_runtime::world::{World, WorldSettings};

fn thread(name: &str, from: SilkAttachment, to: Option<SilkAttachment>) -> SilkThread {
    SilkThread {
        name: name.into(),
        from,
        to,
        length: 1.5,
        links: 20,
        mass: 0.02,
        tip_mass: 0.0,
        compliance: 0.0,
        max_stretch: 1.01,
        max_speed: 50.0,
        radial_damping: 1.0,
    }
}

fn scene() -> Scene {
    let plant_tip = |instance| SilkAttachment::Plant { instance, segment: 5, at: 1.0 };
    Scene {
        format: SCENE_FORMAT.into(),
        format_version: SCENE_VERSION,
        name: "garden".into(),
        gravity: [0.0, 9.81],
        wind: None,
        terrain: None,
        plants: vec![],
        silk: Some(SilkDesc {
            substeps: 16,
            iterations: 1,
            solver: SilkSolverKind::Auto,
            threads: vec![
                thread("hanging", plant_tip(0), None),
                thread("between", plant_tip(1), Some(SilkAttachment::Terrain { position: [9.0, 1.0] })),
            ],
        }),
        particles: Some(ParticlesDesc {
            domain: [-10.0, -10.0, 20.0, 5.0],
            cell_size: None,
            binning: Default::default(),
            repulsion_stiffness: 100.0,
            contact_damping: 2.0,
            max_speed: 40.0,
            drag: 0.5,
            restitution: 0.0,
            friction: 0.3,
            terrain_collision: Default::default(),
            capacity: 3000,
            emitters: vec![EmitterDesc {
                name: "coins".into(),
                position: [5.0, -8.0],
                spread: 4.0,
                rate: 200.0,
                burst: 50,
                start: 0.0,
                stop: None,
                velocity: [0.0, 1.0],
                velocity_spread: 2.0,
                radius: [0.1, 0.2],
                mass: 1.0,
                lifetime: Some([2.0, 4.0]),
                coin: true,
                seed: 5,
            }],
            queries: vec![QueryDesc {
                name: "collector".into(),
                min: [0.0, 0.0],
                max: [3.0, 3.0],
                velocity: [1.0, 0.0],
            }],
        }),
        picking: Some(PickingDesc {
            texel_size: 0.1,
            window_radius: 3,
            coverage: Default::default(),
            points: vec![PickPointDesc { name: "cursor".into(), position: [5.0, 0.0], velocity: [0.5, 0.0] }],
        }),
    }
}

fn world() -> World {
    let models = (0..2)
        .map(|k| {
            let spec = ChainSpec { count: 6, root_stiffness: 50.0, ..ChainSpec::default() };
            Arc::new(PlantModel::chain("reed", Vec2::new(k as f32 * 4.0, 4.0), -1.4, &spec))
        })
        .collect();
    let environment = Environment {
        gravity: Vec2::new(0.0, 9.81),
        wind: Some(WindField { velocity: Vec2::new(2.0, 0.0), gust: 0.5, gust_period: 2.0, drag: 1.0 }),
    };
    let mut world = World::new(WorldSettings::default(), environment).with_plants(models);
    world.add_effects(&scene());
    assert!(world.build_errors.is_empty(), "{:?}", world.build_errors);
    world
}

#[test]
fn silk_hangs_from_the_plant_tip_it_is_attached_to_as_the_plant_sways() {
    let mut world = world();
    let mut moved = 0.0_f32;
    let start = world.plants.as_ref().expect("plants").plants[0].world_end(5);
    for _ in 0..180 {
        world.step();
        let plant = &world.plants.as_ref().expect("plants").plants[0];
        let tip = plant.world_end(5);
        moved = moved.max(tip.distance(start));
        let silk = world.silk.as_ref().expect("silk");
        let root = silk.system.positions(0)[0].as_vec2();
        assert!(root.distance(tip) < 1e-5, "thread root {root} off the plant tip {tip}");
        assert!(silk.system.max_extension(0) <= 0.01 + 1e-9);
    }
    assert!(moved > 0.01, "the plant must actually move ({moved})");
}

#[test]
fn the_prefetch_answers_equal_brute_force_and_picking_finds_things() {
    let mut world = world();
    let mut found = 0;
    let mut hits = 0;
    for _ in 0..240 {
        let time = world.time() as f32;
        world.step();
        let particles = world.particles.as_ref().expect("particles");
        let region = Aabb::new(Vec2::new(time, 0.0), Vec2::new(3.0 + time, 3.0));
        assert_eq!(particles.answers, resolve_reference(&[region], particles.system.front()));
        found += particles.answers[0].len();
        hits += world.picking.as_ref().expect("picking").picked.iter().filter(|&&id| id != 0).count();
    }
    assert!(found > 0, "coins must reach the collector");
    assert!(hits > 0, "the cursor must pick something");
}

#[test]
fn the_world_hash_with_silk_particles_and_picking_is_the_same_at_one_and_two_threads() {
    let run = |threads| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("pool");
        pool.install(|| {
            let mut world = world();
            for _ in 0..150 {
                world.step();
            }
            world.state_hash()
        })
    };
    assert_eq!(run(1), run(2));
}

#[test]
fn a_frame_hitch_runs_the_same_fixed_steps_as_steady_frames() {
    // 1/5 s at once is 12 fixed steps of 1/60 (within the cap of 8 per frame twice over: two
    // hitch frames of 0.1 s each).
    let mut steady = world();
    for _ in 0..12 {
        steady.advance(1.0 / 60.0);
    }
    let mut hitched = world();
    hitched.advance(0.1);
    hitched.advance(0.1);
    assert_eq!(steady.steps(), hitched.steps());
    assert_eq!(steady.state_hash(), hitched.state_hash());
}

#[test]
fn a_scene_with_bad_effects_is_refused_at_load_naming_the_file_and_the_problem() {
    use sprig_runtime::load::{LoadOptions, load_scene};
    let folder = tempfile::tempdir().expect("temp dir");
    let path = folder.path().join("bad.scene.json");
    let mut too_stiff = scene();
    too_stiff.silk = None;
    too_stiff.picking = None;
    if let Some(particles) = &mut too_stiff.particles {
        particles.repulsion_stiffness = 1e6;
    }
    std::fs::write(&path, serde_json::to_vec(&too_stiff).expect("json")).expect("write");
    let error = load_scene(&path, None, LoadOptions::ALL).expect_err("kappa far above 0.3").to_string();
    assert!(error.contains("bad.scene.json") && error.contains("kappa"), "{error}");
    let mut typo = serde_json::to_value(scene()).expect("json");
    typo["silk"]["threads"][0]["lenght"] = serde_json::json!(2.0);
    std::fs::write(&path, serde_json::to_vec(&typo).expect("json")).expect("write");
    let error = load_scene(&path, None, LoadOptions::ALL).expect_err("unknown field").to_string();
    assert!(error.contains("lenght"), "{error}");
    let mut missing = scene();
    missing.particles = None;
    missing.picking = None;
    std::fs::write(&path, serde_json::to_vec(&missing).expect("json")).expect("write");
    let error = load_scene(&path, None, LoadOptions::ALL).expect_err("no such plant").to_string();
    assert!(error.contains("plant instance 0 does not exist"), "{error}");
}

#[test]
fn the_check_watches_that_plant_held_ends_stay_on_their_segments() {
    use sprig_runtime::check::effects::EffectsWatch;
    use sprig_runtime::sim::effects::AnchorSource;
    let metric = |watch: &EffectsWatch, world: &World, name: &str| {
        let metrics = watch.metrics(world);
        metrics.into_iter().find(|metric| metric.name == name).unwrap_or_else(|| panic!("no metric {name}"))
    };
    let mut world = world();
    let mut watch = EffectsWatch::default();
    for _ in 0..120 {
        world.step();
        watch.observe(&world);
    }
    let gap = metric(&watch, &world, "silk.run.plant_anchor_gap");
    assert!(gap.passed && gap.value < 1e-9, "{gap:?}");
    assert!(metric(&watch, &world, "silk.run.plant_anchor_travel").value > 0.01, "the plants must move the ends");
    // An end that is not where its segment is gets caught: point the first anchor at another
    // segment after the step, as a broken attachment would leave it.
    let silk = world.silk.as_mut().expect("silk");
    silk.anchors[0] = AnchorSource::Plant { instance: 0, segment: 2, at: 1.0 };
    watch.observe(&world);
    let gap = metric(&watch, &world, "silk.run.plant_anchor_gap");
    assert!(!gap.passed && gap.value > 0.1, "{gap:?}");
}
