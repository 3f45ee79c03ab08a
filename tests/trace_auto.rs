//! Quality gates of the automatic trace on synthetic parts with a known spine: interior
//! centreline error, width error, end points, thin branches, forks, curls, clipped tips.

mod support;

use sprig::trace::spline::{Spine, SplineKind};
use sprig::trace::synthetic::{KnownCurve, StripTexture};
use sprig::trace::{Source, TraceSettings, TracedPart, trace_part};
use support::{Case, distance_to_curve, has_warning, paint_case, part_input, tga_bytes, y_fork_curves};

const WIDTH: f64 = 24.0;

fn auto(case: &Case) -> anyhow::Result<TracedPart> {
    let painting = tga_bytes(&case.painting);
    trace_part(&part_input("auto", Source { name: "auto.tga", bytes: &painting }, None), &TraceSettings::default())
}

/// The traced spine of branch `index`, rebuilt from the trace the stage wrote.
fn traced_spine(traced: &TracedPart, index: usize) -> Spine {
    let file = traced.files.iter().find(|f| f.name.ends_with(".trace.json")).expect("trace file");
    let document: serde_json::Value = serde_json::from_slice(&file.bytes).expect("json");
    let points: Vec<[f64; 2]> = document["branches"][index]["points"]
        .as_array()
        .expect("points")
        .iter()
        .map(|p| [p[0].as_f64().expect("x"), p[1].as_f64().expect("y")])
        .collect();
    Spine::through(&points, SplineKind::Natural).expect("spine")
}

fn sine(amplitude: f64, wavelength: f64, length_x: f64) -> KnownCurve {
    KnownCurve::parametric(|t| {
        let x = t * length_x;
        [x, amplitude * (std::f64::consts::TAU * x / wavelength).sin()]
    })
}

/// A stem splitting into two arms at +-30 degrees: no arm is clearly the continuation.
fn y_fork() -> Case {
    let [stem, left, right] = y_fork_curves(0.52, 300.0, 120.0);
    let texture = || StripTexture::soft(5);
    paint_case(vec![(stem, 24.0, 20.0, texture()), (left, 16.0, 10.0, texture()), (right, 16.0, 10.0, texture())], 8.0)
}

struct Measured {
    mean: f64,
    max: f64,
    width_error: f64,
    end_error: f64,
}

fn measure(case: &Case, traced: &TracedPart) -> Measured {
    let curve = &case.branches[0].curve;
    assert_eq!(traced.segments.branches.len(), 1, "one branch expected, warnings {:?}", traced.report.warnings);
    let spine = traced_spine(traced, 0);
    let length = spine.length();
    let (mean, max) = distance_to_curve(&spine, curve, WIDTH, length - WIDTH);
    // Ends: the traced ends against the true ends, in either direction.
    let (a, b) = (spine.at(0.0).position, spine.at(length).position);
    let (p, q) = (curve.point(0.0), curve.point(curve.length()));
    let d = |u: [f64; 2], v: [f64; 2]| (u[0] - v[0]).hypot(u[1] - v[1]);
    let end_error = (d(a, p).max(d(b, q))).min(d(a, q).max(d(b, p)));
    let branch = &traced.segments.branches[0];
    let width_error = branch
        .segments
        .iter()
        .filter(|s| s.s_range[0] > 4.0 && s.s_range[0] < branch.length - 4.0)
        .map(|s| (f64::from(s.thickness_start) - WIDTH).abs())
        .fold(0.0, f64::max);
    Measured { mean, max, width_error, end_error }
}

#[test]
fn the_automatic_trace_of_bent_strips_meets_the_centreline_width_and_end_gates() {
    let cases = [
        ("arc R=150", KnownCurve::arc([0.0, 0.0], 0.2, 150.0, 320.0, 1.0)),
        ("arc R=60", KnownCurve::arc([0.0, 0.0], 0.2, 60.0, 1.5 * std::f64::consts::PI * 60.0, 1.0)),
        ("sine A=30 L=160", sine(30.0, 160.0, 260.0)),
    ];
    let mut lines = Vec::new();
    for (name, curve) in cases {
        let case = paint_case(vec![(curve, WIDTH, WIDTH, StripTexture::soft(11))], 8.0);
        let traced = auto(&case).expect("traces");
        let m = measure(&case, &traced);
        let peer = skeleton_peer(&case);
        lines.push(format!(
            "{name}: interior mean {:.3} px, max {:.3} px; width error {:.3} px; end error {:.3} px; re-skin {:.1} dB\n  \
             peer (raw Zhang-Suen path, 2 x distance transform): interior mean {:.3} px, max {:.3} px; width error \
             {:.3} px; end error {:.3} px",
            m.mean, m.max, m.width_error, m.end_error, traced.report.reskin_psnr_db, peer.0, peer.1, peer.3, peer.2
        ));
        // Re-extension is what fixes the ends: the raw path's are off by about half the width.
        assert!(m.end_error < peer.2, "{}", lines.join("\n"));
        assert!(m.mean <= 0.6 && m.max <= 2.0, "{}", lines.join("\n"));
        assert!(m.width_error <= 0.25, "{}", lines.join("\n"));
        assert!(m.end_error <= 1.5, "{}", lines.join("\n"));
        assert!(has_warning(&traced.report, "auto-trace"));
    }
    eprintln!("{}", lines.join("\n"));
}

