//! The trace stage end to end on synthetic parts: a JSON hand trace in, a segment list, strip,
//! trace and report out; the rest-pose re-skin reproduces the painting.

mod support;

use sprig::trace::synthetic::{KnownCurve, StripTexture};
use sprig::trace::{PartInput, Source, TraceSettings, trace_part};
use support::{Case, paint_case, tga_bytes};

/// A curved main branch with a side branch leaving it at 50 degrees.
fn forked_case() -> Case {
    let main = KnownCurve::arc([0.0, 200.0], -1.4, 160.0, 220.0, 1.0);
    let attach = main.point(90.0);
    let tangent = main.tangent(90.0);
    let angle = tangent[1].atan2(tangent[0]) - 50f64.to_radians();
    let side = KnownCurve::arc(attach, angle, 90.0, 110.0, -1.0);
    paint_case(
        vec![
            (main, 20.0, 10.0, StripTexture::bark(3, [0.45, 0.3, 0.18])),
            (side, 11.0, 5.0, StripTexture::bark(4, [0.4, 0.32, 0.2])),
        ],
        8.0,
    )
}

fn json_trace(case: &Case, spacing: f64) -> String {
    let points = |index: usize| {
        case.branches[index]
            .curve
            .control_points(spacing)
            .iter()
            .map(|p| format!("[{:.3}, {:.3}]", p[0], p[1]))
            .collect::<Vec<_>>()
            .join(", ")
    };
    format!(
        r#"{{"image": "fork.tga", "origin": "top-left", "pixel_center": 0.5, "branches": [
            {{"name": "main", "points": [{}]}},
            {{"name": "side", "parent": "main", "attach_s": 90.0, "points": [{}]}}]}}"#,
        points(0),
        points(1)
    )
}

#[test]
fn a_json_traced_fork_gives_faithful_segments_and_a_reskin_that_reproduces_the_painting() {
    let case = forked_case();
    let painting = tga_bytes(&case.painting);
    let trace = json_trace(&case, 8.0);
    let input = PartInput {
        name: "fork",
        painting: Source { name: "fork.tga", bytes: &painting },
        trace: Some(Source { name: "fork.trace.json", bytes: trace.as_bytes() }),
        depth: None,
        preview: false,
    };
    let settings = TraceSettings::default();
    let traced = trace_part(&input, &settings).expect("trace");
    let list = &traced.segments;
    assert_eq!(list.branches.len(), 2);
    for (branch, painted) in list.branches.iter().zip(&case.branches) {
        let true_length = painted.curve.length();
        assert!(
            (f64::from(branch.length) - true_length).abs() < 0.5,
            "{}: {} vs {true_length}",
            branch.name,
            branch.length
        );
        let mut s = 0.0f32;
        for (index, segment) in branch.segments.iter().enumerate() {
            assert!(segment.length <= settings.max_segment_length as f32 + 1e-3);
            assert_eq!(segment.s_range[0], s);
            s = segment.s_range[1];
            // Joints chain: each segment starts where the previous one ends.
            if index > 0 {
                let previous = &branch.segments[index - 1];
                let end = [
                    previous.start[0] + previous.length * previous.angle.cos(),
                    previous.start[1] + previous.length * previous.angle.sin(),
                ];
                assert!((end[0] - segment.start[0]).abs() < 1e-3 && (end[1] - segment.start[1]).abs() < 1e-3);
            }
            // Thickness against the painted width at the same arc length (away from the junction).
            let mid = f64::from(segment.s_range[0]);
            if mid > 20.0 && (branch.name == "side" || !(70.0..115.0).contains(&mid)) {
                let expected = painted.width_at(mid);
                assert!(
                    (f64::from(segment.thickness_start) - expected).abs() <= 0.25,
                    "{} segment {index}: thickness {} vs {expected}",
                    branch.name,
                    segment.thickness_start
                );
            }
        }
        assert!((s - branch.length).abs() < 1e-3);
        // Stiff at the root, soft at the tip.
        assert!(branch.segments[0].stiffness > 4.0 * branch.segments.last().expect("segments").stiffness);
    }
    assert_eq!(list.branches[1].parent, Some(0));
    let side_first = &list.branches[1].segments[0];
    let parent_segment = &list.branches[0].segments[list.branches[1].parent_segment.expect("attached") as usize];
    let relative = side_first.angle - parent_segment.angle;
    assert!((relative - side_first.relative_angle).abs() < 1e-4);
    // Measured 29.1 dB (33.8 dB where the painting is opaque, 25.8 dB on the antialiased outline).
    // The floor is what two resamplings cost on this bark texture (up to 0.18 cycles/px across
    // the branch): the strip is one, and the re-skin samples the 8-bit strip bilinearly like a
    // GPU, at arbitrary phases, which alone attenuates 0.18 c/px detail by up to 16%. The
    // grid-aligned test below shows the geometry itself is exact.
    assert!(traced.report.reskin_psnr_db >= 27.0, "re-skin {:.2} dB", traced.report.reskin_psnr_db);
    eprintln!("fork re-skin PSNR {:.2} dB, warnings {:?}", traced.report.reskin_psnr_db, traced.report.warnings);
}

#[test]
fn tracing_twice_gives_identical_bytes() {
    let case = forked_case();
    let painting = tga_bytes(&case.painting);
    let trace = json_trace(&case, 8.0);
    let input = PartInput {
        name: "fork",
        painting: Source { name: "fork.tga", bytes: &painting },
        trace: Some(Source { name: "fork.trace.json", bytes: trace.as_bytes() }),
        depth: None,
        preview: false,
    };
    let first = trace_part(&input, &TraceSettings::default()).expect("trace");
    let second = trace_part(&input, &TraceSettings::default()).expect("trace");
    assert_eq!(first.files, second.files);
}

