//! Files as artists make them: coloured masks under either luma weighting, the DDS sidecar's
//! description of every mip level, SVG traces with shapes that are not branches, paintings with
//! holes, and hand traces that miss the paint.

mod support;

use std::path::Path;
use std::process::Command;

use sprig::trace::raster::Raster;
use sprig::trace::{Source, TraceSettings, TracedPart, trace_part};
use support::{has_warning, one_branch_trace, part_input, tga_bytes};

fn sprig(folder: &Path, args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_sprig")).current_dir(folder).args(args).output().expect("sprig runs")
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).expect("read")).expect("json")
}

#[test]
fn luma_keeps_rec709_and_luma601_picks_rec601_in_the_mask_and_the_sidecar() {
    let folder = tempfile::tempdir().expect("temp");
    // A pure red disc on black: Rec. 709 luma 0.2126, Rec. 601 luma 0.299, so a threshold of
    // 0.25 keeps the disc only under Rec. 601.
    let image = image::RgbImage::from_fn(21, 17, |x, y| {
        let inside = (x as f32 - 10.0).hypot(y as f32 - 8.0) < 6.0;
        image::Rgb(if inside { [255, 0, 0] } else { [0, 0, 0] })
    });
    let disc_pixels = image.pixels().filter(|p| p[0] == 255).count() as u64;
    image.save(folder.path().join("red.png")).expect("png");
    let mut inside = Vec::new();
    for (channel, weights) in [("luma", "0.2126 R + 0.7152 G + 0.0722 B"), ("luma601", "0.299 R + 0.587 G + 0.114 B")] {
        let output = format!("{channel}.tga");
        let run = sprig(
            folder.path(),
            &["sdf", "red.png", "--channel", channel, "--threshold", "0.25", "-o", &output, "--json"],
        );
        assert!(run.status.success(), "{channel}: {}", String::from_utf8_lossy(&run.stderr));
        let summary: serde_json::Value = serde_json::from_slice(&run.stdout).expect("summary");
        inside.push(summary["inside_pixels"].as_u64().expect("inside_pixels"));
        let sidecar = json(&folder.path().join(format!("{output}.json")));
        assert_eq!(sidecar["channel"], channel);
        assert!(sidecar["coverage"].as_str().expect("coverage").contains(weights), "{sidecar}");
    }
    assert_eq!(inside, [0, disc_pixels]);
}

/// A capsule (a segment from `a` to `b` with round caps of `radius`) painted white with 4x4
/// supersampled coverage into a `width` x `height` raster, minus the pixels `hole` says.
fn capsule(
    width: usize,
    height: usize,
    a: [f64; 2],
    b: [f64; 2],
    radius: f64,
    hole: impl Fn(usize, usize) -> bool,
) -> Raster {
    let mut raster = Raster::new(width, height);
    let inside = |x: f64, y: f64| {
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let t = (((x - a[0]) * dx + (y - a[1]) * dy) / (dx * dx + dy * dy)).clamp(0.0, 1.0);
        (x - a[0] - t * dx).hypot(y - a[1] - t * dy) <= radius
    };
    for y in 0..height {
        for x in 0..width {
            if hole(x, y) {
                continue;
            }
            let covered = (0..16)
                .filter(|i| {
                    inside(x as f64 + (f64::from(i % 4) + 0.5) / 4.0, y as f64 + (f64::from(i / 4) + 0.5) / 4.0)
                })
                .count();
            let alpha = covered as f32 / 16.0;
            raster.set(x, y, [alpha, alpha * 0.8, alpha * 0.5, alpha]);
        }
    }
    raster
}

fn auto_trace(painting: &Raster) -> anyhow::Result<TracedPart> {
    let bytes = tga_bytes(painting);
    trace_part(&part_input("part", Source { name: "part.tga", bytes: &bytes }, None), &TraceSettings::default())
}

fn hand_trace(painting: &Raster, trace: &str) -> TracedPart {
    let bytes = tga_bytes(painting);
    let input = part_input(
        "part",
        Source { name: "part.tga", bytes: &bytes },
        Some(Source { name: "part.json", bytes: trace.as_bytes() }),
    );
    trace_part(&input, &TraceSettings::default()).expect("traced")
}

fn warning<'a>(traced: &'a TracedPart, code: &str) -> Option<&'a sprig::trace::Warning> {
    traced.report.warnings.iter().find(|warning| warning.code == code)
}