/// The Zhang-Suen skeleton of the painting's alpha >= 0.5, its mask, and its longest shortest
/// 8-connected pixel path (1 per orthogonal step, sqrt 2 per diagonal) with that path's length:
/// the path skan reports as a tip-to-tip branch, and its `branch_distance`.
fn skeleton_longest_path(case: &Case) -> (sprig::mask::Mask, Vec<[f64; 2]>, f64) {
    let (width, height) = (case.painting.width, case.painting.height);
    let mask = sprig::mask::Mask::from_fn(width, height, |x, y| case.painting.get(x, y)[3] >= 0.5);
    let on = sprig::trace::auto::zhang_suen(&mask);
    // Dijkstra over skeleton pixels from `start`: the farthest pixel, its distance, predecessors.
    let farthest = |start: usize| -> (usize, f64, Vec<usize>) {
        let mut distance = vec![f64::INFINITY; on.len()];
        let mut previous = vec![usize::MAX; on.len()];
        let mut heap = std::collections::BinaryHeap::new();
        distance[start] = 0.0;
        heap.push((std::cmp::Reverse(0u64), start));
        while let Some((std::cmp::Reverse(_), index)) = heap.pop() {
            let (x, y) = ((index % width) as i64, (index / width) as i64);
            for (dx, dy) in [(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)] {
                let (nx, ny) = (x + dx, y + dy);
                if nx < 0 || ny < 0 || nx >= width as i64 || ny >= height as i64 {
                    continue;
                }
                let next = ny as usize * width + nx as usize;
                let step = if dx != 0 && dy != 0 { std::f64::consts::SQRT_2 } else { 1.0 };
                if on[next] && distance[index] + step < distance[next] {
                    distance[next] = distance[index] + step;
                    previous[next] = index;
                    heap.push((std::cmp::Reverse((distance[next] * 1e6) as u64), next));
                }
            }
        }
        let (end, length) = (0..on.len())
            .filter(|&i| distance[i].is_finite())
            .map(|i| (i, distance[i]))
            .fold((start, 0.0), |a, b| if b.1 > a.1 { b } else { a });
        (end, length, previous)
    };
    let start = on.iter().position(|&v| v).expect("a skeleton");
    let (a, _, _) = farthest(start);
    let (b, length, previous) = farthest(a);
    let mut path = Vec::new();
    let mut current = b;
    while current != usize::MAX {
        path.push([(current % width) as f64 + 0.5, (current / width) as f64 + 0.5]);
        current = previous[current];
    }
    (mask, path, length)
}

/// The peer's length: [`skeleton_longest_path`]'s.
fn skeleton_pixel_path_length(case: &Case) -> f64 {
    skeleton_longest_path(case).2
}

/// The peer's figures on a one-branch case, as `benches/trace_peers.py` measures skimage + skan: the
/// raw skeleton path's interior mean / max distance to the true spine, its worse end's distance
/// to the true end, and the worst error of twice the distance transform as the width.
fn skeleton_peer(case: &Case) -> (f64, f64, f64, f64) {
    let curve = &case.branches[0].curve;
    let (mask, path, _) = skeleton_longest_path(case);
    let field = sprig::sdf::exact::signed_field(&mask);
    let to_curve = |p: [f64; 2]| {
        curve
            .points()
            .windows(2)
            .map(|pair| support::point_segment_distance(p, pair[0], pair[1]))
            .fold(f64::INFINITY, f64::min)
    };
    let mut walked = 0.0;
    let total: f64 = path.windows(2).map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1])).sum();
    let (mut sum, mut max, mut count, mut width_error) = (0.0, 0.0f64, 0.0, 0.0f64);
    for (index, &p) in path.iter().enumerate() {
        if index > 0 {
            walked += (p[0] - path[index - 1][0]).hypot(p[1] - path[index - 1][1]);
        }
        if walked < WIDTH || walked > total - WIDTH {
            continue;
        }
        let d = to_curve(p);
        sum += d;
        max = max.max(d);
        count += 1.0;
        let radius = f64::from(field.at(p[0] as usize, p[1] as usize));
        width_error = width_error.max((2.0 * radius - WIDTH).abs());
    }
    let d = |u: [f64; 2], v: [f64; 2]| (u[0] - v[0]).hypot(u[1] - v[1]);
    let (a, b) = (path[0], path[path.len() - 1]);
    let (p, q) = (curve.point(0.0), curve.point(curve.length()));
    let end_error = (d(a, p).max(d(b, q))).min(d(a, q).max(d(b, p)));
    (sum / count, max, end_error, width_error)
}