#[test]
fn the_written_trace_reads_back_to_the_same_segments() {
    let case = forked_case();
    let painting = tga_bytes(&case.painting);
    let trace = json_trace(&case, 8.0);
    let run = |trace: &[u8]| {
        let input = PartInput {
            name: "fork",
            painting: Source { name: "fork.tga", bytes: &painting },
            trace: Some(Source { name: "fork.trace.json", bytes: trace }),
            depth: None,
            preview: false,
        };
        trace_part(&input, &TraceSettings::default()).expect("trace")
    };
    let first = run(trace.as_bytes());
    let written = &first.files.iter().find(|file| file.name == "fork.trace.json").expect("trace file").bytes;
    let second = run(written);
    for (a, b) in first.segments.branches.iter().zip(&second.segments.branches) {
        assert_eq!(a.segments.len(), b.segments.len());
        for (x, y) in a.segments.iter().zip(&b.segments) {
            assert!((x.start[0] - y.start[0]).abs() < 0.01 && (x.start[1] - y.start[1]).abs() < 0.01);
        }
    }
}

#[test]
fn bad_traces_are_refused_with_the_file_and_branch_named() {
    let case = forked_case();
    let painting = tga_bytes(&case.painting);
    for (trace, expected) in [
        (r#"{"branches": [{"name": "a", "points": [[1, 1]]}]}"#, "\"a\" has 1 point(s)"),
        (r#"{"branches": [{"name": "a", "points": [[1, 1], [9000, 2]]}]}"#, "outside"),
        (r#"{"branches": [{"name": "a", "parent": "b", "points": [[1, 1], [5, 5]]}]}"#, "not a branch"),
        (
            r#"{"branches": [{"name": "a", "points": [[1, 1], [5, 5]]}, {"name": "b", "parent": "a", "attach_s": 50, "points": [[1, 1], [5, 5]]}]}"#,
            "only 5.7 px long",
        ),
        (r#"{"branches": [{"name": "a", "points": [[1, 1], [5, 5]], "wobble": 1}]}"#, "wobble"),
        ("not json", "not a valid trace"),
    ] {
        let input = PartInput {
            name: "fork",
            painting: Source { name: "fork.tga", bytes: &painting },
            trace: Some(Source { name: "bad.json", bytes: trace.as_bytes() }),
            depth: None,
            preview: false,
        };
        let error = trace_part(&input, &TraceSettings::default()).expect_err(trace);
        let message = format!("{error:#}");
        assert!(message.contains("bad.json") && message.contains(expected), "{trace}: {message}");
        assert_eq!(sprig::error::exit_code_for(&error), 2);
    }
}

#[test]
fn a_painting_without_alpha_is_refused() {
    let rgb = image::RgbImage::new(8, 8);
    let mut bytes = Vec::new();
    image::DynamicImage::ImageRgb8(rgb)
        .write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::Tga)
        .expect("encode");
    let input = PartInput {
        name: "flat",
        painting: Source { name: "flat.tga", bytes: &bytes },
        trace: Some(Source { name: "t.json", bytes: br#"{"branches": [{"name": "a", "points": [[1, 1], [5, 5]]}]}"# }),
        depth: None,
        preview: false,
    };
    let message = format!("{:#}", trace_part(&input, &TraceSettings::default()).expect_err("no alpha"));
    assert!(message.contains("flat.tga") && message.contains("no alpha"), "{message}");
}

#[test]
fn settings_with_unknown_keys_or_bad_values_are_refused() {
    let unknown: Result<TraceSettings, _> = toml::from_str("max_segment_lenght = 3.0");
    assert!(unknown.expect_err("typo").to_string().contains("max_segment_lenght"));
    let settings: TraceSettings = toml::from_str("max_segment_length = 0.0\n[growth]\ntau = -1.0").expect("parse");
    let problem = settings.validate().expect_err("bad values");
    assert!(problem.contains("max_segment_length") && problem.contains("growth.tau"), "{problem}");
}

#[test]
fn a_grid_aligned_branch_reskins_exactly_so_the_pixel_conventions_agree() {
    // Spine on pixel edges, starting at a pixel corner: every resampling lands on texel centres,
    // so any half-pixel disagreement between straightening and skinning would show at once.
    let case = paint_case(
        vec![(KnownCurve::line([0.0, 0.0], 0.0, 80.0), 10.0, 10.0, StripTexture::bark(3, [0.45, 0.3, 0.18]))],
        8.0,
    );
    let painting = tga_bytes(&case.painting);
    let points = case.branches[0].curve.control_points(8.0);
    let trace = format!(
        r#"{{"branches": [{{"name": "main", "points": [{}]}}]}}"#,
        points.iter().map(|p| format!("[{}, {}]", p[0], p[1])).collect::<Vec<_>>().join(", ")
    );
    let input = PartInput {
        name: "line",
        painting: Source { name: "line.tga", bytes: &painting },
        trace: Some(Source { name: "line.json", bytes: trace.as_bytes() }),
        depth: None,
        preview: false,
    };
    let traced = trace_part(&input, &TraceSettings::default()).expect("trace");
    assert!(traced.report.reskin_psnr_db >= 55.0, "{:.2} dB", traced.report.reskin_psnr_db);
}
