//! `sprig check` end to end on built scenes in a temporary build folder: a sound scene passes
//! (exit 0) with one verdict line, or its table with --verbose; a broken asset fails (exit 1) and
//! shows its table; an unreadable one is bad input (exit 2); and the JSON form carries every
//! metric. One scene uses fields written by `sprig sdf` itself, so the runtime's DDS reader is
//! checked against the pipeline's writer.

#[path = "../runtime/tests/support/mod.rs"]
mod support;

use std::path::Path;
use std::process::{Command, Output};

use support::*;

fn sprig(arguments: &[&str], folder: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sprig")).args(arguments).current_dir(folder).output().expect("run sprig")
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// A build folder with a garden (terrain + plants) and a bare terrain scene.
fn two_scenes() -> BuildOut {
    let out = BuildOut::new();
    let (field, float_field) = out.terrain_fields("ground", 96, 96, 8.0, &ground(70.0));
    let fern = out.plant("fern", &[&stem_part("fern-stem", 8), &stem_part("fern-frond", 4)], 3);
    let mut garden = scene("garden");
    garden.terrain = Some(terrain_ref(field.clone(), Some(float_field.clone())));
    garden.plants = vec![instance(&fern, 30.0, 70.0), instance(&fern, 60.0, 70.0)];
    out.scene(&garden);
    let mut bare = scene("bare");
    bare.terrain = Some(terrain_ref(field, Some(float_field)));
    bare.wind = None;
    out.scene(&bare);
    out
}

/// Lines of the full metric table: its header and its judged rows.
fn table_rows(stdout: &str) -> usize {
    stdout.lines().filter(|line| line.trim_start().starts_with("metric ") || line.contains(" ok ")).count()
}

#[test]
fn sound_scenes_pass_with_one_line_each() {
    let out = two_scenes();
    let output = sprig(&["check", "--seconds", "2", "--build-out", "."], out.dir.path());
    let stdout = text(&output.stdout);
    if std::env::var_os("SPRIG_PRINT_REPORT").is_some() {
        println!("{stdout}");
    }
    assert_eq!(output.status.code(), Some(0), "{stdout}{}", text(&output.stderr));
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines.len(), 3, "{stdout}");
    assert!(lines[0].starts_with("pass  bare  ") && lines[0].contains("least margin: "), "{stdout}");
    assert!(lines[1].starts_with("pass  garden  ") && lines[1].contains("least margin: "), "{stdout}");
    assert_eq!(table_rows(&stdout), 0, "{stdout}");
    assert!(!stdout.contains("resolution against accuracy"), "{stdout}");
    assert_eq!(lines[2], "checked 2 scene(s): 2 passed, 0 failed");
}

#[test]
fn verbose_prints_the_table_of_a_passing_scene() {
    let out = two_scenes();
    let output =
        sprig(&["check", "--seconds", "1", "--scene", "garden", "--verbose", "--build-out", "."], out.dir.path());
    let stdout = text(&output.stdout);
    assert_eq!(output.status.code(), Some(0), "{stdout}{}", text(&output.stderr));
    assert!(stdout.starts_with("pass  garden  "), "{stdout}");
    assert!(table_rows(&stdout) > 10, "{stdout}");
    assert!(stdout.contains("plant fern.cantilever.error_8_segments"), "{stdout}");
    assert!(stdout.contains("resolution against accuracy"), "{stdout}");
}

#[test]
fn json_has_one_object_per_scene_with_every_metric() {
    let out = two_scenes();
    let output = sprig(
        &["check", "--seconds", "1", "--scene", "garden", "--message-format", "json"],
        out.dir.path().parent().expect("tmp"),
    );
    // --build-out defaults to build-out/, which is not where this folder is.
    assert_eq!(output.status.code(), Some(2), "{}", text(&output.stderr));
    let build_out = out.dir.path().to_string_lossy().into_owned();
    let output = sprig(
        &[
            "check",
            "--seconds",
            "1",
            "--scene",
            "garden",
            "--scene",
            "bare",
            "--message-format",
            "json",
            "--build-out",
            &build_out,
        ],
        out.dir.path(),
    );
    assert_eq!(output.status.code(), Some(0), "{}", text(&output.stderr));
    let lines: Vec<serde_json::Value> = text(&output.stdout)
        .lines()
        .map(|line| serde_json::from_str(line).expect("one JSON object per line"))
        .collect();
    assert_eq!(lines.len(), 2);
    assert_eq!(lines[0]["scene"], "garden");
    assert_eq!(lines[0]["passed"], true);
    assert_eq!(lines[0]["steps"], 60);
    assert!(lines[0]["check_seconds"].as_f64().is_some_and(|s| s > 0.0), "{}", lines[0]);
    let metrics = lines[0]["metrics"].as_array().expect("metrics");
    for name in ["run.max_joint_depth", "plant fern.static_equilibrium.error", "terrain.smooth.a8_normal_max"] {
        assert!(metrics.iter().any(|m| m["name"] == name), "missing {name}");
    }
    assert!(lines[1]["terrain"]["resolution"].as_array().is_some_and(|rows| rows.len() == 4));
}

