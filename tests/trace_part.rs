//! The trace stage end to end on synthetic parts: a JSON hand trace in, a segment list, strip,
//! trace and report out; the rest-pose re-skin reproduces the painting.

mod support;

use sprig::trace::synthetic::{KnownCurve, StripTexture};
use sprig::trace::{PartInput, Source, TraceSettings, trace_part};
use support::{Case, has_warning, json_points, one_branch_trace, paint_case, part_input, tga_bytes, y_fork_curves};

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

/// The fork's hand trace, as a JSON trace drawn on `fork.tga`.
fn json_trace(case: &Case, spacing: f64) -> String {
    let points = |index: usize| json_points(&case.branches[index].curve.control_points(spacing));
    format!(
        r#"{{"image": "fork.tga", "origin": "top-left", "pixel_center": 0.5, "branches": [
            {{"name": "main", "points": [{}]}},
            {{"name": "side", "parent": "main", "attach_s": 90.0, "points": [{}]}}]}}"#,
        points(0),
        points(1)
    )
}

/// The fork part, from its TGA painting and the hand trace `trace`.
fn fork_input<'a>(painting: &'a [u8], trace: Source<'a>) -> PartInput<'a> {
    part_input("fork", Source { name: "fork.tga", bytes: painting }, Some(trace))
}

