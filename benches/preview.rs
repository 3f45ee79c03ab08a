//! The preview renderer: one 1024x1024 frame of the sample valley scene (goal < 20 ms on one
//! core) and a sample plant's whole preview set (goal < 2 s), on the sample build.

use std::path::Path;
use std::process::Command;

use criterion::{Criterion, criterion_group, criterion_main};
use sprig::preview::render::{PlantOptions, SceneArt, render_plant, scene_camera, scene_frame};
use sprig_runtime::load::{LoadOptions, load_plant_under, load_scene};
use sprig_runtime::world::{World, WorldSettings};

/// The committed samples built into a temporary project.
fn build_samples() -> tempfile::TempDir {
    let project = tempfile::tempdir().expect("temporary folder");
    let source = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets-src");
    let status = Command::new("cp").arg("-r").arg(&source).arg(project.path()).status().expect("copy the samples");
    assert!(status.success());
    let output = Command::new(env!("CARGO_BIN_EXE_sprig"))
        .args(["build", "--all", "-C"])
        .arg(project.path())
        .output()
        .expect("run sprig build");
    assert!(output.status.success(), "sprig build failed: {}", String::from_utf8_lossy(&output.stderr));
    project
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
    for name in ["fern", "willow"] {
        let path = build_out.join(format!("plants/{name}.plant.json"));
        let plant = load_plant_under(&path, &build_out, options).expect("plant");
        plants.bench_function(format!("{name}_preview_set"), |b| {
            b.iter(|| render_plant(&plant, &PlantOptions::default()).expect("render"))
        });
    }
    plants.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
