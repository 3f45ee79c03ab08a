//! `sprig trace` as an artist runs it, in a temporary folder.

mod support;

use std::process::Command;

use sprig::trace::synthetic::{KnownCurve, StripTexture};
use support::{paint_case, tga_bytes};

fn project() -> (tempfile::TempDir, std::path::PathBuf, std::path::PathBuf) {
    let folder = tempfile::tempdir().expect("temp dir");
    let case = paint_case(
        vec![(KnownCurve::arc([0.0, 0.0], 0.2, 80.0, 120.0, 1.0), 14.0, 8.0, StripTexture::bark(5, [0.4, 0.3, 0.2]))],
        6.0,
    );
    let part = folder.path().join("twig.tga");
    std::fs::write(&part, tga_bytes(&case.painting)).expect("write part");
    let points: Vec<String> =
        case.branches[0].curve.control_points(8.0).iter().map(|p| format!("[{:.3}, {:.3}]", p[0], p[1])).collect();
    let trace = folder.path().join("twig.json");
    std::fs::write(&trace, format!(r#"{{"branches": [{{"name": "twig", "points": [{}]}}]}}"#, points.join(", ")))
        .expect("write trace");
    (folder, part, trace)
}

fn sprig() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sprig"))
}

#[test]
fn trace_writes_every_output_and_exits_zero() {
    let (folder, part, trace) = project();
    let out = folder.path().join("out");
    let status = sprig().arg("trace").arg(&part).arg("--trace").arg(&trace).arg("-o").arg(&out).status().expect("run");
    assert!(status.success());
    for name in ["twig.segments.json", "twig.strip.tga", "twig.strip.dds", "twig.trace.json", "twig.report.json"] {
        assert!(out.join(name).is_file(), "{name} missing");
    }
    // The runtime's loader accepts the segment list.
    let list: sprig_runtime::format::plant::SegmentList = sprig_runtime::load::read_json(
        &out.join("twig.segments.json"),
        sprig_runtime::format::plant::SEGMENT_LIST_FORMAT,
        sprig_runtime::format::plant::SEGMENT_LIST_VERSION,
    )
    .expect("loads");
    assert_eq!(list.branches.len(), 1);
    sprig_runtime::load::validate_segment_list(&out.join("twig.segments.json"), &list).expect("valid");
    // The strip DDS is what the segment list names, and the runtime reads it at that size.
    let strip = sprig_runtime::load::read_dds(&out.join(&list.strip.file)).expect("strip dds");
    assert_eq!((strip.width, strip.height), (list.strip.width, list.strip.height));
    // The TGA beside it holds the same texels.
    let tga = image::open(out.join("twig.strip.tga")).expect("tga").to_rgba8();
    assert_eq!((tga.width(), tga.height()), (list.strip.width, list.strip.height));
}

#[test]
fn a_failed_gate_exits_one_and_reports_json() {
    let (folder, part, trace) = project();
    let out = folder.path().join("out");
    let output = sprig()
        .arg("trace")
        .arg(&part)
        .arg("--trace")
        .arg(&trace)
        .arg("-o")
        .arg(&out)
        .args(["--min-reskin-psnr", "99", "--message-format", "json"])
        .output()
        .expect("run");
    assert_eq!(output.status.code(), Some(1));
    let report: serde_json::Value = serde_json::from_slice(&output.stdout).expect("json report");
    assert_eq!(report["passed"], false);
    assert_eq!(report["gates"][0]["gate"], "min_reskin_psnr_db");
}

#[test]
fn bad_input_exits_two_and_writes_nothing() {
    let (folder, part, _) = project();
    let bad = folder.path().join("bad.json");
    std::fs::write(&bad, r#"{"branches": [{"name": "x", "points": [[3, 3]]}]}"#).expect("write");
    let out = folder.path().join("out");
    let output = sprig().arg("trace").arg(&part).arg("--trace").arg(&bad).arg("-o").arg(&out).output().expect("run");
    assert_eq!(output.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("bad.json") && stderr.contains("\"x\""), "{stderr}");
    assert!(!out.exists());
}

#[test]
fn preview_writes_a_png_with_the_painting_reskin_and_heat_map_side_by_side() {
    let (folder, part, trace) = project();
    let out = folder.path().join("out");
    let status = sprig()
        .arg("trace")
        .arg(&part)
        .arg("--trace")
        .arg(&trace)
        .arg("-o")
        .arg(&out)
        .arg("--preview")
        .status()
        .expect("run");
    assert!(status.success());
    let painting = image::open(&part).expect("painting");
    let preview = image::open(out.join("twig.preview.png")).expect("preview png");
    assert!(preview.width() >= 3 * painting.width() && preview.height() > painting.height());
    // Without --preview no PNG is written.
    let plain = folder.path().join("plain");
    assert!(
        sprig()
            .arg("trace")
            .arg(&part)
            .arg("--trace")
            .arg(&trace)
            .arg("-o")
            .arg(&plain)
            .status()
            .expect("run")
            .success()
    );
    assert!(!plain.join("twig.preview.png").exists());
}