#[test]
fn a_json_traced_fork_gives_faithful_segments_and_a_reskin_that_reproduces_the_painting() {
    let case = forked_case();
    let painting = tga_bytes(&case.painting);
    let trace = json_trace(&case, 8.0);
    let input = fork_input(&painting, Source { name: "fork.trace.json", bytes: trace.as_bytes() });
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
    let input = fork_input(&painting, Source { name: "fork.trace.json", bytes: trace.as_bytes() });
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
        trace_part(&fork_input(&painting, Source { name: "fork.trace.json", bytes: trace }), &TraceSettings::default())
            .expect("trace")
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
        let input = fork_input(&painting, Source { name: "bad.json", bytes: trace.as_bytes() });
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
    let input = part_input(
        "flat",
        Source { name: "flat.tga", bytes: &bytes },
        Some(Source { name: "t.json", bytes: br#"{"branches": [{"name": "a", "points": [[1, 1], [5, 5]]}]}"# }),
    );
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
    let input = part_input(
        "line",
        Source { name: "line.tga", bytes: &painting },
        Some(Source { name: "line.json", bytes: trace.as_bytes() }),
    );
    let traced = trace_part(&input, &TraceSettings::default()).expect("trace");
    eprintln!("grid-aligned re-skin {:.2} dB", traced.report.reskin_psnr_db);
    assert!(traced.report.reskin_psnr_db >= 55.0, "{:.2} dB", traced.report.reskin_psnr_db);
}

/// Cubic Bezier path data through `points` (uniform Catmull-Rom tangents), shifted by `offset`.
fn bezier_path(points: &[[f64; 2]], offset: [f64; 2]) -> String {
    let p = |i: isize| {
        let i = i.clamp(0, points.len() as isize - 1) as usize;
        [points[i][0] + offset[0], points[i][1] + offset[1]]
    };
    let mut d = format!("M {:.4} {:.4}", p(0)[0], p(0)[1]);
    for i in 0..points.len() as isize - 1 {
        let (a, b, c, e) = (p(i - 1), p(i), p(i + 1), p(i + 2));
        let c1 = [b[0] + (c[0] - a[0]) / 6.0, b[1] + (c[1] - a[1]) / 6.0];
        let c2 = [c[0] - (e[0] - b[0]) / 6.0, c[1] - (e[1] - b[1]) / 6.0];
        d += &format!(" C {:.4} {:.4} {:.4} {:.4} {:.4} {:.4}", c1[0], c1[1], c2[0], c2[1], c[0], c[1]);
    }
    d
}

#[test]
fn an_svg_trace_with_curves_groups_and_transforms_matches_the_json_trace() {
    let case = forked_case();
    let painting = tga_bytes(&case.painting);
    let (width, height) = (case.painting.width, case.painting.height);
    let main = bezier_path(&case.branches[0].curve.control_points(8.0), [-7.0, 4.0]);
    let side = bezier_path(&case.branches[1].curve.control_points(8.0), [-7.0, 4.0]);
    let svg = format!(
        r#"<svg xmlns="http://www.w3.org/2000/svg" xmlns:inkscape="http://www.inkscape.org/namespaces/inkscape"
               width="{width}" height="{height}" viewBox="0 0 {width} {height}">
             <g transform="translate(7, -4)">
               <path id="path12" inkscape:label="main" d="{main}" style="fill:none;stroke:#f00"/>
               <g><path id="path14" inkscape:label="side" d="{side}" style="fill:none;stroke:#0f0"/></g>
             </g></svg>"#
    );
    let run = |name: &str, bytes: &[u8]| {
        trace_part(&fork_input(&painting, Source { name, bytes }), &TraceSettings::default()).expect("trace")
    };
    let from_svg = run("fork.svg", svg.as_bytes());
    let json = json_trace(&case, 8.0);
    let from_json = run("fork.json", json.as_bytes());
    assert_eq!(from_svg.report.trace_source, sprig::trace::document::TraceSource::Svg);
    assert_eq!(from_svg.segments.branches[1].parent, Some(0));
    for (a, b) in from_svg.segments.branches.iter().zip(&from_json.segments.branches) {
        assert_eq!(a.name, b.name);
        assert!((a.length - b.length).abs() < 0.2, "{}: {} vs {}", a.name, a.length, b.length);
        for s in [0.1f64, 0.5, 0.9] {
            let at = |branch: &sprig_runtime::format::plant::Branch| {
                let target = s as f32 * branch.length;
                let segment = branch.segments.iter().find(|x| x.s_range[1] >= target).expect("segment");
                let t = (target - segment.s_range[0]) / (segment.s_range[1] - segment.s_range[0]);
                [
                    segment.start[0] + t * segment.length * segment.angle.cos(),
                    segment.start[1] + t * segment.length * segment.angle.sin(),
                ]
            };
            let (p, q) = (at(a), at(b));
            assert!((p[0] - q[0]).hypot(p[1] - q[1]) < 0.5, "{}: {p:?} vs {q:?}", a.name);
        }
    }
    assert!(from_svg.report.reskin_psnr_db > 27.0);
}

fn y_fork_with_trace() -> (Case, String) {
    let [stem, left, right] = y_fork_curves(0.6, 200.0, 100.0);
    let case = paint_case(
        vec![
            (stem, 20.0, 16.0, StripTexture::soft(1)),
            (left, 12.0, 6.0, StripTexture::soft(2)),
            (right, 12.0, 6.0, StripTexture::soft(3)),
        ],
        8.0,
    );
    let points = |index: usize| json_points(&case.branches[index].curve.control_points(8.0));
    let trace = format!(
        r#"{{"branches": [{{"name": "stem", "points": [{}]}}, {{"name": "left", "parent": "stem", "points": [{}]}}, {{"name": "right", "parent": "stem", "points": [{}]}}]}}"#,
        points(0),
        points(1),
        points(2)
    );
    (case, trace)
}

/// The Y fork part, from its TGA painting and its JSON trace.
fn y_input<'a>(painting: &'a [u8], trace: &'a str) -> PartInput<'a> {
    part_input("y", Source { name: "y.tga", bytes: painting }, Some(Source { name: "y.json", bytes: trace.as_bytes() }))
}

fn gray_tga(width: usize, height: usize, value: impl Fn(usize, usize) -> u8) -> Vec<u8> {
    let image =
        image::GrayImage::from_fn(width as u32, height as u32, |x, y| image::Luma([value(x as usize, y as usize)]));
    let mut bytes = Vec::new();
    image::DynamicImage::ImageLuma8(image)
        .write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::Tga)
        .expect("tga");
    bytes
}

#[test]
fn a_depth_map_orders_growth_from_bright_to_dark_and_never_before_the_parent() {
    let (case, trace) = y_fork_with_trace();
    let painting = tga_bytes(&case.painting);
    let (width, height) = (case.painting.width, case.painting.height);
    // Bright on the left, dark on the right: the left arm grows first.
    let depth = gray_tga(width, height, |x, _| (255 - 255 * x / width) as u8);
    let run = |depth: &[u8]| {
        let input =
            PartInput { depth: Some(Source { name: "y.depth.tga", bytes: depth }), ..y_input(&painting, &trace) };
        trace_part(&input, &TraceSettings::default())
    };
    let traced = run(&depth).expect("trace");
    let branches = &traced.segments.branches;
    let tip_start = |name: &str| {
        branches.iter().find(|b| b.name == name).expect("branch").segments.last().expect("segments").growth_start
    };
    assert!(tip_start("left") < tip_start("right"), "{} vs {}", tip_start("left"), tip_start("right"));
    for branch in branches {
        for pair in branch.segments.windows(2) {
            assert!(pair[1].growth_start >= pair[0].growth_start);
        }
        if let (Some(parent), Some(segment)) = (branch.parent, branch.parent_segment) {
            assert!(
                branch.segments[0].growth_start >= branches[parent as usize].segments[segment as usize].growth_start
            );
        }
    }
    // All black and all white are valid: everything at the end, everything at once.
    let settings = TraceSettings::default();
    for (value, expected) in [(0u8, settings.growth.duration as f32), (255, 0.0)] {
        let flat = run(&gray_tga(width, height, |_, _| value)).expect("trace");
        assert!(
            flat.segments.branches.iter().flat_map(|b| &b.segments).all(|s| (s.growth_start - expected).abs() < 1e-6)
        );
    }
    // A depth map of another size needs growth.depth_origin.
    let message = format!("{:#}", run(&gray_tga(10, 10, |_, _| 9)).expect_err("too small"));
    assert!(message.contains("y.depth.tga") && message.contains("depth_origin"), "{message}");
}

#[test]
fn without_a_depth_map_growth_follows_the_distance_from_the_root() {
    let (case, trace) = y_fork_with_trace();
    let painting = tga_bytes(&case.painting);
    let traced = trace_part(&y_input(&painting, &trace), &TraceSettings::default()).expect("trace");
    let all: Vec<f32> =
        traced.segments.branches.iter().flat_map(|b| b.segments.iter().map(|s| s.growth_start)).collect();
    assert_eq!(all[0], 0.0);
    let stem_last = traced.segments.branches[0].segments.last().expect("segments").growth_start;
    for branch in &traced.segments.branches[1..] {
        assert!(branch.segments[0].growth_start >= stem_last);
    }
}

fn arc_trace_report(bend: f64, spacing: f64) -> sprig::trace::TraceReport {
    let case = support::arc_case(bend, 24.0, 320.0, StripTexture::soft(7));
    let painting = tga_bytes(&case.painting);
    let trace = one_branch_trace("bend", &case.branches[0].curve.control_points(spacing));
    let input = part_input(
        "bend",
        Source { name: "bend.tga", bytes: &painting },
        Some(Source { name: "bend.json", bytes: trace.as_bytes() }),
    );
    trace_part(&input, &TraceSettings::default()).expect("trace").report
}

#[test]
fn a_hand_trace_coarser_than_half_the_bend_radius_is_warned_about() {
    // Radius 24 px: points 20 px apart are coarser than R / 2 = 12 px, points 10 px apart are not.
    let coarse = arc_trace_report(0.5, 20.0);
    assert!(has_warning(&coarse, "coarse-trace"), "{:?}", coarse.warnings);
    let fine = arc_trace_report(0.5, 10.0);
    assert!(!has_warning(&fine, "coarse-trace"), "{:?}", fine.warnings);
}

#[test]
fn a_bend_near_half_the_width_is_warned_about_as_fold_over() {
    let tight = arc_trace_report(0.9, 4.0);
    assert!(has_warning(&tight, "fold-over"), "{:?}", tight.warnings);
    let gentle = arc_trace_report(0.3, 4.0);
    assert!(!has_warning(&gentle, "fold-over"), "{:?}", gentle.warnings);
}

#[test]
fn a_depth_map_of_the_whole_plant_is_read_at_the_parts_origin() {
    let (case, trace) = y_fork_with_trace();
    let painting = tga_bytes(&case.painting);
    let (width, height) = (case.painting.width, case.painting.height);
    let gradient = |x: usize, y: usize| (255 - 255 * x / width) as u8 / 2 + (y * 100 / height) as u8;
    let part_map = gray_tga(width, height, gradient);
    // The part sits at (37, 11) in a plant-sized map that is black elsewhere.
    let origin = [37usize, 11];
    let plant_map = gray_tga(width + 60, height + 30, |x, y| {
        if (origin[0]..origin[0] + width).contains(&x) && (origin[1]..origin[1] + height).contains(&y) {
            gradient(x - origin[0], y - origin[1])
        } else {
            0
        }
    });
    let run = |depth: &[u8], depth_origin: [u32; 2]| {
        let input =
            PartInput { depth: Some(Source { name: "plant.depth.tga", bytes: depth }), ..y_input(&painting, &trace) };
        let mut settings = TraceSettings::default();
        settings.growth.depth_origin = depth_origin;
        trace_part(&input, &settings).expect("trace").segments
    };
    let times = |list: &sprig_runtime::format::plant::SegmentList| -> Vec<f32> {
        list.branches.iter().flat_map(|b| b.segments.iter().map(|s| s.growth_start)).collect()
    };
    let from_part = times(&run(&part_map, [0, 0]));
    let from_plant = times(&run(&plant_map, [origin[0] as u32, origin[1] as u32]));
    assert_eq!(from_part, from_plant);
    // Read at the wrong place, the black surround changes the order.
    assert_ne!(from_part, times(&run(&plant_map, [0, 0])));
}

#[test]
fn automatic_traces_and_previews_are_byte_identical_across_runs() {
    let (case, _) = y_fork_with_trace();
    let painting = tga_bytes(&case.painting);
    let input = PartInput { preview: true, ..part_input("y", Source { name: "y.tga", bytes: &painting }, None) };
    let first = trace_part(&input, &TraceSettings::default()).expect("trace");
    let second = trace_part(&input, &TraceSettings::default()).expect("trace");
    assert_eq!(first.files.len(), 6, "segments, strip tga, strip dds, trace, report, preview");
    assert_eq!(first.files, second.files);
}

#[test]
fn a_branch_preset_in_the_trace_overrides_the_thickness_defaults_of_that_branch_only() {
    let case = forked_case();
    let painting = tga_bytes(&case.painting);
    let plain = json_trace(&case, 8.0);
    let overridden = plain.replace(
        r#""name": "side", "parent""#,
        r#""name": "side", "preset": {"preset": "stiff", "stiffness_scale": 2.0, "density": 0.5}, "parent""#,
    );
    assert_ne!(plain, overridden);
    let run = |trace: &str| {
        let input = fork_input(&painting, Source { name: "fork.json", bytes: trace.as_bytes() });
        trace_part(&input, &TraceSettings::default()).expect("trace").segments
    };
    let (before, after) = (run(&plain), run(&overridden));
    let settings = TraceSettings::default();
    // The main branch is untouched.
    assert_eq!(before.branches[0].segments, after.branches[0].segments);
    for (x, y) in before.branches[1].segments.iter().zip(&after.branches[1].segments) {
        // Stiff (x4) times 2; the density replaced.
        assert!((y.stiffness / x.stiffness - 8.0).abs() < 1e-3, "{} vs {}", y.stiffness, x.stiffness);
        let expected_mass = 0.5 / settings.physics.density * f64::from(x.mass);
        assert!((f64::from(y.mass) - expected_mass).abs() < 1e-4 * expected_mass);
    }
    // The override is kept in the trace sprig writes back.
    let input = fork_input(&painting, Source { name: "fork.json", bytes: overridden.as_bytes() });
    let traced = trace_part(&input, &settings).expect("trace");
    let written = &traced.files.iter().find(|f| f.name == "fork.trace.json").expect("trace").bytes;
    let document: serde_json::Value = serde_json::from_slice(written).expect("json");
    assert_eq!(document["branches"][1]["preset"]["preset"], "stiff");
}

#[test]
fn a_png_painting_traces_exactly_like_the_same_painting_as_tga() {
    let case = forked_case();
    let tga = tga_bytes(&case.painting);
    let decoded = image::load_from_memory_with_format(&tga, image::ImageFormat::Tga).expect("tga");
    let mut png = Vec::new();
    decoded.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png).expect("png");
    let trace = json_trace(&case, 8.0);
    let run = |name: &str, bytes: &[u8]| {
        let input =
            part_input("fork", Source { name, bytes }, Some(Source { name: "fork.json", bytes: trace.as_bytes() }));
        trace_part(&input, &TraceSettings::default()).expect("trace")
    };
    let (from_tga, from_png) = (run("fork.tga", &tga), run("fork.png", &png));
    assert_eq!(from_tga.segments.branches, from_png.segments.branches);
    assert_eq!(from_tga.files[1], from_png.files[1], "strip TGA");
}

#[test]
fn a_trace_that_names_another_painting_is_warned_about() {
    let case = forked_case();
    let painting = tga_bytes(&case.painting);
    let trace = json_trace(&case, 8.0); // says "image": "fork.tga"
    let warnings = |painting_name: &str| {
        let input = part_input(
            "fork",
            Source { name: painting_name, bytes: &painting },
            Some(Source { name: "fork.json", bytes: trace.as_bytes() }),
        );
        trace_part(&input, &TraceSettings::default()).expect("trace").report.warnings
    };
    let wrong = warnings("leaf.tga");
    assert!(wrong.iter().any(|w| w.code == "trace-image-mismatch" && w.message.contains("leaf.tga")), "{wrong:?}");
    // The same file in another folder is the same painting.
    assert!(!warnings("art/parts/fork.tga").iter().any(|w| w.code == "trace-image-mismatch"));
}
