//! A built scene, loaded and simulated: only what it uses exists, the invariants hold at every
//! step, and the state hash is the same across runs and thread counts.

mod support;

use sprig_runtime::load::{self, LoadOptions, LoadedScene};
use sprig_runtime::world::{World, WorldSettings};
use support::*;

fn garden(out: &BuildOut) -> LoadedScene {
    let (field, float_field) = out.terrain_fields("ground", 160, 128, 8.0, &ground(100.0));
    let fern = out.plant("fern", &[&stem_part("fern-stem", 12), &stem_part("fern-frond", 6)], 5);
    let reed = out.plant("reed", &[&stem_part("reed-stem", 20)], 0);
    let mut scene = scene("garden");
    scene.terrain = Some(terrain_ref(field, Some(float_field)));
    scene.plants = vec![instance(&fern, 30.0, 100.0), instance(&reed, 80.0, 100.0), instance(&fern, 130.0, 100.0)];
    let path = out.scene(&scene);
    load::load_scene(&path, Some(out.dir.path()), LoadOptions::ALL).expect("load")
}

#[test]
fn a_terrain_only_scene_has_no_plant_subsystem() {
    let out = BuildOut::new();
    let (field, _) = out.terrain_fields("ground", 32, 32, 8.0, &ground(20.0));
    let mut bare = scene("bare");
    bare.terrain = Some(terrain_ref(field, None));
    let loaded = load::load_scene(&out.scene(&bare), Some(out.dir.path()), LoadOptions::default()).expect("load");
    let mut world = World::from_scene(&loaded, WorldSettings::default());
    assert!(world.plants.is_none());
    assert!(world.terrain.is_some());
    world.advance(1.0);
    assert_eq!(world.steps(), 8);
}

#[test]
fn plants_grow_sway_and_stay_out_of_the_terrain() {
    let out = BuildOut::new();
    let loaded = garden(&out);
    let mut world = World::from_scene(&loaded, WorldSettings::default());
    let terrain = world.terrain.clone().expect("terrain");
    let plants = world.plants.as_ref().expect("plants");
    assert_eq!(plants.plants.len(), 3);
    assert_eq!(plants.segment_count(), 2 * (12 + 4 + 6 + 4) + (20 + 4));
    for _ in 0..600 {
        world.step();
        let plants = world.plants.as_ref().expect("plants");
        for (plant, skin) in plants.plants.iter().zip(&plants.skins) {
            assert!(plant.is_finite() && skin.is_finite());
            assert!(skin.worst_fold() <= 1e-6);
            for i in 0..plant.model.segments.len() {
                let depth = terrain.depth(plant.world_end(i)) / terrain.texel_size;
                assert!(depth <= 1.0, "joint {i} of {} is {depth} texels deep", plant.model.name);
            }
        }
    }
    let plants = world.plants.as_ref().expect("plants");
    for plant in &plants.plants {
        for (length, segment) in plant.state().length.iter().zip(&plant.model.segments) {
            assert_eq!(*length, f64::from(segment.length), "growth completes");
        }
    }
}

#[test]
fn the_state_hash_is_the_same_across_runs_and_thread_counts() {
    let out = BuildOut::new();
    let run = |threads: usize| {
        let loaded = garden(&out);
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("pool");
        pool.install(|| {
            let mut world = World::from_scene(&loaded, WorldSettings::default());
            for _ in 0..300 {
                world.advance(1.0 / 60.0);
            }
            world.state_hash()
        })
    };
    let first = run(1);
    assert_eq!(first, run(2));
    assert_eq!(first, run(1));
}