#[test]
fn a_pinhole_in_a_branch_is_filled_with_a_warning_saying_where() {
    // A 16 px wide horizontal branch with one transparent pixel at (60, 20) and a 2x2 hole at
    // (101..103, 18..20).
    let painting = capsule(160, 40, [12.0, 20.0], [148.0, 20.0], 8.0, |x, y| {
        (x, y) == (60, 20) || ((101..103).contains(&x) && (18..20).contains(&y))
    });
    let traced = auto_trace(&painting).expect("the holes are filled, the branch traced");
    assert_eq!(traced.segments.branches.len(), 1);
    let filled = warning(&traced, "filled-holes").expect("filled-holes warning");
    assert!(filled.message.contains("2 small hole(s)"), "{}", filled.message);
    assert!(filled.message.contains("1 px at (60.5, 20.5)"), "{}", filled.message);
    assert!(filled.message.contains("4 px at (102.0, 19.0)"), "{}", filled.message);
    // At the first hole in scan order.
    assert_eq!(filled.at, Some([102.0, 19.0]));
}

#[test]
fn a_remaining_loop_says_whether_it_goes_around_a_hole_or_is_a_real_curl() {
    // A 7x7 hole (49 px, over the 16 px filled automatically) in a 24 px wide branch.
    let painting =
        capsule(200, 50, [16.0, 25.0], [184.0, 25.0], 12.0, |x, y| (90..97).contains(&x) && (22..29).contains(&y));
    let message = format!("{:#}", auto_trace(&painting).expect_err("a loop around the hole"));
    assert!(
        message.contains("around a hole in the paint (49 transparent px, 7 px across, centred at (93.5, 25.5)"),
        "{message}"
    );
    // A spiral whose turns merge: the loop is between turns, a real curl.
    let case = support::touching_curl_case(20.0);
    let message = format!("{:#}", auto_trace(&case.painting).expect_err("a curl"));
    assert!(message.contains("touches itself") && message.contains("a real self-touching curl"), "{message}");
    assert!(!message.contains("a hole in the paint ("), "{message}");
}

#[test]
fn a_hand_trace_over_bare_transparency_is_warned_about_with_its_arc_length_range() {
    // The branch is painted along y = 20 from x = 12 to 148; the trace runs along it for 60 px,
    // then drops 30 px below it into transparency for the rest.
    let painting = capsule(160, 70, [12.0, 20.0], [148.0, 20.0], 6.0, |_, _| false);
    let on_then_off = one_branch_trace("stem", &[[14.0, 20.0], [74.0, 20.0], [74.0, 50.0], [144.0, 50.0]]);
    let traced = hand_trace(&painting, &on_then_off);
    let bare = warning(&traced, "bare-trace").expect("bare-trace warning");
    assert_eq!(bare.branch.as_deref(), Some("stem"));
    // The spline leaves the paint (half width 6) a few px after s = 60 and stays off it to the end.
    let (start, end) = {
        let text = &bare.message;
        let at = text.find("at s = ").expect("range") + "at s = ".len();
        let rest = &text[at..];
        let to = rest.find(" to ").expect("to");
        let px = rest.find(" px").expect("px");
        (rest[..to].parse::<f64>().expect("start"), rest[to + 4..px].parse::<f64>().expect("end"))
    };
    let length = f64::from(traced.segments.branches[0].length);
    assert!((62.0..=72.0).contains(&start), "{}", bare.message);
    assert!((length - 3.5..=length).contains(&end), "{}: length {length}", bare.message);
    // A trace entirely off the paint: the whole branch, and --max-warnings 0 fails.
    let folder = tempfile::tempdir().expect("temp");
    std::fs::write(folder.path().join("part.tga"), tga_bytes(&painting)).expect("painting");
    std::fs::write(folder.path().join("off.json"), one_branch_trace("stem", &[[14.0, 55.0], [144.0, 55.0]]))
        .expect("trace");
    let run = sprig(
        folder.path(),
        &["trace", "part.tga", "--trace", "off.json", "-o", "out", "--max-warnings", "0", "--message-format", "json"],
    );
    assert_eq!(run.status.code(), Some(1), "{}", String::from_utf8_lossy(&run.stderr));
    let report = json(&folder.path().join("out/part.report.json"));
    let codes: Vec<&str> =
        report["warnings"].as_array().expect("warnings").iter().filter_map(|w| w["code"].as_str()).collect();
    assert!(codes.contains(&"bare-trace"), "{codes:?}");
    let message = report["warnings"]
        .as_array()
        .expect("warnings")
        .iter()
        .find(|w| w["code"] == "bare-trace")
        .expect("bare")["message"]
        .as_str()
        .expect("message")
        .to_string();
    assert!(message.contains("\"stem\" lies over bare transparency at s = 2 to 128 px (of 130 px)"), "{message}");
    // On the paint: no such warning.
    let on = hand_trace(&painting, &one_branch_trace("stem", &[[12.0, 20.0], [148.0, 20.0]]));
    assert!(!has_warning(&on.report, "bare-trace"), "{:?}", on.report.warnings);
}

