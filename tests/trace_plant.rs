//! Plant assembly: parts attached by declarative data, checked by the runtime's own validator.

mod support;

use sprig::trace::plant::{PartRef, PlantDescription, assemble_plant, plant_json};
use sprig::trace::synthetic::{KnownCurve, StripTexture};
use sprig::trace::{Source, TraceSettings, trace_part};
use sprig_runtime::format::plant::SegmentList;
use support::{one_branch_trace, paint_case, part_input, tga_bytes};

fn traced(name: &str, length: f64, width: f64) -> SegmentList {
    let case = paint_case(
        vec![(KnownCurve::arc([0.0, 0.0], -1.2, 200.0, length, 1.0), width, width / 2.0, StripTexture::soft(3))],
        6.0,
    );
    let painting = tga_bytes(&case.painting);
    let trace = one_branch_trace("main", &case.branches[0].curve.control_points(8.0));
    let input = part_input(
        name,
        Source { name: "p.tga", bytes: &painting },
        Some(Source { name: "p.json", bytes: trace.as_bytes() }),
    );
    trace_part(&input, &TraceSettings::default()).expect("trace").segments
}

/// The fern's two traced parts: a 160 px trunk and an 80 px frond.
fn trunk_and_frond() -> (SegmentList, SegmentList) {
    (traced("trunk", 160.0, 16.0), traced("frond", 80.0, 8.0))
}

/// The two parts as the assembly sees them, with their segment list files.
fn part_refs<'a>(trunk: &'a SegmentList, frond: &'a SegmentList, files: [&'a str; 2]) -> [PartRef<'a>; 2] {
    [
        PartRef { name: "trunk", segments_file: files[0], segments: trunk },
        PartRef { name: "frond", segments_file: files[1], segments: frond },
    ]
}

const DESCRIPTION: &str = r#"
name = "fern"
[[parts]]
name = "frond"
scale = 0.5
attach = { part = "trunk", branch = "main", at_s = 100.0, angle_degrees = -30.0 }
preset = { preset = "floppy", mass_scale = 2.0 }
[[parts]]
name = "trunk"
"#;

#[test]
fn a_described_plant_assembles_parents_first_and_passes_the_runtime_validator() {
    let (trunk, frond) = trunk_and_frond();
    let parts = part_refs(&trunk, &frond, ["trunk.segments.json", "frond.segments.json"]);
    let description = PlantDescription::parse(DESCRIPTION, "fern.plant.toml").expect("parse");
    let plant = assemble_plant(&description, &parts, "fern.plant.toml").expect("assemble");
    assert_eq!(plant.parts[0].segments, "trunk.segments.json");
    assert!(plant.parts[0].attach.is_none());
    let attach = plant.parts[1].attach.as_ref().expect("attached");
    assert_eq!((attach.part, attach.branch), (0, 0));
    let segment = &trunk.branches[0].segments[attach.segment as usize];
    let s = segment.s_range[0] + attach.at * (segment.s_range[1] - segment.s_range[0]);
    assert!((s - 100.0).abs() < 1e-3, "{s}");
    assert!((attach.angle + 30f32.to_radians()).abs() < 1e-6);
    assert_eq!(plant.parts[1].scale, 0.5);
    assert_eq!(plant.parts[1].preset.stiffness_scale, 0.25);
    assert_eq!(plant.parts[1].preset.damping_scale, 0.5);
    assert_eq!(plant.parts[1].preset.mass_scale, 2.0);
    sprig_runtime::load::validate_plant(
        std::path::Path::new("fern.plant.json"),
        &plant,
        &[trunk.clone(), frond.clone()],
    )
    .expect("the runtime accepts it");
    // Deterministic bytes that read back as the same plant.
    let bytes = plant_json(&plant);
    assert_eq!(bytes, plant_json(&assemble_plant(&description, &parts, "f").expect("again")));
    let back: sprig_runtime::format::plant::Plant = serde_json::from_slice(&bytes).expect("json");
    assert_eq!(back, plant);
}

#[test]
fn bad_descriptions_are_refused_naming_the_part() {
    let (trunk, frond) = trunk_and_frond();
    let parts = part_refs(&trunk, &frond, ["t.json", "f.json"]);
    for (text, expected) in [
        ("name = \"x\"\n[[parts]]\nname = \"trunk\"\n[[parts]]\nname = \"frond\"\n", "exactly one part"),
        ("name = \"x\"\n[[parts]]\nname = \"ghost\"\n", "\"ghost\" has no traced segment list"),
        (
            "name = \"x\"\n[[parts]]\nname = \"trunk\"\n[[parts]]\nname = \"frond\"\nattach = { part = \"trunk\", branch = \"nope\", at_s = 1.0 }\n",
            "branch \"nope\"",
        ),
        (
            "name = \"x\"\n[[parts]]\nname = \"trunk\"\n[[parts]]\nname = \"frond\"\nattach = { part = \"trunk\", at_s = 900.0 }\n",
            "at_s 900 is outside",
        ),
        (
            "name = \"x\"\n[[parts]]\nname = \"trunk\"\nattach = { part = \"frond\", at_s = 1.0 }\n[[parts]]\nname = \"frond\"\nattach = { part = \"trunk\", at_s = 1.0 }\n",
            "exactly one part",
        ),
        ("name = \"x\"\n[[parts]]\nname = \"trunk\"\ncolour = 3\n", "colour"),
    ] {
        let error =
            PlantDescription::parse(text, "p.toml").and_then(|d| assemble_plant(&d, &parts, "p.toml")).expect_err(text);
        assert!(error.contains("p.toml") && error.contains(expected), "{text}: {error}");
    }
}
