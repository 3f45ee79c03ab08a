//! The committed sample plants in `assets-src/plants/`: every part traces (hand JSON, hand SVG or
//! automatically) without warnings beyond the automatic trace's, and both plants assemble into
//! what the runtime accepts.

mod support;

use std::path::Path;

use sprig::trace::plant::{PartRef, PlantDescription, assemble_plant};
use sprig::trace::{TraceSettings, trace_part};
use sprig_runtime::format::plant::SegmentList;
use support::{SAMPLE_PARTS, SamplePart, samples_folder};

fn trace(name: &str) -> (SegmentList, sprig::trace::TraceReport) {
    let part = SamplePart::read(name);
    let traced =
        trace_part(&part.input(), &TraceSettings::default()).unwrap_or_else(|error| panic!("{name}: {error:#}"));
    (traced.segments, traced.report)
}

#[test]
fn every_sample_part_traces_and_both_plants_assemble() {
    let names = SAMPLE_PARTS;
    let traced: Vec<(SegmentList, sprig::trace::TraceReport)> = names.iter().map(|name| trace(name)).collect();
    for (name, (_, report)) in names.iter().zip(&traced) {
        let unexpected: Vec<&str> =
            report.warnings.iter().map(|w| w.code.as_str()).filter(|code| *code != "auto-trace").collect();
        assert!(unexpected.is_empty(), "{name}: {unexpected:?}");
        eprintln!("{name}: {} branches, re-skin {:.1} dB", report.branches.len(), report.reskin_psnr_db);
        assert!(report.reskin_psnr_db > 25.0, "{name}: {:.1} dB", report.reskin_psnr_db);
    }
    assert_eq!(traced[2].1.trace_source, sprig::trace::document::TraceSource::Auto);
    assert_eq!(traced[3].1.trace_source, sprig::trace::document::TraceSource::Svg);
    let files: Vec<String> = names.iter().map(|name| format!("{name}.segments.json")).collect();
    let parts: Vec<PartRef> = names
        .iter()
        .zip(&traced)
        .zip(&files)
        .map(|((name, (segments, _)), file)| PartRef { name, segments_file: file, segments })
        .collect();
    for plant_file in ["fern.plant.toml", "willow.plant.toml"] {
        let text = std::fs::read_to_string(samples_folder().join(plant_file)).expect("plant description");
        let description = PlantDescription::parse(&text, plant_file).expect("parses");
        let plant = assemble_plant(&description, &parts, plant_file).expect("assembles");
        assert!(plant.parts.len() >= 3, "{plant_file}");
        let lists: Vec<SegmentList> = plant
            .parts
            .iter()
            .map(|part| traced[files.iter().position(|f| *f == part.segments).expect("known part")].0.clone())
            .collect();
        sprig_runtime::load::validate_plant(Path::new(plant_file), &plant, &lists).expect("runtime accepts");
    }
}