#[test]
fn paint_going_on_past_a_hand_traces_last_point_is_warned_about() {
    let painting = capsule(160, 40, [12.0, 20.0], [148.0, 20.0], 6.0, |_, _| false);
    let short = hand_trace(&painting, &one_branch_trace("stem", &[[12.0, 20.0], [100.0, 20.0]]));
    let past = warning(&short, "paint-past-tip").expect("paint-past-tip warning");
    // Paint (alpha >= 0.5) reaches x = 154 (the cap), 54 px past x = 100.
    assert!(past.message.contains("about 54 px past the trace's last point (100, 20)"), "{}", past.message);
    // Ending at the centre of the round cap leaves only the cap (6 px = half the width): fine.
    let full = hand_trace(&painting, &one_branch_trace("stem", &[[12.0, 20.0], [148.0, 20.0]]));
    assert!(!has_warning(&full.report, "paint-past-tip"), "{:?}", full.report.warnings);
}

#[test]
fn clipped_tip_fires_only_when_the_border_cuts_across_the_branch() {
    // Tightly cropped: the round cap's end touches the right border (x = 160).
    let cropped = capsule(160, 40, [12.0, 20.0], [153.0, 20.0], 7.0, |_, _| false);
    let traced = hand_trace(&cropped, &one_branch_trace("stem", &[[12.0, 20.0], [159.0, 20.0]]));
    assert!(!has_warning(&traced.report, "clipped-tip"), "{:?}", traced.report.warnings);
    assert!(!traced.segments.branches[0].clipped_tip);
    // Cut: the branch runs on past the border, which crosses its full width.
    let cut = capsule(160, 40, [12.0, 20.0], [200.0, 20.0], 7.0, |_, _| false);
    let traced = hand_trace(&cut, &one_branch_trace("stem", &[[12.0, 20.0], [159.5, 20.0]]));
    let clipped = warning(&traced, "clipped-tip").expect("clipped-tip warning");
    assert!(clipped.message.contains("across the branch's width"), "{}", clipped.message);
    assert!(traced.segments.branches[0].clipped_tip);
    // The automatic trace of the cut branch says so too.
    let traced = auto_trace(&cut).expect("auto");
    assert!(has_warning(&traced.report, "clipped-tip"), "{:?}", traced.report.warnings);
}

