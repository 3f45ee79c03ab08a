//! The chain an artist's plant goes through: `sprig trace` writes a segment list and strip, a plant
//! assembly and a scene reference them, and `sprig check` runs the scene and the extreme cases on
//! the traced plant.

mod support;

use sprig_runtime::format::plant::{PLANT_FORMAT, PLANT_VERSION, Plant, PlantPart};
use sprig_runtime::format::scene::{PlantInstance, SCENE_FORMAT, SCENE_VERSION, Scene, Wind};
use support::{sprig, sprig_trace, write_twig};

#[test]
fn a_traced_plant_passes_the_check() {
    let folder = tempfile::tempdir().expect("temp dir");
    let build = folder.path().join("build-out");
    let (part, trace, _) = write_twig(folder.path());
    let traced = sprig_trace(&part, &trace, &build.join("parts")).output().expect("run");
    assert!(traced.status.success(), "{}", String::from_utf8_lossy(&traced.stderr));
    let plant = Plant {
        format: PLANT_FORMAT.into(),
        format_version: PLANT_VERSION,
        name: "twig".into(),
        parts: vec![PlantPart {
            segments: "../parts/twig.segments.json".into(),
            attach: None,
            scale: 1.0,
            preset: Default::default(),
        }],
    };
    std::fs::create_dir_all(build.join("plants")).expect("mkdir");
    std::fs::write(build.join("plants/twig.plant.json"), serde_json::to_vec(&plant).expect("json")).expect("write");
    let scene = Scene {
        format: SCENE_FORMAT.into(),
        format_version: SCENE_VERSION,
        name: "twig".into(),
        gravity: [0.0, 98.1],
        wind: Some(Wind { velocity: [30.0, 0.0], gust: 0.6, gust_period: 2.0, drag: 0.5 }),
        terrain: None,
        plants: vec![PlantInstance {
            plant: "../plants/twig.plant.json".into(),
            position: [100.0, 200.0],
            scale: 1.0,
            planted_at: 0.0,
        }],
        silk: None,
        particles: None,
        picking: None,
    };
    std::fs::create_dir_all(build.join("scenes")).expect("mkdir");
    std::fs::write(build.join("scenes/twig.scene.json"), serde_json::to_vec(&scene).expect("json")).expect("write");
    let checked = sprig()
        .args(["check", "--seconds", "3", "--message-format", "json"])
        .current_dir(folder.path())
        .output()
        .expect("run");
    let stdout = String::from_utf8_lossy(&checked.stdout);
    let report: serde_json::Value = serde_json::from_str(stdout.lines().next().expect("one line")).expect("json");
    let failed: Vec<&serde_json::Value> =
        report["metrics"].as_array().expect("metrics").iter().filter(|m| m["passed"] == false).collect();
    assert!(failed.is_empty(), "failed metrics: {failed:#?}");
    assert_eq!(checked.status.code(), Some(0), "{stdout}");
    assert!(report["segments"].as_u64().is_some_and(|n| n > 3), "{report}");
}