#[test]
fn a_check_cut_by_its_time_budget_names_the_case_and_fails() {
    let out = two_scenes();
    let output = sprig(
        &["check", "--seconds", "5", "--scene", "garden", "--time-budget", "0.001", "--build-out", "."],
        out.dir.path(),
    );
    let stdout = text(&output.stdout);
    assert_eq!(output.status.code(), Some(1), "{stdout}{}", text(&output.stderr));
    let verdict = stdout.lines().next().unwrap_or_default();
    assert!(verdict.starts_with("FAIL  garden  ") && verdict.contains("  CUT scene run: cut after "), "{stdout}");
    assert!(verdict.contains("time budget of 0.001 s"), "{stdout}");
    let output = sprig(
        &["check", "--scene", "garden", "--time-budget", "0.001", "--message-format", "json", "--build-out", "."],
        out.dir.path(),
    );
    assert_eq!(output.status.code(), Some(1));
    let line: serde_json::Value = serde_json::from_slice(&output.stdout).expect("one JSON object");
    assert_eq!(line["passed"], false);
    assert_eq!(line["time_budget"], 0.001);
    let timings = line["timings"].as_array().expect("timings");
    assert_eq!(timings[0]["name"], "scene run");
    assert!(timings[0]["seconds"].as_f64().is_some(), "{}", timings[0]);
    assert!(timings.iter().skip(1).all(|t| t["cut"].as_str().is_some_and(|why| why.starts_with("not started"))));
    let metrics = line["metrics"].as_array().expect("metrics");
    assert!(metrics.iter().any(|m| m["name"].as_str().is_some_and(|n| n.starts_with("budget.cut: scene run"))));
    // A budget that cannot be met is refused, not run.
    for budget in ["0", "-1", "NaN"] {
        let output = sprig(&["check", "--time-budget", budget, "--build-out", "."], out.dir.path());
        assert_eq!(output.status.code(), Some(2), "{budget}: {}", text(&output.stderr));
    }
}

#[test]
fn a_plant_buried_in_the_terrain_fails_the_check() {
    let out = two_scenes();
    let mut buried = scene("buried");
    let (field, _) = out.terrain_fields("ground2", 96, 96, 8.0, &ground(70.0));
    buried.terrain = Some(terrain_ref(field, None));
    buried.plants = vec![instance("plants/fern.plant.json", 30.0, 75.0)];
    out.scene(&buried);
    let output = sprig(&["check", "--seconds", "1", "--scene", "buried", "--build-out", "."], out.dir.path());
    let stdout = text(&output.stdout);
    assert_eq!(output.status.code(), Some(1), "{stdout}");
    assert!(stdout.starts_with("FAIL  buried  "), "{stdout}");
    // The worst failure is the buried root, named on the verdict line.
    let verdict = stdout.lines().next().unwrap_or_default();
    assert!(verdict.contains("metric(s) failed  least margin: run.max_root_depth = "), "{stdout}");
    assert!(table_rows(&stdout) > 0, "{stdout}");
    let failing: Vec<&str> = stdout.lines().filter(|line| line.contains("FAILED")).collect();
    assert!(failing.iter().any(|line| line.contains("run.max_root_depth")), "{stdout}");
}

#[test]
fn an_unreadable_asset_is_bad_input_naming_the_file() {
    let out = two_scenes();
    let bytes = std::fs::read(out.path("sdf/ground.dds")).expect("read");
    std::fs::write(out.path("sdf/ground.dds"), &bytes[..bytes.len() - 10]).expect("truncate");
    let output = sprig(&["check", "--seconds", "1", "--build-out", "."], out.dir.path());
    let stdout = text(&output.stdout);
    assert_eq!(output.status.code(), Some(2), "{stdout}");
    assert!(stdout.contains("CANNOT LOAD") && stdout.contains("ground.dds: truncated"), "{stdout}");
}

#[test]
fn bad_arguments_are_refused() {
    let out = two_scenes();
    for arguments in [
        &["check", "--seconds", "0", "--build-out", "."][..],
        &["check", "--seconds", "NaN", "--build-out", "."][..],
        &["check", "--scene", "nowhere", "--build-out", "."][..],
        &["check", "--build-out", "missing"][..],
    ] {
        let output = sprig(arguments, out.dir.path());
        assert_eq!(output.status.code(), Some(2), "{arguments:?}: {}", text(&output.stderr));
        assert!(text(&output.stderr).starts_with("sprig: error: "), "{arguments:?}");
    }
}

#[test]
fn fields_written_by_sprig_sdf_load_and_check() {
    let out = BuildOut::new();
    // Ground: the bottom 40 rows of an 80x80 mask are terrain.
    let mask = image::GrayImage::from_fn(80, 80, |_, y| image::Luma([if y >= 40 { 255 } else { 0 }]));
    mask.save(out.path("ground.tga")).expect("save");
    std::fs::create_dir_all(out.path("sdf")).expect("mkdir");
    let output = sprig(&["sdf", "ground.tga", "-o", "sdf/ground.dds", "-o", "sdf/ground.r32f.dds"], out.dir.path());
    assert_eq!(output.status.code(), Some(0), "{}", text(&output.stderr));
    let fern = out.plant("fern", &[&stem_part("fern-stem", 8)], 0);
    let mut garden = scene("garden");
    garden.terrain = Some(terrain_ref("../sdf/ground.dds.json".into(), Some("../sdf/ground.r32f.dds.json".into())));
    garden.plants = vec![instance(&fern, 40.0, 40.0)];
    out.scene(&garden);
    let output = sprig(&["check", "--seconds", "2", "--build-out", "."], out.dir.path());
    let stdout = text(&output.stdout);
    assert_eq!(output.status.code(), Some(0), "{stdout}{}", text(&output.stderr));
}
