//! The check on synthetic built scenes: a sound scene passes every metric, and the terrain
//! measurements come out within their bounds.

mod support;

use sprig_runtime::check::{CheckSettings, check_scene};
use sprig_runtime::load::{self, LoadOptions};
use support::*;

fn garden(out: &BuildOut) -> std::path::PathBuf {
    let (field, float_field) = out.terrain_fields("ground", 160, 128, 8.0, &|x, y| {
        // Rolling hills: smooth, gently curved ground around y = 100.
        y - (100.0 + 6.0 * (x / 23.0).sin())
    });
    let fern = out.plant("fern", &[&stem_part("fern-stem", 12), &stem_part("fern-frond", 6)], 5);
    let mut scene = scene("garden");
    scene.terrain = Some(terrain_ref(field, Some(float_field)));
    let surface = |x: f32| 100.0 + 6.0 * (x / 23.0).sin();
    scene.plants = vec![instance(&fern, 30.0, surface(30.0)), instance(&fern, 120.0, surface(120.0))];
    out.scene(&scene)
}

#[test]
fn a_sound_scene_passes_every_check() {
    let out = BuildOut::new();
    let path = garden(&out);
    let loaded = load::load_scene(&path, Some(out.dir.path()), LoadOptions::ALL).expect("load");
    let report = check_scene(&loaded, &CheckSettings { seconds: 4.0, ..CheckSettings::default() }, &mut |_| {});
    if std::env::var_os("SPRIG_PRINT_REPORT").is_some() {
        println!("{}", serde_json::to_string_pretty(&report).expect("json"));
    }
    let failed: Vec<_> = report.metrics.iter().filter(|m| !m.passed).collect();
    assert!(failed.is_empty(), "failed: {failed:#?}");
    assert!(report.passed);
    assert_eq!(report.steps, 240);
    assert_eq!(report.plants, 2);
    let terrain = report.terrain.expect("terrain report");
    assert_eq!(terrain.resolution.len(), 4);
}