#[test]
fn ignore_closed_skips_shapes_with_a_warning_listing_them() {
    let folder = tempfile::tempdir().expect("temp");
    let painting = capsule(160, 40, [12.0, 20.0], [148.0, 20.0], 6.0, |_, _| false);
    std::fs::write(folder.path().join("part.tga"), tga_bytes(&painting)).expect("painting");
    let svg = "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"160\" height=\"40\">\n\
               <rect id=\"guide\" x=\"0\" y=\"0\" width=\"160\" height=\"40\"/>\n\
               <path d=\"M 12 20 L 148 20\"/>\n\
               <text x=\"2\" y=\"10\">stem</text></svg>";
    std::fs::write(folder.path().join("part.svg"), svg).expect("svg");
    let refused = sprig(folder.path(), &["trace", "part.tga", "--trace", "part.svg", "-o", "out"]);
    assert_eq!(refused.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(
        stderr.contains("part.svg: <rect id=\"guide\"> on line 2 is a closed shape")
            && stderr.contains("--ignore-closed"),
        "{stderr}"
    );
    assert!(!folder.path().join("out").exists(), "no output after a refusal");
    let run = sprig(folder.path(), &["trace", "part.tga", "--trace", "part.svg", "-o", "out", "--ignore-closed"]);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let report = json(&folder.path().join("out/part.report.json"));
    assert_eq!(report["branches"][0]["name"], "path-1-line-3");
    let ignored = report["warnings"]
        .as_array()
        .expect("warnings")
        .iter()
        .find(|w| w["code"] == "ignored-shapes")
        .expect("ignored-shapes");
    assert_eq!(
        ignored["message"],
        "part.svg: 2 closed shape(s) or text ignored (--ignore-closed): <rect id=\"guide\"> on line 2, <text> on line 4"
    );
}

#[test]
fn openimageio_decodes_every_mip_level_to_the_field_sampled_there_using_the_sidecars_level_spreads() {
    if Command::new("oiiotool").arg("--help").output().is_err() {
        assert!(
            std::env::var_os("SPRIG_REQUIRE_PEER_TOOLS").is_none(),
            "openimageio-tools is not installed but SPRIG_REQUIRE_PEER_TOOLS is set"
        );
        eprintln!("SKIPPED: oiiotool is not installed, so the mip levels were NOT decoded by an independent reader");
        return;
    }
    let folder = tempfile::tempdir().expect("temp");
    // A disc of radius 40 px centred at (61.3, 57.8) in a 128x112 mask.
    let (radius, centre) = (40.0f64, [61.3f64, 57.8f64]);
    let mask = image::GrayImage::from_fn(128, 112, |x, y| {
        let d = (f64::from(x) + 0.5 - centre[0]).hypot(f64::from(y) + 0.5 - centre[1]);
        image::Luma([if d < radius { 255 } else { 0 }])
    });
    mask.save(folder.path().join("disc.png")).expect("png");
    let run =
        sprig(folder.path(), &["sdf", "disc.png", "--mips", "--spread", "16", "--method", "exact", "-o", "disc.dds"]);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let sidecar = json(&folder.path().join("disc.dds.json"));
    let spreads: Vec<f64> =
        sidecar["level_spreads"].as_array().expect("level_spreads").iter().map(|v| v.as_f64().expect("f64")).collect();
    // 128 px wide: levels 128, 64, ..., 1.
    assert_eq!(spreads.len(), 8);
    assert_eq!(sidecar["mip_count"], 8);
    for (level, spread) in spreads.iter().enumerate() {
        assert_eq!(*spread, 16.0 / f64::from(1u32 << level), "level {level}");
    }
    assert!(sidecar["level_spread_rule"].as_str().expect("rule").contains("spread_k = spread / 2^k"));
    for (level, &spread) in spreads.iter().enumerate() {
        let out = folder.path().join(format!("level{level}.pgm"));
        let decoded = Command::new("oiiotool")
            .arg(folder.path().join("disc.dds"))
            .args(["--selectmip", &level.to_string(), "-d", "uint8", "-o"])
            .arg(&out)
            .output()
            .expect("oiiotool");
        assert!(decoded.status.success(), "level {level}: {}", String::from_utf8_lossy(&decoded.stderr));
        let pgm = std::fs::read(&out).expect("pgm");
        let (width, height) = ((128usize >> level).max(1), (112usize >> level).max(1));
        let header = format!("P5\n{width} {height}\n255\n");
        assert!(pgm.starts_with(header.as_bytes()), "level {level}: {:?}", &pgm[..16.min(pgm.len())]);
        let texels = &pgm[header.len()..];
        let scale = f64::from(1u32 << level);
        let (mut compared, mut wrong_spread_fails) = (0, level == 0);
        for y in 0..height {
            for x in 0..width {
                // The level's texel centre in source pixels (its own grid: 112 rows make 3 at
                // level 5), and the disc's signed distance there in the level's pixels.
                let p = [(x as f64 + 0.5) * 128.0 / width as f64, (y as f64 + 0.5) * 112.0 / height as f64];
                let expected = (radius - (p[0] - centre[0]).hypot(p[1] - centre[1])) / scale;
                let byte = f64::from(texels[y * width + x]);
                if expected.abs() > 1.1 * spread {
                    // Beyond the band: clamped to the end of the range on the right side.
                    assert_eq!(byte, if expected > 0.0 { 255.0 } else { 0.0 }, "level {level} ({x}, {y})");
                    wrong_spread_fails |= (byte - 127.5).abs() * spreads[0] / 127.5 > expected.abs() + 1.0;
                    compared += 1;
                    continue;
                }
                if expected.abs() > 0.9 * spread {
                    continue; // near the clamp
                }
                // The sidecar's decode formula with this level's spread.
                let got = (byte - 127.5) * spread / 127.5;
                // The pixelated disc's exact field is within about 0.75 source px of the round
                // disc's; the 8-bit step adds half a step.
                let tolerance = 0.8 / scale + spread / 127.5;
                assert!((got - expected).abs() <= tolerance, "level {level} ({x}, {y}): {got} vs {expected}");
                // A reader taking level 0's spread for every level would be caught here.
                let with_level0_spread = (byte - 127.5) * spreads[0] / 127.5;
                wrong_spread_fails |= (with_level0_spread - expected).abs() > tolerance;
                compared += 1;
            }
        }
        assert!(wrong_spread_fails, "level {level}: the test cannot tell the level's spread from level 0's");
        assert!(compared >= 1, "level {level}: no texel compared");
    }
}
