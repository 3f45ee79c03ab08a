//! `sprig trace` as an artist runs it, in a temporary folder.

mod support;

use sprig::trace::synthetic::KnownCurve;
use support::{sprig_trace, write_twig};

fn project() -> (tempfile::TempDir, std::path::PathBuf, std::path::PathBuf) {
    let (folder, part, trace, _) = project_with_curve();
    (folder, part, trace)
}

fn project_with_curve() -> (tempfile::TempDir, std::path::PathBuf, std::path::PathBuf, KnownCurve) {
    let folder = tempfile::tempdir().expect("temp dir");
    let (part, trace, curve) = write_twig(folder.path());
    (folder, part, trace, curve)
}

#[test]
fn trace_writes_every_output_and_exits_zero() {
    let (folder, part, trace) = project();
    let out = folder.path().join("out");
    let status = sprig_trace(&part, &trace, &out).status().expect("run");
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
    // The TGA beside it holds the same texels, and the branch's rectangle is not empty.
    let tga = image::open(out.join("twig.strip.tga")).expect("tga").to_rgba8();
    assert_eq!((tga.width(), tga.height()), (list.strip.width, list.strip.height));
    let sprig_runtime::load::DdsTexels::Rgba8(texels) = &strip.texels else { panic!("strip is not RGBA8") };
    let level0 = (strip.width * strip.height * 4) as usize;
    assert_eq!(&texels[..level0], tga.as_raw().as_slice());
    let [x, y, w, h] = list.branches[0].strip_rect;
    let opaque = (y..y + h)
        .flat_map(|ty| (x..x + w).map(move |tx| (tx, ty)))
        .filter(|&(tx, ty)| tga.get_pixel(tx, ty)[3] == 255);
    // The twig tapers from 14 to 8 px in an 18-row rectangle: at least 8 of 18 rows are opaque.
    assert!(opaque.count() as u32 > w * h / 3, "the strip rectangle is mostly transparent");
    // Edge extension: over the rectangle and its bleed ring, transparent texels carry the
    // branch's colour, not black, so bilinear filtering at run time shows no dark fringe.
    let bleed = list.strip.bleed;
    assert!((2..=4).contains(&bleed), "bleed {bleed}");
    for ty in y - bleed..y + h + bleed {
        for tx in x - bleed..x + w + bleed {
            let texel = tga.get_pixel(tx, ty).0;
            assert!(texel[0] > 40, "texel ({tx}, {ty}) {texel:?} is dark");
        }
    }
}

#[test]
fn a_failed_gate_exits_one_and_reports_json() {
    let (folder, part, trace) = project();
    let out = folder.path().join("out");
    let output = sprig_trace(&part, &trace, &out)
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
    let output = sprig_trace(&part, &bad, &out).output().expect("run");
    assert_eq!(output.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("bad.json") && stderr.contains("\"x\""), "{stderr}");
    assert!(!out.exists());
}

#[test]
fn preview_writes_a_png_with_the_painting_reskin_and_heat_map_side_by_side() {
    let (folder, part, trace, curve) = project_with_curve();
    let out = folder.path().join("out");
    let status = sprig_trace(&part, &trace, &out).arg("--preview").status().expect("run");
    assert!(status.success());
    let painting = image::open(&part).expect("painting");
    let preview = image::open(out.join("twig.preview.png")).expect("preview png");
    assert!(preview.width() >= 3 * painting.width() && preview.height() > painting.height());
    let (painting, preview) = (painting.to_rgba8(), preview.to_rgba8());
    let (panels, zoom) = sprig::trace::preview::panel_layout(painting.width(), painting.height());
    let at = |panel: usize, p: [f64; 2]| {
        let x = panels[panel][0] + (p[0] * f64::from(zoom)) as u32;
        let y = panels[panel][1] + (p[1] * f64::from(zoom)) as u32;
        preview.get_pixel(x, y).0
    };
    // The spine is drawn in red over the painting: within a pixel of the true centreline.
    let is_red = |c: [u8; 4]| c[0] > 200 && c[1] < 120 && c[2] < 120;
    for s in [20.0, 60.0, 100.0] {
        let p = curve.point(s);
        let near = [-1.0, 0.0, 1.0].iter().flat_map(|&dx| [-1.0, 0.0, 1.0].map(|dy| [p[0] + dx, p[1] + dy]));
        assert!(near.into_iter().any(|q| is_red(at(0, q))), "no spine drawn near {p:?}");
    }
    // Inside the branch, off the overlay lines: the re-skin panel shows the painting's colour and
    // the difference panel is dark.
    let (mut colour_error, mut heat, mut count) = (0.0, 0.0, 0.0);
    for step in 1..12 {
        let s = f64::from(step) * 10.0;
        let (p, q) = (curve.point(s), curve.point(s + 0.5));
        let normal = [-(q[1] - p[1]) * 2.0, (q[0] - p[0]) * 2.0];
        for side in [-2.5, 2.5] {
            let point = [p[0] + side * normal[0], p[1] + side * normal[1]];
            let original = painting.get_pixel(point[0] as u32, point[1] as u32).0;
            let skinned = at(1, point);
            colour_error += (0..3).map(|c| f64::from(original[c].abs_diff(skinned[c]))).sum::<f64>() / 3.0 / 255.0;
            heat += f64::from(at(2, point)[0]) / 255.0;
            count += 1.0;
        }
    }
    assert!(colour_error / count < 0.05, "re-skin panel differs from the painting by {}", colour_error / count);
    assert!(heat / count < 0.3, "difference panel is bright inside the branch: {}", heat / count);
    // Without --preview no PNG is written.
    let plain = folder.path().join("plain");
    assert!(sprig_trace(&part, &trace, &plain).status().expect("run").success());
    assert!(!plain.join("twig.preview.png").exists());
}
