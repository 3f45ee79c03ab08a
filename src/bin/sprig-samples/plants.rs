//! Sample plants for the trace stage: paintings with bark-like texture and antialiased alpha,
//! curved and forked branches, hand traces as JSON (the fern) and SVG (the willow), one part left
//! for the automatic trace (the fern's leaf), a depth map, and the plant descriptions.

use std::f64::consts::FRAC_PI_2;
use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};
use sprig::trace::raster::Raster;
use sprig::trace::synthetic::{KnownCurve, PaintedBranch, StripTexture, paint};

const BARK: [f64; 3] = [0.42, 0.30, 0.19];
const GREEN: [f64; 3] = [0.30, 0.45, 0.20];

/// One branch of a sample part: its curve, widths at base and tip, its parent and colour.
struct Stroke {
    name: &'static str,
    parent: Option<&'static str>,
    curve: KnownCurve,
    width: (f64, f64),
    colour: [f64; 3],
}

/// Writes the sample plants into `folder`.
pub fn generate(folder: &Path) -> Result<()> {
    crate::create_folder(folder)?;
    let up = -FRAC_PI_2;

    // The fern: a curved stem with two side shoots (JSON trace and a depth map), a forked frond
    // (JSON trace), and a leaf with no trace (traced automatically).
    let stem = KnownCurve::arc([110.0, 352.0], up + 0.1, 420.0, 320.0, -1.0);
    let (shoot_a, shoot_b) = (side(&stem, 140.0, 0.9, 200.0, 120.0, 1.0), side(&stem, 220.0, -0.6, 160.0, 80.0, 1.0));
    let strokes = vec![
        Stroke { name: "stem", parent: None, curve: stem, width: (18.0, 8.0), colour: BARK },
        Stroke { name: "shoot-right", parent: Some("stem"), curve: shoot_a, width: (9.0, 4.0), colour: BARK },
        Stroke { name: "shoot-left", parent: Some("stem"), curve: shoot_b, width: (7.0, 3.0), colour: BARK },
    ];
    let size = (220, 360);
    write_part(folder, "fern-stem", size, &strokes, Trace::Json)?;
    write_depth(folder, "fern-stem", size, |x, y| {
        // Bright at the base, darker upwards; the right side a little ahead of the left.
        let height = 1.0 - y / size.1 as f64;
        (1.0 - 0.85 * height + 0.1 * (x / size.0 as f64 - 0.5)).clamp(0.0, 1.0)
    })?;

    let frond_stem = KnownCurve::arc([100.0, 190.0], up, 300.0, 70.0, 1.0);
    let strokes = fork(
        Stroke { name: "frond", parent: None, curve: frond_stem, width: (10.0, 8.0), colour: GREEN },
        [
            ("arm-left", up - 0.6, 120.0, 100.0, -1.0, (7.0, 3.0)),
            ("arm-right", up + 0.6, 120.0, 100.0, 1.0, (7.0, 3.0)),
        ],
    );
    write_part(folder, "fern-frond", (200, 200), &strokes, Trace::Json)?;

    let strokes = vec![Stroke {
        name: "leaf",
        parent: None,
        curve: KnownCurve::arc([20.0, 100.0], -0.5, 110.0, 140.0, 1.0),
        width: (9.0, 3.0),
        colour: GREEN,
    }];
    write_part(folder, "fern-leaf", (170, 130), &strokes, Trace::None)?;
    write_text(
        folder,
        "fern.plant.toml",
        "# The fern: the stem (JSON trace, depth map), a frond on its tip, a leaf on its right shoot\n\
         # (traced automatically). Format: README, \"Plants\".\n\
         name = \"fern\"\n\n\
         [[parts]]\nname = \"fern-stem\"\n\n\
         [[parts]]\nname = \"fern-frond\"\nscale = 0.8\n\
         attach = { part = \"fern-stem\", branch = \"stem\", at_s = 310.0, angle_degrees = 0.0 }\n\
         preset = { preset = \"floppy\" }\n\n\
         [[parts]]\nname = \"fern-leaf\"\n\
         attach = { part = \"fern-stem\", branch = \"shoot-right\", at_s = 100.0, angle_degrees = -25.0 }\n",
    )?;

    // The willow: a trunk that forks (SVG trace, group nesting), and a drooping twig with two
    // side twigs (SVG trace, one parent by data-parent).
    let trunk = KnownCurve::arc([140.0, 372.0], up - 0.05, 600.0, 220.0, 1.0);
    let tangent = trunk.tangent(trunk.length());
    let heading = tangent[1].atan2(tangent[0]);
    let strokes = fork(
        Stroke { name: "trunk", parent: None, curve: trunk, width: (24.0, 18.0), colour: BARK },
        [
            ("bough-left", heading - 0.55, 150.0, 130.0, -1.0, (15.0, 7.0)),
            ("bough-right", heading + 0.5, 170.0, 120.0, 1.0, (14.0, 6.0)),
        ],
    );
    write_part(folder, "willow-trunk", (300, 390), &strokes, Trace::Svg)?;
    let twig = KnownCurve::arc([12.0, 40.0], -0.2, 90.0, 230.0, 1.0);
    let (a, b) = (side(&twig, 70.0, 0.7, 80.0, 60.0, 1.0), side(&twig, 140.0, -0.9, 70.0, 50.0, 1.0));
    let strokes = vec![
        Stroke { name: "twig", parent: None, curve: twig, width: (8.0, 3.0), colour: BARK },
        Stroke { name: "twig-a", parent: Some("twig"), curve: a, width: (5.0, 2.0), colour: GREEN },
        Stroke { name: "twig-b", parent: Some("twig"), curve: b, width: (5.0, 2.0), colour: GREEN },
    ];
    write_part(folder, "willow-twig", (230, 200), &strokes, Trace::Svg)?;
    write_text(
        folder,
        "willow.plant.toml",
        "# The willow: a forked trunk with the same twig hanging from both boughs, all traced in SVG.\n\
         name = \"willow\"\n\n\
         [[parts]]\nname = \"willow-trunk\"\n\n\
         [[parts]]\nname = \"twig-left\"\npart = \"willow-twig\"\n\
         attach = { part = \"willow-trunk\", branch = \"bough-left\", at_s = 110.0, angle_degrees = 20.0 }\n\n\
         [[parts]]\nname = \"twig-right\"\npart = \"willow-twig\"\nscale = 0.9\n\
         attach = { part = \"willow-trunk\", branch = \"bough-right\", at_s = 100.0, angle_degrees = -15.0 }\n",
    )
}

