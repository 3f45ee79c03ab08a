//! Shared helpers of the tracing tests (and the trace bench): synthetic bent strips with a known
//! answer, the stage's inputs and hand traces built from them, the committed sample parts, the
//! `sprig` binary, and metrics.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

use sprig::trace::raster::{Raster, psnr};
use sprig::trace::spline::Spine;
use sprig::trace::straighten::{self, Sampler};
use sprig::trace::synthetic::{KnownCurve, PaintedBranch, StripTexture, paint, truth_strip};
use sprig::trace::{PartInput, Source};

/// Supersampling of every synthetic painting (per axis).
pub const SUPERSAMPLE: usize = 4;
/// Pixels trimmed at each end of a strip before comparing (there the strip samples past the
/// painted branch).
pub const END_TRIM: usize = 6;

/// A painted case: the branches, the painting, its size.
pub struct Case {
    pub branches: Vec<PaintedBranch>,
    pub painting: Raster,
}

/// Places curves so that everything fits with `margin` pixels around, and paints them.
pub fn paint_case(curves: Vec<(KnownCurve, f64, f64, StripTexture)>, margin: f64) -> Case {
    let max_width = curves.iter().map(|(_, base, tip, _)| base.max(*tip)).fold(0.0, f64::max);
    let bounds = curves
        .iter()
        .map(|(curve, ..)| curve.bounds())
        .fold([f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY], |b, c| {
            [b[0].min(c[0]), b[1].min(c[1]), b[2].max(c[2]), b[3].max(c[3])]
        });
    let pad = max_width / 2.0 + margin;
    let (dx, dy) = ((pad - bounds[0]).round(), (pad - bounds[1]).round());
    let width = (bounds[2] - bounds[0] + 2.0 * pad).ceil() as usize;
    let height = (bounds[3] - bounds[1] + 2.0 * pad).ceil() as usize;
    let branches: Vec<PaintedBranch> = curves
        .into_iter()
        .map(|(curve, width_base, width_tip, texture)| PaintedBranch {
            curve: curve.translated(dx, dy),
            width_base,
            width_tip,
            texture,
        })
        .collect();
    let painting = paint(&branches, width, height, SUPERSAMPLE);
    Case { branches, painting }
}

/// An arc of width `width` with curvature * width / 2 = `bend`, at most `max_length` long and at
/// most 270 degrees (so it never overlaps itself).
pub fn arc_case(bend: f64, width: f64, max_length: f64, texture: StripTexture) -> Case {
    let curve = if bend == 0.0 {
        KnownCurve::line([0.0, 0.0], 0.3, max_length)
    } else {
        let radius = width / 2.0 / bend;
        let length = max_length.min(1.5 * std::f64::consts::PI * radius);
        KnownCurve::arc([0.0, 0.0], 0.3, radius, length, 1.0)
    };
    paint_case(vec![(curve, width, width, texture)], 6.0)
}

/// A stem 100 px long growing straight up from (0, 200) that splits at its top into two arcs of
/// `radius` and `arm_length`, turned `spread` radians to either side: stem, left arm, right arm.
pub fn y_fork_curves(spread: f64, radius: f64, arm_length: f64) -> [KnownCurve; 3] {
    let stem = KnownCurve::line([0.0, 200.0], -std::f64::consts::FRAC_PI_2, 100.0);
    let top = stem.point(stem.length());
    let left = KnownCurve::arc(top, -std::f64::consts::FRAC_PI_2 - spread, radius, arm_length, -1.0);
    let right = KnownCurve::arc(top, -std::f64::consts::FRAC_PI_2 + spread, radius, arm_length, 1.0);
    [stem, left, right]
}

/// The stage's input for part `name`: its painting and, if given, a hand trace; no depth map and
/// no preview.
pub fn part_input<'a>(name: &'a str, painting: Source<'a>, trace: Option<Source<'a>>) -> PartInput<'a> {
    PartInput { name, painting, trace, depth: None, preview: false }
}

/// Whether `report` carries a warning with `code`.
pub fn has_warning(report: &sprig::trace::TraceReport, code: &str) -> bool {
    report.warnings.iter().any(|warning| warning.code == code)
}

/// Points as a JSON trace lists them: `[x, y]` pairs to three decimals, comma separated.
pub fn json_points(points: &[[f64; 2]]) -> String {
    points.iter().map(|p| format!("[{:.3}, {:.3}]", p[0], p[1])).collect::<Vec<_>>().join(", ")
}