#[test]
fn a_thin_antialiased_branch_gives_exactly_one_branch_with_its_smooth_length() {
    let curve = sine(20.0, 140.0, 300.0);
    let true_length = curve.length();
    let case = paint_case(vec![(curve, 1.5, 1.5, StripTexture::soft(2))], 6.0);
    let traced = auto(&case).expect("traces");
    assert_eq!(traced.segments.branches.len(), 1, "{:?}", traced.report.warnings);
    let length = f64::from(traced.segments.branches[0].length);
    let pixel_path = skeleton_pixel_path_length(&case);
    eprintln!(
        "thin 1.5 px: length {length:.1} vs {true_length:.1} ({:+.2}%); the 8-connected pixel path (skan's \
         branch_distance) {pixel_path:.1} ({:+.2}%)",
        100.0 * (length / true_length - 1.0),
        100.0 * (pixel_path / true_length - 1.0)
    );
    // The pixel path is 4-5% long; the smoothed spine must be within 1.5%.
    assert!((length / true_length - 1.0).abs() < 0.015, "{length} vs {true_length}");
    assert!((length - true_length).abs() < (pixel_path - true_length).abs());
}

#[test]
fn a_y_fork_gives_three_branches_and_one_junction() {
    let case = y_fork();
    let traced = auto(&case).expect("traces");
    let info = traced.auto.as_ref().expect("auto info");
    eprintln!(
        "Y fork: {} branches, {} junctions, {} edges, {} spurs pruned",
        traced.segments.branches.len(),
        info.junctions.len(),
        info.edges,
        info.pruned_spurs.len()
    );
    assert_eq!(info.junctions.len(), 1);
    assert_eq!(info.edges, 3);
    assert_eq!(traced.segments.branches.len(), 3);
    // The root is the stem (thickest end), and both arms hang off its end.
    let root = &traced.segments.branches[0];
    assert!(root.segments[0].thickness_start > 20.0, "{}", root.segments[0].thickness_start);
    assert!(traced.segments.branches[1..].iter().all(|b| b.parent == Some(0)));
}

#[test]
fn a_side_shoot_continues_the_main_branch_and_hangs_off_it() {
    let main = KnownCurve::arc([0.0, 300.0], -std::f64::consts::FRAC_PI_2, 400.0, 300.0, 1.0);
    let attach = main.point(150.0);
    let tangent = main.tangent(150.0);
    let side = KnownCurve::line(attach, tangent[1].atan2(tangent[0]) - 53f64.to_radians(), 110.0);
    let case =
        paint_case(vec![(main, 24.0, 16.0, StripTexture::soft(8)), (side, 14.0, 8.0, StripTexture::soft(9))], 8.0);
    let traced = auto(&case).expect("traces");
    let info = traced.auto.as_ref().expect("auto info");
    assert_eq!(info.junctions.len(), 1, "{info:?}");
    assert_eq!(info.edges, 3);
    assert_eq!(traced.segments.branches.len(), 2);
    let main_branch = &traced.segments.branches[0];
    assert!((f64::from(main_branch.length) - 300.0).abs() < 3.0, "main length {}", main_branch.length);
    assert_eq!(traced.segments.branches[1].parent, Some(0));
}

#[test]
fn a_self_touching_curl_is_refused_with_a_request_for_a_hand_trace() {
    // An Archimedean spiral whose turns are 0.9 widths apart: neighbouring turns merge.
    let case = support::touching_curl_case(20.0);
    let error = auto(&case).expect_err("a curl cannot be traced from alpha");
    let message = format!("{error:#}");
    assert!(message.contains("touches itself") && message.contains("--trace"), "{message}");
    assert_eq!(sprig::error::exit_code_for(&error), 2);
}

#[test]
fn a_tip_cut_by_the_image_border_is_flagged_clipped() {
    let curve = KnownCurve::line([0.0, 0.0], 0.0, 200.0);
    let mut case = paint_case(vec![(curve, 16.0, 16.0, StripTexture::soft(3))], 8.0);
    // Crop the painting 40 px before the strip's right end.
    let keep = case.painting.width - 48;
    let mut cropped = sprig::trace::raster::Raster::new(keep, case.painting.height);
    for y in 0..case.painting.height {
        for x in 0..keep {
            cropped.set(x, y, case.painting.get(x, y));
        }
    }
    case.painting = cropped;
    let traced = auto(&case).expect("traces");
    assert_eq!(traced.segments.branches.len(), 1);
    assert!(traced.segments.branches[0].clipped_tip || has_warning(&traced.report, "clipped-tip"));
    assert!(has_warning(&traced.report, "clipped-tip"), "{:?}", traced.report.warnings);
}