/// A side branch leaving `parent` at arc length `at`, turned by `turn` radians from it.
fn side(parent: &KnownCurve, at: f64, turn: f64, radius: f64, length: f64, bend: f64) -> KnownCurve {
    let tangent = parent.tangent(at);
    KnownCurve::arc(parent.point(at), tangent[1].atan2(tangent[0]) + turn, radius, length, bend)
}

/// An arm of a [`fork`]: name, initial angle, radius, arc length and turn of a circular arc
/// ([`KnownCurve::arc`]), and the widths at base and tip.
type Arm = (&'static str, f64, f64, f64, f64, (f64, f64));

/// `root` and two arms of its colour leaving its tip.
fn fork(root: Stroke, arms: [Arm; 2]) -> Vec<Stroke> {
    let tip = root.curve.point(root.curve.length());
    let (parent, colour) = (root.name, root.colour);
    let mut strokes = vec![root];
    strokes.extend(arms.map(|(name, angle, radius, length, turn, width)| Stroke {
        name,
        parent: Some(parent),
        curve: KnownCurve::arc(tip, angle, radius, length, turn),
        width,
        colour,
    }));
    strokes
}

#[derive(Clone, Copy, PartialEq)]
enum Trace {
    Json,
    Svg,
    None,
}

fn write_part(folder: &Path, name: &str, size: (usize, usize), strokes: &[Stroke], trace: Trace) -> Result<()> {
    let branches: Vec<PaintedBranch> = strokes
        .iter()
        .enumerate()
        .map(|(index, stroke)| PaintedBranch {
            curve: stroke.curve.clone(),
            width_base: stroke.width.0,
            width_tip: stroke.width.1,
            texture: StripTexture::bark(17 + index as u64, stroke.colour),
        })
        .collect();
    let painting: Raster = paint(&branches, size.0, size.1, 4);
    painting.to_straight_rgba8().save(folder.join(format!("{name}.tga"))).with_context(|| format!("{name}.tga"))?;
    match trace {
        Trace::Json => write_text(folder, &format!("{name}.trace.json"), &json_trace(name, strokes)),
        Trace::Svg => write_text(folder, &format!("{name}.svg"), &svg_trace(name, size, strokes)),
        Trace::None => Ok(()),
    }
}

fn points(curve: &KnownCurve, spacing: f64) -> Vec<[f64; 2]> {
    curve.control_points(spacing)
}

fn json_trace(name: &str, strokes: &[Stroke]) -> String {
    let mut out = format!(
        "{{\n  \"image\": \"{name}.tga\",\n  \"origin\": \"top-left\",\n  \"pixel_center\": 0.5,\n  \"units\": \"pixels\",\n  \"branches\": [\n"
    );
    for (index, stroke) in strokes.iter().enumerate() {
        let list: Vec<String> =
            points(&stroke.curve, 8.0).iter().map(|p| format!("[{:.2}, {:.2}]", p[0], p[1])).collect();
        let parent = stroke.parent.map(|p| format!(", \"parent\": \"{p}\"")).unwrap_or_default();
        let _ = write!(out, "    {{\"name\": \"{}\"{parent}, \"points\": [{}]}}", stroke.name, list.join(", "));
        out.push_str(if index + 1 < strokes.len() { ",\n" } else { "\n" });
    }
    out.push_str("  ]\n}\n");
    out
}

/// Cubic Bezier path data through the curve's points (uniform Catmull-Rom tangents), the way
/// a drawing program stores a smooth stroke.
fn bezier(curve: &KnownCurve) -> String {
    let p = points(curve, 16.0);
    let at = |i: isize| p[i.clamp(0, p.len() as isize - 1) as usize];
    let mut d = format!("M {:.2},{:.2}", p[0][0], p[0][1]);
    for i in 0..p.len() as isize - 1 {
        let (a, b, c, e) = (at(i - 1), at(i), at(i + 1), at(i + 2));
        let _ = write!(
            d,
            " C {:.2},{:.2} {:.2},{:.2} {:.2},{:.2}",
            b[0] + (c[0] - a[0]) / 6.0,
            b[1] + (c[1] - a[1]) / 6.0,
            c[0] - (e[0] - b[0]) / 6.0,
            c[1] - (e[1] - b[1]) / 6.0,
            c[0],
            c[1]
        );
    }
    d
}

fn svg_trace(name: &str, size: (usize, usize), strokes: &[Stroke]) -> String {
    // Inkscape-style: the painting placed as an <image>, the root path first in a layer group,
    // children nested in sub-groups; the last child names its parent with data-parent instead.
    let (w, h) = size;
    let mut out = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" xmlns:xlink=\"http://www.w3.org/1999/xlink\"\n     \
         xmlns:inkscape=\"http://www.inkscape.org/namespaces/inkscape\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\">\n  \
         <image xlink:href=\"{name}.tga\" x=\"0\" y=\"0\" width=\"{w}\" height=\"{h}\"/>\n  \
         <g inkscape:label=\"trace\" inkscape:groupmode=\"layer\" transform=\"translate(0.5, -0.25)\">\n"
    );
    let style = "fill:none;stroke:#ff2a2a;stroke-width:1.5";
    for (index, stroke) in strokes.iter().enumerate() {
        // The group's translation is undone in the path data.
        let d = bezier(&stroke.curve.translated(-0.5, 0.25));
        let id = format!("path{}", 100 + index);
        match (index, stroke.parent) {
            (0, _) | (_, None) => {
                let _ = writeln!(
                    out,
                    "    <path id=\"{id}\" inkscape:label=\"{}\" style=\"{style}\" d=\"{d}\"/>",
                    stroke.name
                );
            }
            (i, Some(parent)) if i + 1 == strokes.len() && strokes.len() > 2 => {
                let _ = writeln!(
                    out,
                    "    <path id=\"{id}\" inkscape:label=\"{}\" data-parent=\"{parent}\" style=\"{style}\" d=\"{d}\"/>",
                    stroke.name
                );
            }
            _ => {
                let _ = writeln!(
                    out,
                    "    <g><path id=\"{id}\" inkscape:label=\"{}\" style=\"{style}\" d=\"{d}\"/></g>",
                    stroke.name
                );
            }
        }
    }
    out.push_str("  </g>\n</svg>\n");
    out
}

fn write_depth(folder: &Path, name: &str, size: (usize, usize), brightness: impl Fn(f64, f64) -> f64) -> Result<()> {
    let image = image::GrayImage::from_fn(size.0 as u32, size.1 as u32, |x, y| {
        image::Luma([(brightness(x as f64 + 0.5, y as f64 + 0.5) * 255.0).round() as u8])
    });
    image.save(folder.join(format!("{name}.depth.tga"))).with_context(|| format!("{name}.depth.tga"))
}

fn write_text(folder: &Path, name: &str, text: &str) -> Result<()> {
    crate::write_file(&folder.join(name), text)
}