/// A JSON hand trace of one branch `name` through `points`.
pub fn one_branch_trace(name: &str, points: &[[f64; 2]]) -> String {
    format!(r#"{{"branches": [{{"name": "{name}", "points": [{}]}}]}}"#, json_points(points))
}

/// One painted branch along `curve` and its hand trace (branch "main", control points every
/// 8 px): the painting as TGA bytes and the JSON trace, as the graph tests write them.
pub fn painted_part(curve: KnownCurve, width_base: f64, width_tip: f64, texture: StripTexture) -> (Vec<u8>, String) {
    let case = paint_case(vec![(curve, width_base, width_tip, texture)], 6.0);
    (tga_bytes(&case.painting), one_branch_trace("main", &case.branches[0].curve.control_points(8.0)))
}

/// The plant tests' arc part (`bend` over `length` px, 14 to 8 px wide, bark): the files
/// `plants/NAME.tga` and `plants/NAME.json` with their bytes.
pub fn arc_part_files(name: &str, bend: f64, length: f64) -> [(String, Vec<u8>); 2] {
    let curve = KnownCurve::arc([0.0, 0.0], bend, length, 120.0, 1.0);
    let (painting, trace) = painted_part(curve, 14.0, 8.0, StripTexture::bark(5, [0.4, 0.3, 0.2]));
    [(format!("plants/{name}.tga"), painting), (format!("plants/{name}.json"), trace.into_bytes())]
}

/// The hand-traced twig of the command-line tests, written into `folder` as `twig.tga` and
/// `twig.json` (control points every 8 px); returns both paths and the twig's true curve.
pub fn write_twig(folder: &Path) -> (PathBuf, PathBuf, KnownCurve) {
    let case = paint_case(
        vec![(KnownCurve::arc([0.0, 0.0], 0.2, 80.0, 120.0, 1.0), 14.0, 8.0, StripTexture::bark(5, [0.4, 0.3, 0.2]))],
        6.0,
    );
    let part = folder.join("twig.tga");
    std::fs::write(&part, tga_bytes(&case.painting)).expect("write part");
    let curve = case.branches[0].curve.clone();
    let trace = folder.join("twig.json");
    std::fs::write(&trace, one_branch_trace("twig", &curve.control_points(8.0))).expect("write trace");
    (part, trace, curve)
}

/// The `sprig` binary under test.
pub fn sprig() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sprig"))
}

/// `sprig trace PART --trace TRACE -o OUT`.
pub fn sprig_trace(part: &Path, trace: &Path, out: &Path) -> Command {
    let mut command = sprig();
    command.arg("trace").arg(part).arg("--trace").arg(trace).arg("-o").arg(out);
    command
}

/// The committed sample parts in `assets-src/plants/`.
pub const SAMPLE_PARTS: [&str; 5] = ["fern-stem", "fern-frond", "fern-leaf", "willow-trunk", "willow-twig"];

/// The folder of the committed sample plants.
pub fn samples_folder() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets-src/plants")
}

/// A sample part's files as `sprig trace` is given them: `NAME.tga`, its hand trace
/// (`NAME.trace.json` or `NAME.svg`) when it has one, and its depth map `NAME.depth.tga` when it
/// has one.
pub struct SamplePart {
    pub name: String,
    painting_name: String,
    painting: Vec<u8>,
    trace: Option<(String, Vec<u8>)>,
    depth: Option<Vec<u8>>,
}

impl SamplePart {
    pub fn read(name: &str) -> Self {
        let folder = samples_folder();
        let read = |file: &str| std::fs::read(folder.join(file)).ok();
        let painting_name = format!("{name}.tga");
        let painting = read(&painting_name).expect("sample painting");
        let trace = [format!("{name}.trace.json"), format!("{name}.svg")]
            .into_iter()
            .find_map(|file| read(&file).map(|bytes| (file, bytes)));
        let depth = read(&format!("{name}.depth.tga"));
        Self { name: name.to_string(), painting_name, painting, trace, depth }
    }

    pub fn input(&self) -> PartInput<'_> {
        PartInput {
            name: &self.name,
            painting: Source { name: &self.painting_name, bytes: &self.painting },
            trace: self.trace.as_ref().map(|(name, bytes)| Source { name, bytes }),
            depth: self.depth.as_deref().map(|bytes| Source { name: "depth.tga", bytes }),
            preview: false,
        }
    }
}

/// Straightens `case`'s first branch along `spine` into a strip of the branch's exact width and
/// returns the PSNR (dB) of its colour against the ground truth over the interior.
pub fn round_trip_psnr(case: &Case, spine: &Spine, sampler: Sampler) -> f64 {
    let branch = &case.branches[0];
    let rows = branch.width_base.round() as usize;
    let columns = branch.curve.length().floor() as usize;
    let strip = straighten::straighten(&case.painting, spine, 0.0, columns, rows, sampler);
    strip_psnr(case, &strip)
}

