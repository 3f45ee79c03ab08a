//! A small project for the preview tests: two synthetic traced parts assembled into a plant in a
//! scene, and optionally a part whose trace is broken (in its own plant), so the gallery has a
//! red card to show.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

#[path = "../graph_support/mod.rs"]
mod graph_support;
#[path = "../support/mod.rs"]
mod support;

pub use graph_support::Project;

/// Paints an arc part and writes its painting and JSON trace under `plants/`.
pub fn arc_part(project: &Project, name: &str, bend: f64, length: f64) {
    for (path, bytes) in support::arc_part_files(name, bend, length) {
        project.write(&path, &bytes);
    }
}

/// Writes `plants/NAME.json`, a one-branch trace through `points`.
pub fn write_trace(project: &Project, name: &str, points: &[[f64; 2]]) {
    project.write(&format!("plants/{name}.json"), support::one_branch_trace("main", points).as_bytes());
}

const PLANTS: &str = r#"
[defaults.plant-part]
max_segment_length = 10.0
preview = true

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

const BROKEN: &str = r#"
[plant-part.snag]
painting = "snag.tga"
trace = "snag.json"

[plant.weed]
parts = [{ name = "snag" }]
"#;

/// The garden: `scene:garden` with `plant:bush` (parts `twig`, `leaf`); with `broken`, also
/// `plant:weed` whose only part `snag` has a trace the tracer refuses (no branches).
pub fn garden(broken: bool) -> Project {
    let project = Project::empty();
    arc_part(&project, "twig", 0.2, 80.0);
    arc_part(&project, "leaf", 0.4, 40.0);
    let mut plants = PLANTS.to_owned();
    if broken {
        arc_part(&project, "snag", 0.3, 50.0);
        project.write("plants/snag.json", br#"{"branches": []}"#);
        plants.push_str(BROKEN);
    }
    project.write("plants/sprig.toml", plants.as_bytes());
    project.write("masks/ground.tga", &graph_support::disc_tga(96, 64, (48.0, 90.0), 50.0));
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

/// `sprig preview -C PROJECT ARGS...`.
pub fn preview(project: &Project, args: &[&str]) -> Command {
    let mut command = Command::new(env!("CARGO_BIN_EXE_sprig"));
    command.arg("preview").arg("-C").arg(project.root()).args(args);
    command.env_remove("MAKEFLAGS").env_remove("MFLAGS").env_remove("CARGO_MAKEFLAGS");
    command
}

pub fn text(output: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&output.stdout), String::from_utf8_lossy(&output.stderr))
}

/// The folder a test keeps what it wants a person to look at (screenshots): under target/.
pub fn artefact_folder(test: &str) -> PathBuf {
    let folder = Path::new(env!("CARGO_MANIFEST_DIR")).join("target").join("test-artefacts").join(test);
    std::fs::create_dir_all(&folder).expect("artefact folder");
    folder
}

/// Every `src="..."` and `href="..."` of a page, without query strings.
pub fn references(page: &str) -> Vec<String> {
    let mut found = Vec::new();
    for attribute in ["src=\"", "href=\""] {
        let mut rest = page;
        while let Some(start) = rest.find(attribute) {
            rest = &rest[start + attribute.len()..];
            let end = rest.find('"').expect("closing quote");
            let value = &rest[..end];
            found.push(value.split('?').next().unwrap_or(value).replace("&amp;", "&"));
            rest = &rest[end..];
        }
    }
    found
}
