//! The preview renderer: one 1024x1024 frame of the sample valley scene (goal < 20 ms on one
//! core) and a sample plant's whole preview set (goal < 2 s), on the sample build.

#[path = "../tests/graph_support/mod.rs"]
mod graph_support;

use std::path::Path;
use std::process::Command;

use std::time::Instant;

use cpu_time::ProcessTime;
use criterion::{Criterion, criterion_group, criterion_main};
use sprig::preview::render::{
    Camera, Channels, PhaseTimes, PlantOptions, SceneArt, encode_png, render_plant, scene_camera, scene_frame,
};
use sprig_runtime::load::{LoadOptions, LoadedPlant, load_plant_under, load_scene};
use sprig_runtime::world::{World, WorldSettings};

/// The committed samples built into a temporary project.
fn build_samples() -> tempfile::TempDir {
    let project = tempfile::tempdir().expect("temporary folder");
    let source = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets-src");
    graph_support::copy_tree(&source, &project.path().join("assets-src"));
    let output = Command::new(env!("CARGO_BIN_EXE_sprig"))
        .args(["build", "--all", "-C"])
        .arg(project.path())
        .output()
        .expect("run sprig build");
    assert!(output.status.success(), "sprig build failed: {}", String::from_utf8_lossy(&output.stderr));
    project
}

fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}

/// Median wall and process CPU milliseconds of `runs` calls.
fn timed<T>(runs: usize, mut work: impl FnMut() -> T) -> (f64, f64) {
    let (mut walls, mut cpus) = (Vec::new(), Vec::new());
    for _ in 0..runs {
        let (wall, cpu) = (Instant::now(), ProcessTime::now());
        std::hint::black_box(work());
        walls.push(wall.elapsed().as_secs_f64() * 1e3);
        cpus.push(cpu.elapsed().as_secs_f64() * 1e3);
    }
    (median(walls), median(cpus))
}

/// The frame's cost by layer on one core (each line adds a layer to the one before) and the
/// plant sets' cost by phase, as medians: the breakdown docs/perf/preview.md quotes.
fn breakdown(world: &World, art: &SceneArt, camera: &Camera, plants: &[(&str, LoadedPlant)]) {
    let one_core = rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("pool");
    let mut layers = world.clone();
    let (particles, picking, silk, plants_layer, terrain) = (
        layers.particles.take(),
        layers.picking.take(),
        layers.silk.take(),
        layers.plants.take(),
        layers.terrain.take(),
    );
    let mut steps: Vec<(&str, World)> = vec![("sky", layers.clone())];
    layers.terrain = terrain;
    steps.push(("+ terrain", layers.clone()));
    layers.plants = plants_layer;
    steps.push(("+ plants", layers.clone()));
    layers.silk = silk;
    steps.push(("+ silk", layers.clone()));
    layers.particles = particles;
    steps.push(("+ particles, coins, queries", layers.clone()));
    layers.picking = picking;
    steps.push(("+ picking points (whole frame)", layers));
    println!("valley frame {}x{} on one core, median of 31 (wall ms, CPU ms):", camera.width, camera.height);
    for (name, world) in &steps {
        let (wall, cpu) = timed(31, || one_core.install(|| scene_frame(world, art, camera)));
        println!("  {name:32} {wall:8.2} {cpu:8.2}");
    }
    let frame = one_core.install(|| scene_frame(world, art, camera));
    let (wall, cpu) = timed(11, || encode_png(&frame, Channels::Rgb).expect("png"));
    println!("  encode one frame (PNG, RGB)      {wall:8.2} {cpu:8.2}");
    for (name, plant) in plants {
        let mut phases = Vec::new();
        let (wall, cpu) = timed(5, || {
            let images = render_plant(plant, &PlantOptions::default()).expect("render");
            phases.push((images.times, images.frame_count, images.growth_seconds, images.animation_png.len()));
        });
        let pick = |f: fn(&PhaseTimes) -> f64| median(phases.iter().map(|(times, ..)| f(times)).collect());
        let (_, frames, growth, bytes) = phases[0];
        println!(
            "{name} preview set: {frames} frames ({growth:.2} s growth), APNG {} KiB; wall {wall:.0} ms, CPU {cpu:.0} ms; \
             simulate {:.0} ms, draw {:.0} ms, encode {:.0} ms (wall)",
            bytes / 1024,
            pick(|t| t.simulate_ms),
            pick(|t| t.draw_ms),
            pick(|t| t.encode_ms)
        );
    }
}

fn bench(c: &mut Criterion) {
    let project = build_samples();
    let build_out = project.path().join("build-out");
    let options = LoadOptions { strip_textures: true, ..LoadOptions::default() };
    let scene = load_scene(&build_out.join("scenes/valley.scene.json"), Some(&build_out), options).expect("valley");
    let art = SceneArt::new(&scene).expect("art");
    let mut world = World::from_scene(&scene, WorldSettings::default());
    // Two seconds in: the willow grown in part, dust and coins falling, silk hanging.
    for _ in 0..120 {
        world.step();
    }
    let camera = scene_camera(&world, 1024, Some(1024));
    let sample_plants: Vec<(&str, LoadedPlant)> = ["fern", "willow"]
        .into_iter()
        .map(|name| {
            let path = build_out.join(format!("plants/{name}.plant.json"));
            (name, load_plant_under(&path, &build_out, options).expect("plant"))
        })
        .collect();
    breakdown(&world, &art, &camera, &sample_plants);
    let one_core = rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("pool");
    let mut group = c.benchmark_group("preview");
    group.sample_size(20);
    group.bench_function("valley_frame_1024x1024_one_core", |b| {
        b.iter(|| one_core.install(|| scene_frame(&world, &art, &camera)))
    });
    group.bench_function("valley_frame_1024x1024", |b| b.iter(|| scene_frame(&world, &art, &camera)));
    group.finish();

    let mut plants = c.benchmark_group("preview_plant");
    plants.sample_size(10);
    for (name, plant) in &sample_plants {
        plants.bench_function(format!("{name}_preview_set"), |b| {
            b.iter(|| render_plant(plant, &PlantOptions::default()).expect("render"))
        });
    }
    plants.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