/// The peer: ImageJ's `Straightener.straightenLine` re-implemented (Kocsis et al. 1991; ImageJ
/// `ij/plugin/Straightener.java`): column i at arc length s = i, the direction the backward
/// difference p[i] - p[i-1] (p[-1] extrapolated), W samples across starting at n = -W/2, 1 px
/// apart, bilinear. Premultiplied here, so only the offsets and the filter differ from sprig.
pub fn imagej_straighten(painting: &Raster, spine: &Spine, columns: usize, rows: usize) -> Raster {
    let points: Vec<[f64; 2]> = (0..columns).map(|i| spine.at(i as f64).position).collect();
    let mut strip = Raster::new(columns, rows);
    for i in 0..columns {
        let previous =
            if i == 0 { [2.0 * points[0][0] - points[1][0], 2.0 * points[0][1] - points[1][1]] } else { points[i - 1] };
        let (dx, dy) = (points[i][0] - previous[0], points[i][1] - previous[1]);
        let length = dx.hypot(dy).max(1e-12);
        let normal = [-dy / length, dx / length];
        for k in 0..rows {
            let n = k as f64 - rows as f64 / 2.0;
            strip.set(i, k, painting.bilinear(points[i][0] + n * normal[0], points[i][1] + n * normal[1]));
        }
    }
    strip
}

/// PSNR (dB) of a straightened strip's colour against `case`'s ground truth over the interior.
pub fn strip_psnr(case: &Case, strip: &Raster) -> f64 {
    let branch = &case.branches[0];
    let (columns, rows) = (strip.width, strip.height);
    let truth = truth_strip(&branch.texture, columns, rows, SUPERSAMPLE);
    let mut sum = 0.0;
    let mut count = 0;
    for k in 0..rows {
        for i in END_TRIM..columns - END_TRIM {
            let colour = straighten::unpremultiply(strip.get(i, k), 1e-3).unwrap_or([0.0; 3]);
            let expected = truth[k * columns + i];
            for channel in 0..3 {
                let difference = f64::from(colour[channel] - expected[channel]);
                sum += difference * difference;
                count += 1;
            }
        }
    }
    psnr(sum / count as f64)
}

/// The true spine, through points every 0.5 px of the known curve.
pub fn true_spine(curve: &KnownCurve) -> Spine {
    Spine::through(&curve.control_points(0.5), sprig::trace::spline::SplineKind::Natural).expect("spine")
}

/// Encodes a premultiplied raster as an RGBA TGA (straight alpha), as an artist would save it.
pub fn tga_bytes(raster: &Raster) -> Vec<u8> {
    let rgba: Vec<u8> = raster.pixels.iter().flat_map(|&p| sprig::trace::raster::straight_rgba8(p)).collect();
    sprig::trace::encode_tga_rgba(raster.width, raster.height, &rgba).expect("tga")
}

/// Mean and max distance (pixels) from points sampled on `spine` over [from, to] of its arc
/// length to the known curve (brute force over the curve's dense points).
pub fn distance_to_curve(spine: &Spine, curve: &KnownCurve, from: f64, to: f64) -> (f64, f64) {
    let mut sum = 0.0;
    let mut max: f64 = 0.0;
    let mut count = 0;
    let mut s = from;
    while s <= to {
        let p = spine.at(s).position;
        let d = curve
            .points()
            .windows(2)
            .map(|pair| point_segment_distance(p, pair[0], pair[1]))
            .fold(f64::INFINITY, f64::min);
        sum += d;
        max = max.max(d);
        count += 1;
        s += 1.0;
    }
    (sum / count.max(1) as f64, max)
}

pub fn point_segment_distance(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let length_squared = dx * dx + dy * dy;
    let t = if length_squared > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / length_squared).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p[0] - a[0] - t * dx).hypot(p[1] - a[1] - t * dy)
}

/// An Archimedean spiral of three turns 0.9 widths apart, `width` wide: neighbouring turns merge
/// into a self-touching curl.
pub fn touching_curl_case(width: f64) -> Case {
    let pitch = 0.9 * width;
    let curve = KnownCurve::parametric(move |t| {
        let angle = 1.0 + t * 3.0 * std::f64::consts::TAU;
        let radius = 30.0 + pitch * (angle - 1.0) / std::f64::consts::TAU;
        [radius * angle.cos(), radius * angle.sin()]
    });
    paint_case(vec![(curve, width, width, StripTexture::soft(4))], 8.0)
}