#[test]
fn a_knob_shorter_than_the_radius_is_pruned_as_a_spur_and_warned_about() {
    // A 24 px strip with an 8 px wide knob sticking out 5 px past its edge (17 px from the
    // centreline, under the 2-radius spur limit of 24 px).
    let main = KnownCurve::line([0.0, 0.0], 0.0, 200.0);
    let foot = main.point(100.0);
    let knob = KnownCurve::line(foot, -std::f64::consts::FRAC_PI_2, 17.0);
    let case =
        paint_case(vec![(main, WIDTH, WIDTH, StripTexture::soft(6)), (knob, 8.0, 8.0, StripTexture::soft(7))], 8.0);
    let knob_tip = case.branches[1].curve.point(17.0);
    let traced = auto(&case).expect("traces");
    let info = traced.auto.as_ref().expect("auto info");
    assert_eq!(traced.segments.branches.len(), 1, "{info:?}");
    assert!(has_warning(&traced.report, "pruned-spurs"), "{:?}", traced.report.warnings);
    let near_knob =
        info.pruned_spurs.iter().any(|spur| spur.iter().any(|p| (p[0] - knob_tip[0]).hypot(p[1] - knob_tip[1]) < 8.0));
    assert!(near_knob, "the knob's spur was not pruned: {:?}", info.pruned_spurs);
    // The main branch keeps its full length and straightness past the knob.
    let m = measure(&case, &traced);
    assert!(m.max <= 1.0 && m.end_error <= 1.5, "max {:.2} px, ends {:.2} px", m.max, m.end_error);
}

/// Writes the cases of the gates above for `benches/trace_peers.py` (the skimage peer): each
/// painting as `NAME.tga` and its true spine as `NAME.curve.json`. Run with
/// `SPRIG_TRACE_PEER_DIR=DIR cargo test --test trace_auto -- --ignored`.
#[test]
#[ignore = "writes files for the peer script; run by hand"]
fn writes_the_peer_cases() {
    let folder = std::path::PathBuf::from(std::env::var("SPRIG_TRACE_PEER_DIR").expect("SPRIG_TRACE_PEER_DIR"));
    std::fs::create_dir_all(&folder).expect("folder");
    let cases = [
        ("arc-r150", KnownCurve::arc([0.0, 0.0], 0.2, 150.0, 320.0, 1.0), WIDTH, 11),
        ("arc-r60", KnownCurve::arc([0.0, 0.0], 0.2, 60.0, 1.5 * std::f64::consts::PI * 60.0, 1.0), WIDTH, 11),
        ("sine-a30", sine(30.0, 160.0, 260.0), WIDTH, 11),
        ("thin-1.5", sine(20.0, 140.0, 300.0), 1.5, 2),
    ];
    for (name, curve, width, seed) in cases {
        let margin = if width < 2.0 { 6.0 } else { 8.0 };
        let case = paint_case(vec![(curve, width, width, StripTexture::soft(seed))], margin);
        std::fs::write(folder.join(format!("{name}.tga")), tga_bytes(&case.painting)).expect("write");
        let curve = &case.branches[0].curve;
        let json = serde_json::json!({"width": width, "length": curve.length(), "points": curve.points()});
        std::fs::write(folder.join(format!("{name}.curve.json")), json.to_string()).expect("write");
    }
}

#[test]
fn the_automatic_trace_written_out_reads_back_as_a_hand_trace_of_the_same_part() {
    let case = y_fork();
    let automatic = auto(&case).expect("traces");
    let written = &automatic.files.iter().find(|f| f.name == "auto.trace.json").expect("trace").bytes;
    let painting = tga_bytes(&case.painting);
    let input = part_input(
        "auto",
        Source { name: "auto.tga", bytes: &painting },
        Some(Source { name: "auto.trace.json", bytes: written }),
    );
    let by_hand = trace_part(&input, &TraceSettings::default()).expect("the written trace is valid input");
    assert!(!has_warning(&by_hand.report, "auto-trace"));
    assert_eq!(by_hand.segments.branches.len(), automatic.segments.branches.len());
    for (a, b) in automatic.segments.branches.iter().zip(&by_hand.segments.branches) {
        assert_eq!((&a.name, a.parent), (&b.name, b.parent));
        assert!((a.length - b.length).abs() < 0.05, "{}: {} vs {}", a.name, a.length, b.length);
        assert_eq!(a.segments.len(), b.segments.len());
    }
}
