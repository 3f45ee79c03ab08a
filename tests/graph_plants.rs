//! Plants through the graph: painted parts traced (`plant-part`), assembled (`plant`) and placed
//! in a scene that `sprig check` loads and simulates. Paintings and traces are synthetic (the
//! tracer's own test helpers), so the expected geometry is known.

mod graph_support;
mod support;

use graph_support::{Project, disc_tga};
use sprig_runtime::format::plant::{Plant, SegmentList};

fn arc_part(project: &Project, name: &str, bend: f64, length: f64) {
    for (path, bytes) in support::arc_part_files(name, bend, length) {
        project.write(&path, &bytes);
    }
}

const MANIFEST: &str = r#"
[defaults.plant-part]
max_segment_length = 10.0

[plant-part.twig]
painting = "twig.tga"
trace = "twig.json"

[plant-part.leaf]
painting = "leaf.tga"
trace = "leaf.json"

[plant.bush]
parts = [
  { name = "twig" },
  { name = "leaf", scale = 0.5, attach = { part = "twig", branch = "main", segment = 2, at = 0.5, angle_degrees = 30.0 } },
]
"#;

fn garden() -> Project {
    let project = Project::empty();
    arc_part(&project, "twig", 0.2, 80.0);
    arc_part(&project, "leaf", 0.4, 40.0);
    project.write("plants/sprig.toml", MANIFEST.as_bytes());
    project.write("masks/ground.tga", &disc_tga(96, 64, (48.0, 90.0), 50.0));
    project.write(
        "sprig.toml",
        br#"
[sdf.ground]
source = "masks/ground.tga"

[scene.garden]
terrain = { field = "ground" }
plants = [{ plant = "bush", position = [40.0, 30.0] }]
"#,
    );
    project
}

#[test]
fn a_scene_with_plants_builds_its_parts_and_assembly_and_passes_the_runtime_check() {
    let project = garden();
    let built = project.built(&["build"]);
    assert_eq!(built, ["plant-part:leaf", "plant-part:twig", "plant:bush", "scene:garden", "sdf:ground"]);
    let plant: Plant =
        serde_json::from_slice(&std::fs::read(project.out("plants/bush.plant.json")).expect("plant")).expect("a plant");
    assert_eq!(plant.parts.len(), 2);
    assert_eq!(plant.parts[0].segments, "../parts/twig.segments.json");
    let attach = plant.parts[1].attach.as_ref().expect("attached");
    assert_eq!((attach.part, attach.branch, attach.segment), (0, 0, 2));
    let twig: SegmentList =
        serde_json::from_slice(&std::fs::read(project.out("parts/twig.segments.json")).expect("segments"))
            .expect("list");
    assert!(twig.branches[0].segments.len() >= 8, "{} segments", twig.branches[0].segments.len());
    assert!(twig.branches[0].segments.iter().all(|segment| segment.length <= 10.0 + 1e-3));
    for file in ["twig.strip.tga", "twig.strip.dds", "twig.trace.json", "twig.report.json"] {
        assert!(project.out(&format!("parts/{file}")).is_file(), "{file}");
    }
    let check = std::process::Command::new(env!("CARGO_BIN_EXE_sprig"))
        .args(["check", "--seconds", "1", "--build-out"])
        .arg(project.root().join("build-out"))
        .output()
        .expect("check");
    assert!(
        check.status.success(),
        "{}{}",
        String::from_utf8_lossy(&check.stdout),
        String::from_utf8_lossy(&check.stderr)
    );
}

#[test]
fn a_new_trace_rebuilds_its_part_and_plant_and_identical_bytes_stop_there() {
    let project = garden();
    project.ok(&["build"]);
    // A trace through the same curve, sampled differently: new segments, and a plant file whose
    // bytes (paths and attachment) do not change, so the scene is cut off.
    arc_part(&project, "leaf", 0.45, 40.0);
    assert_eq!(project.built(&["build"]), ["plant-part:leaf", "plant:bush"]);
}

#[test]
fn plant_errors_name_the_part_and_the_problem() {
    let project = garden();
    project.write("plants/sprig.toml", MANIFEST.replace("{ name = \"twig\" }", "{ name = \"twgi\" }").as_bytes());
    let run = project.sprig(&["build"]);
    assert_eq!(run.code(), 2, "{}", run.all());
    assert!(run.stderr().contains("plant 'bush': no asset is named 'twgi'"), "{}", run.all());
    project.write("plants/sprig.toml", MANIFEST.replace("segment = 2", "segment = 99").as_bytes());
    let run = project.sprig(&["build"]);
    assert_eq!(run.code(), 1, "{}", run.all());
    assert!(run.stderr().contains("sprig: error: plant:bush"), "{}", run.all());
    assert!(run.stderr().contains("99"), "{}", run.all());
}
