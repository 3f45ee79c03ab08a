//! The artist's preview PNG: the trace over the painting (spine, segment ticks and indices,
//! thickness as offset curves, bases, tips and junctions marked, pruned spurs faded), the
//! rest-pose re-skin, a heat map of its difference to the painting, the straightened strip with
//! segment boundaries, and the warnings in text.

use image::{Rgba, RgbaImage};
use sprig_runtime::format::plant::SegmentList;

use super::auto::AutoTraceInfo;
use super::raster::Raster;
use super::report::Warning;
use super::spline::{Spine, Vec2};
use super::thickness::ThicknessProfile;

/// One traced branch as the preview draws it.
#[derive(Debug, Clone, Copy)]
pub struct PreviewBranch<'a> {
    pub spine: &'a Spine,
    pub profile: &'a ThicknessProfile,
    pub cuts: &'a [f64],
}

/// Everything the preview shows.
#[derive(Debug, Clone, Copy)]
pub struct PreviewInput<'a> {
    pub painting: &'a Raster,
    pub reskin: &'a Raster,
    /// Per-pixel absolute error of the re-skin (max over channels).
    pub errors: &'a [f32],
    pub strip_rgba: &'a [u8],
    pub segments: &'a SegmentList,
    pub branches: &'a [PreviewBranch<'a>],
    pub auto: Option<&'a AutoTraceInfo>,
    pub warnings: &'a [Warning],
    pub reskin_psnr_db: f64,
}

const BACKGROUND: [u8; 3] = [40, 42, 48];
const SPINE: [u8; 3] = [255, 60, 60];
const OFFSET: [u8; 3] = [255, 210, 60];
const TICK: [u8; 3] = [120, 230, 255];
const TEXT: [u8; 3] = [235, 235, 235];
const JUNCTION: [u8; 3] = [255, 80, 255];
const BASE: [u8; 3] = [80, 255, 120];
const TIP: [u8; 3] = [255, 140, 40];
const GAP: u32 = 8;
const LINE_HEIGHT: u32 = 10;

/// Where the three image panels (painting + trace, re-skin, difference) of a painting this size
/// sit in the preview: their top-left corners, and the zoom of each painting pixel.
pub fn panel_layout(width: u32, height: u32) -> ([[u32; 2]; 3], u32) {
    // Small parts are drawn larger so ticks and numbers stay legible.
    let zoom = (480 / width.max(height).max(1)).clamp(1, 3);
    let panel_w = width * zoom;
    let top = GAP + LINE_HEIGHT;
    ([[GAP, top], [2 * GAP + panel_w, top], [3 * GAP + 2 * panel_w, top]], zoom)
}

/// Renders the preview as PNG bytes.
pub fn render(input: &PreviewInput) -> anyhow::Result<Vec<u8>> {
    let (width, height) = (input.painting.width as u32, input.painting.height as u32);
    let (panels, zoom) = panel_layout(width, height);
    let (panel_w, panel_h) = (width * zoom, height * zoom);
    let strip = (input.segments.strip.width, input.segments.strip.height);
    let canvas_w_guess = (3 * panel_w + 4 * GAP).max(strip.0 + 2 * GAP).max(360);
    let columns_of_text = ((canvas_w_guess - 2 * GAP) / 8).max(20) as usize;
    let mut lines: Vec<(String, [u8; 3])> = Vec::new();
    let summary = format!(
        "{} branches, {} segments, {} warnings. Red: spine; yellow: thickness; blue: segment ticks, every few numbered; green: base; \
         orange: tip (red: clipped); magenta: junction; grey: pruned spur.",
        input.segments.branches.len(),
        input.segments.branches.iter().map(|b| b.segments.len()).sum::<usize>(),
        input.warnings.len()
    );
    lines.extend(wrap(&summary, columns_of_text).into_iter().map(|line| (line, TEXT)));
    for warning in input.warnings {
        let message = format!("! {}: {}", warning.code, warning.message);
        lines.extend(wrap(&message, columns_of_text).into_iter().map(|line| (line, [255, 200, 120])));
    }
    let names: Vec<&str> = input.segments.branches.iter().map(|branch| branch.name.as_str()).collect();
    let junctions = input.auto.map_or(&[][..], |info| &info.junctions[..]);
    let labels = place_labels([width, height], input.branches, &names, junctions, panels[0], zoom);
    if !labels.unplaced_names.is_empty() {
        let names = labels.unplaced_names.join(", ");
        let message = format!("Branches without room for a name on the painting: {names}.");
        lines.extend(wrap(&message, columns_of_text).into_iter().map(|line| (line, TEXT)));
    }
    let text_lines = lines.len() as u32;
    let canvas_w = (3 * panel_w + 4 * GAP).max(strip.0 + 2 * GAP).max(360);
    let canvas_h = GAP + LINE_HEIGHT + panel_h + GAP + LINE_HEIGHT + strip.1 + GAP + text_lines * LINE_HEIGHT + GAP;
    let mut canvas =
        RgbaImage::from_pixel(canvas_w, canvas_h, Rgba([BACKGROUND[0], BACKGROUND[1], BACKGROUND[2], 255]));

    let top = panels[0][1];
    let columns = panels.map(|panel| panel[0]);
    text(&mut canvas, columns[0], GAP, "painting + trace", TEXT);
    text(&mut canvas, columns[1], GAP, &format!("rest-pose re-skin {:.1} dB", input.reskin_psnr_db), TEXT);
    text(&mut canvas, columns[2], GAP, "difference (x4)", TEXT);
    blit(&mut canvas, input.painting, columns[0], top, zoom);
    blit(&mut canvas, input.reskin, columns[1], top, zoom);
    heat_map(&mut canvas, input.errors, width, height, columns[2], top, zoom);

    let to_canvas = |p: Vec2| [f64::from(columns[0]) + p[0] * f64::from(zoom), f64::from(top) + p[1] * f64::from(zoom)];
    if let Some(info) = input.auto {
        for spur in &info.pruned_spurs {
            for pair in spur.windows(2) {
                line(&mut canvas, to_canvas(pair[0]), to_canvas(pair[1]), [160, 160, 160], 0.45);
            }
        }
    }
    for (branch, out) in input.branches.iter().zip(&input.segments.branches) {
        let length = branch.spine.length();
        let steps = (length.ceil() as usize).max(1);
        for side in [-0.5, 0.5] {
            let offset = |s: f64| {
                let point = branch.spine.at(s);
                let half = side * branch.profile.at(s);
                [point.position[0] + half * point.normal[0], point.position[1] + half * point.normal[1]]
            };
            for i in 0..steps {
                let (a, b) = (i as f64 * length / steps as f64, (i + 1) as f64 * length / steps as f64);
                line(&mut canvas, to_canvas(offset(a)), to_canvas(offset(b)), OFFSET, 0.8);
            }
        }
        for i in 0..steps {
            let (a, b) = (i as f64 * length / steps as f64, (i + 1) as f64 * length / steps as f64);
            line(
                &mut canvas,
                to_canvas(branch.spine.at(a).position),
                to_canvas(branch.spine.at(b).position),
                SPINE,
                1.0,
            );
        }
        // A tick across the branch body at every cut: kept inside the thickness so that ticks at
        // a tight bend do not cross each other outside it.
        for &s in branch.cuts {
            let point = branch.spine.at(s);
            let half = branch.profile.at(s) / 2.0 + 1.0;
            let a = [point.position[0] - half * point.normal[0], point.position[1] - half * point.normal[1]];
            let b = [point.position[0] + half * point.normal[0], point.position[1] + half * point.normal[1]];
            line(&mut canvas, to_canvas(a), to_canvas(b), TICK, 1.0);
        }
        let base = to_canvas(branch.spine.at(0.0).position);
        let tip = to_canvas(branch.spine.at(length).position);
        disc(&mut canvas, base, 3.0, BASE);
        disc(&mut canvas, tip, 3.0, if out.clipped_tip { [255, 0, 0] } else { TIP });
    }
    if let Some(info) = input.auto {
        for &junction in &info.junctions {
            disc(&mut canvas, to_canvas(junction), 4.0, JUNCTION);
        }
    }
    for label in &labels.placed {
        let LabelRect { x, y, width, height } = label.rect;
        for py in y..y + height {
            for px in x..x + width {
                blend_pixel(&mut canvas, px, py, [0, 0, 0], 0.55);
            }
        }
        text(&mut canvas, (x + LABEL_PADDING) as u32, (y + LABEL_PADDING) as u32, &label.text, label.colour);
    }

    // The strip, with each branch's segment boundaries.
    let strip_top = top + panel_h + GAP + LINE_HEIGHT;
    text(&mut canvas, GAP, top + panel_h + GAP, "straightened strip (segment boundaries)", TEXT);
    for y in 0..strip.1 {
        for x in 0..strip.0 {
            let offset = 4 * (y * strip.0 + x) as usize;
            let texel = &input.strip_rgba[offset..offset + 4];
            let checker = if (x / 4 + y / 4) % 2 == 0 { 70.0 } else { 95.0 };
            let alpha = f32::from(texel[3]) / 255.0;
            let blend = |c: u8| (f32::from(c) * alpha + checker * (1.0 - alpha)).round() as u8;
            canvas.put_pixel(GAP + x, strip_top + y, Rgba([blend(texel[0]), blend(texel[1]), blend(texel[2]), 255]));
        }
    }
    for out in &input.segments.branches {
        let [_, rect_y, _, rect_h] = out.strip_rect;
        for segment in &out.segments {
            let x = f64::from(GAP) + f64::from(segment.u_range[0]);
            line(
                &mut canvas,
                [x, f64::from(strip_top + rect_y)],
                [x, f64::from(strip_top + rect_y + rect_h)],
                TICK,
                0.7,
            );
        }
    }

    // Text: summary and warnings.
    let mut y = strip_top + strip.1 + GAP;
    for (line, colour) in &lines {
        text(&mut canvas, GAP, y, line, *colour);
        y += LINE_HEIGHT;
    }

    let mut bytes = Vec::new();
    image::DynamicImage::ImageRgba8(canvas).write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::Png)?;
    Ok(bytes)
}

/// Splits text into lines of at most `columns` characters at spaces.
fn wrap(text: &str, columns: usize) -> Vec<String> {
    let mut lines = vec![String::new()];
    for word in text.split(' ') {
        let current = lines.last_mut().map_or(0, |line| line.len());
        if current > 0 && current + 1 + word.len() > columns {
            lines.push(String::new());
        }
        if let Some(line) = lines.last_mut() {
            if !line.is_empty() {
                line.push(' ');
            }
            line.push_str(word);
        }
    }
    lines
}

/// Composites a premultiplied raster over a checkerboard at an integer zoom.
fn blit(canvas: &mut RgbaImage, raster: &Raster, left: u32, top: u32, zoom: u32) {
    for y in 0..raster.height as u32 * zoom {
        for x in 0..raster.width as u32 * zoom {
            let texel = raster.get((x / zoom) as usize, (y / zoom) as usize);
            let checker = if (x / 8 + y / 8) % 2 == 0 { 70.0 / 255.0 } else { 95.0 / 255.0 };
            let value = |c: usize| ((texel[c] + checker * (1.0 - texel[3])).clamp(0.0, 1.0) * 255.0).round() as u8;
            canvas.put_pixel(left + x, top + y, Rgba([value(0), value(1), value(2), 255]));
        }
    }
}

/// Black -> red -> yellow -> white as the error goes from 0 to 0.25.
fn heat_map(canvas: &mut RgbaImage, errors: &[f32], width: u32, height: u32, left: u32, top: u32, zoom: u32) {
    for y in 0..height * zoom {
        for x in 0..width * zoom {
            let error = (errors[((y / zoom) * width + x / zoom) as usize] * 4.0).clamp(0.0, 1.0);
            let ramp = |start: f32| ((error * 3.0 - start).clamp(0.0, 1.0) * 255.0).round() as u8;
            canvas.put_pixel(left + x, top + y, Rgba([ramp(0.0), ramp(1.0), ramp(2.0), 255]));
        }
    }
}

fn blend_pixel(canvas: &mut RgbaImage, x: i64, y: i64, colour: [u8; 3], alpha: f32) {
    if x < 0 || y < 0 || x >= i64::from(canvas.width()) || y >= i64::from(canvas.height()) {
        return;
    }
    let pixel = canvas.get_pixel_mut(x as u32, y as u32);
    for channel in 0..3 {
        pixel.0[channel] =
            (f32::from(pixel.0[channel]) * (1.0 - alpha) + f32::from(colour[channel]) * alpha).round() as u8;
    }
}

/// A one-pixel line, stepped at half-pixel intervals.
fn line(canvas: &mut RgbaImage, a: Vec2, b: Vec2, colour: [u8; 3], alpha: f32) {
    let steps = ((b[0] - a[0]).abs().max((b[1] - a[1]).abs()) * 2.0).ceil().max(1.0) as usize;
    let mut last = (i64::MIN, i64::MIN);
    for i in 0..=steps {
        let t = i as f64 / steps as f64;
        let (x, y) = ((a[0] + t * (b[0] - a[0])).floor() as i64, (a[1] + t * (b[1] - a[1])).floor() as i64);
        if (x, y) != last {
            blend_pixel(canvas, x, y, colour, alpha);
            last = (x, y);
        }
    }
}

fn disc(canvas: &mut RgbaImage, centre: Vec2, radius: f64, colour: [u8; 3]) {
    let r = radius.ceil() as i64;
    for dy in -r..=r {
        for dx in -r..=r {
            if ((dx * dx + dy * dy) as f64) <= radius * radius {
                blend_pixel(canvas, centre[0] as i64 + dx, centre[1] as i64 + dy, colour, 1.0);
            }
        }
    }
}

/// ASCII text in the 8x8 public-domain font of `font8x8`; other characters show as '?'.
fn text(canvas: &mut RgbaImage, x: u32, y: u32, string: &str, colour: [u8; 3]) {
    for (index, character) in string.chars().enumerate() {
        let code = if character.is_ascii() { character as usize } else { '?' as usize };
        let glyph = font8x8::legacy::BASIC_LEGACY[code];
        let left = i64::from(x) + 8 * index as i64;
        if left >= i64::from(canvas.width()) {
            break;
        }
        for (row, bits) in glyph.iter().enumerate() {
            for column in 0..8 {
                if bits & (1 << column) != 0 {
                    blend_pixel(canvas, left + column, i64::from(y) + row as i64, colour, 1.0);
                }
            }
        }
    }
}

/// Padding, in canvas pixels, between a label's text and the edge of its dark backing.
const LABEL_PADDING: i64 = 1;
/// Least distance along a branch, in canvas pixels, between two numbered ticks.
pub const LABEL_SPACING: f64 = 40.0;

/// A rectangle of canvas pixels: columns `x..x + width`, rows `y..y + height`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LabelRect {
    pub x: i64,
    pub y: i64,
    pub width: i64,
    pub height: i64,
}

impl LabelRect {
    pub fn overlaps(&self, other: &LabelRect) -> bool {
        self.x < other.x + other.width
            && other.x < self.x + self.width
            && self.y < other.y + other.height
            && other.y < self.y + self.height
    }

    pub fn contains(&self, other: &LabelRect) -> bool {
        other.x >= self.x
            && other.y >= self.y
            && other.x + other.width <= self.x + self.width
            && other.y + other.height <= self.y + self.height
    }

    /// The square of side `2 radius + 1` around a point.
    fn around(point: Vec2, radius: f64) -> Self {
        let r = radius.ceil() as i64;
        Self { x: point[0] as i64 - r, y: point[1] as i64 - r, width: 2 * r + 1, height: 2 * r + 1 }
    }
}

/// What a label names.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LabelKind {
    Branch,
    /// A segment's index, beside the tick where it starts.
    Segment,
}

/// A label the overlay draws: its text on a dark backing that covers `rect`.
#[derive(Debug, Clone, PartialEq)]
pub struct PlacedLabel {
    pub text: String,
    pub kind: LabelKind,
    pub rect: LabelRect,
    pub colour: [u8; 3],
}

/// Where the overlay's labels went.
#[derive(Debug, Clone, PartialEq)]
pub struct LabelLayout {
    /// No two overlap, none covers a marker, all lie on the painting's panel.
    pub placed: Vec<PlacedLabel>,
    /// The base, tip and junction markers the labels keep clear of.
    pub markers: Vec<LabelRect>,
    /// Branches whose name found no free place (listed in the text below instead).
    pub unplaced_names: Vec<String>,
}

/// Greedy placement against occupied rectangles: each label in turn takes the first of its
/// candidate places that stays on the panel and overlaps neither a marker nor a label placed
/// before it. Branch names go first (each tried around its base, then further along its spine),
/// then segment indices, at most one every [`LABEL_SPACING`] canvas pixels along a branch, each
/// tried beside either end of its tick, and dropped when there is no room.
pub fn place_labels(
    painting_size: [u32; 2],
    branches: &[PreviewBranch],
    names: &[&str],
    junctions: &[Vec2],
    panel: [u32; 2],
    zoom: u32,
) -> LabelLayout {
    let (width, height) = (i64::from(painting_size[0]), i64::from(painting_size[1]));
    let zoom_f = f64::from(zoom);
    let bounds = LabelRect {
        x: i64::from(panel[0]),
        y: i64::from(panel[1]),
        width: width * zoom as i64,
        height: height * zoom as i64,
    };
    let to_canvas = |p: Vec2| [f64::from(panel[0]) + p[0] * zoom_f, f64::from(panel[1]) + p[1] * zoom_f];
    let mut markers = Vec::new();
    for branch in branches {
        markers.push(LabelRect::around(to_canvas(branch.spine.at(0.0).position), 3.0));
        markers.push(LabelRect::around(to_canvas(branch.spine.at(branch.spine.length()).position), 3.0));
    }
    markers.extend(junctions.iter().map(|&junction| LabelRect::around(to_canvas(junction), 4.0)));
    let mut occupied = markers.clone();
    let mut placed = Vec::new();
    let mut unplaced_names = Vec::new();
    let mut try_place =
        |text: String, kind: LabelKind, colour: [u8; 3], candidates: &mut dyn Iterator<Item = LabelRect>| {
            let free = |rect: &LabelRect| bounds.contains(rect) && !occupied.iter().any(|other| other.overlaps(rect));
            let found = Iterator::find(&mut &mut *candidates, free);
            if let Some(rect) = found {
                occupied.push(rect);
                placed.push(PlacedLabel { text, kind, rect, colour });
            }
            found.is_some()
        };
    for (branch, &name) in branches.iter().zip(names) {
        let size = label_size(name);
        let length = branch.spine.length();
        // Around the base first, then at points further along the spine, on either side.
        let stations = [0.0, 0.15, 0.3, 0.45, 0.6, 0.75, 0.9].map(|fraction| fraction * length);
        let mut candidates = stations.into_iter().flat_map(|s| {
            let point = branch.spine.at(s);
            let centre = to_canvas(point.position);
            let reach = branch.profile.at(s) * zoom_f / 2.0;
            let tangent = point.tangent;
            let directions = [
                point.normal,
                [-point.normal[0], -point.normal[1]],
                [-tangent[0], -tangent[1]],
                [0.0, 1.0],
                [0.0, -1.0],
                [1.0, 0.0],
                [-1.0, 0.0],
            ];
            [4.0, 12.0, 24.0].into_iter().flat_map(move |distance| {
                directions.into_iter().map(move |direction| beside(centre, direction, reach + distance, size))
            })
        });
        if !try_place(name.to_string(), LabelKind::Branch, TEXT, &mut candidates) {
            unplaced_names.push(name.to_string());
        }
    }
    for branch in branches {
        let mut last_labelled = f64::NEG_INFINITY;
        // The last cut is the tip: it starts no segment.
        for (index, &s) in branch.cuts.iter().enumerate().take(branch.cuts.len().saturating_sub(1)) {
            if (s - last_labelled) * zoom_f < LABEL_SPACING {
                continue;
            }
            let text = index.to_string();
            let size = label_size(&text);
            let point = branch.spine.at(s);
            let centre = to_canvas(point.position);
            let reach = (branch.profile.at(s) / 2.0 + 1.0) * zoom_f;
            let sides = [point.normal, [-point.normal[0], -point.normal[1]]];
            let mut candidates = [2.0, 8.0].into_iter().flat_map(|distance| {
                sides.into_iter().map(move |direction| beside(centre, direction, reach + distance, size))
            });
            if try_place(text, LabelKind::Segment, TICK, &mut candidates) {
                last_labelled = s;
            }
        }
    }
    LabelLayout { placed, markers, unplaced_names }
}

/// A label's backing size for `text` in the 8x8 font.
fn label_size(text: &str) -> [i64; 2] {
    [8 * text.chars().count() as i64 + 2 * LABEL_PADDING, 8 + 2 * LABEL_PADDING]
}

/// The rectangle of `size` whose nearest side lies `distance` from `point` along the unit
/// `direction`: centred on the ray at `distance` plus its own half extent along it.
fn beside(point: Vec2, direction: Vec2, distance: f64, size: [i64; 2]) -> LabelRect {
    let (w, h) = (size[0] as f64, size[1] as f64);
    let extent = 0.5 * (direction[0].abs() * w + direction[1].abs() * h);
    let centre = [point[0] + direction[0] * (distance + extent), point[1] + direction[1] * (distance + extent)];
    LabelRect {
        x: (centre[0] - w / 2.0).round() as i64,
        y: (centre[1] - h / 2.0).round() as i64,
        width: size[0],
        height: size[1],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trace::spline::SplineKind;

    /// A tight spiral (radius shrinking from 40 to 6 px) cut every 3 px, and two more branches
    /// with long names starting at the same point as it: dense ticks, a hairpin-tight centre and
    /// colliding names.
    fn dense_trace() -> (Vec<Spine>, Vec<ThicknessProfile>, Vec<Vec<f64>>) {
        let centre = [60.0, 60.0];
        let spiral: Vec<Vec2> = (0..=120)
            .map(|k| {
                let t = f64::from(k) / 120.0;
                let (angle, radius) = (t * 3.0 * std::f64::consts::TAU, 40.0 - 34.0 * t);
                [centre[0] + radius * angle.cos(), centre[1] + radius * angle.sin()]
            })
            .collect();
        let start = spiral[0];
        let others = [
            vec![start, [start[0] + 10.0, start[1] + 30.0], [start[0] + 5.0, start[1] + 55.0]],
            vec![start, [start[0] - 40.0, start[1] + 10.0], [start[0] - 90.0, start[1] + 15.0]],
        ];
        let spines: Vec<Spine> = std::iter::once(spiral)
            .chain(others)
            .map(|points| Spine::through(&points, SplineKind::Natural).expect("spine"))
            .collect();
        let profiles = spines
            .iter()
            .map(|spine| ThicknessProfile { values: vec![5.0; spine.length().ceil() as usize + 1] })
            .collect();
        let cuts = spines
            .iter()
            .map(|spine| {
                let count = (spine.length() / 3.0).ceil() as usize;
                (0..=count).map(|k| spine.length() * k as f64 / count as f64).collect()
            })
            .collect();
        (spines, profiles, cuts)
    }

    #[test]
    fn labels_on_a_dense_trace_never_overlap_each_other_or_the_markers() {
        let (spines, profiles, cuts) = dense_trace();
        let branches: Vec<PreviewBranch> = (0..spines.len())
            .map(|k| PreviewBranch { spine: &spines[k], profile: &profiles[k], cuts: &cuts[k] })
            .collect();
        let names = ["a-long-spiral-branch", "second-branch-name", "third-branch-here"];
        for zoom in [1, 2, 3] {
            let panel = [8, 18];
            let layout = place_labels([140, 140], &branches, &names, &[[60.0, 60.0]], panel, zoom);
            let bounds = LabelRect { x: 8, y: 18, width: 140 * i64::from(zoom), height: 140 * i64::from(zoom) };
            for (k, label) in layout.placed.iter().enumerate() {
                assert!(bounds.contains(&label.rect), "zoom {zoom}: {label:?} leaves the panel");
                for other in &layout.placed[k + 1..] {
                    assert!(!label.rect.overlaps(&other.rect), "zoom {zoom}: {label:?} overlaps {other:?}");
                }
                for marker in &layout.markers {
                    assert!(!label.rect.overlaps(marker), "zoom {zoom}: {label:?} covers the marker {marker:?}");
                }
            }
            // Every name is either on the painting or listed, never both.
            let named: Vec<&str> =
                layout.placed.iter().filter(|l| l.kind == LabelKind::Branch).map(|l| l.text.as_str()).collect();
            for name in names {
                assert_ne!(named.contains(&name), layout.unplaced_names.iter().any(|n| n == name), "zoom {zoom}");
            }
            // Sparse: at most one index per LABEL_SPACING canvas pixels along each branch, but some.
            let indices = layout.placed.iter().filter(|l| l.kind == LabelKind::Segment).count();
            let most: usize = spines
                .iter()
                .map(|spine| (spine.length() * f64::from(zoom) / LABEL_SPACING).floor() as usize + 1)
                .sum();
            assert!(indices > 0 && indices <= most, "zoom {zoom}: {indices} labels, at most {most}");
        }
    }

    #[test]
    fn rectangles_overlap_only_when_they_share_a_pixel() {
        let a = LabelRect { x: 0, y: 0, width: 10, height: 10 };
        assert!(a.overlaps(&LabelRect { x: 9, y: 9, width: 5, height: 5 }));
        assert!(!a.overlaps(&LabelRect { x: 10, y: 0, width: 5, height: 5 }));
        assert!(!a.overlaps(&LabelRect { x: 0, y: 10, width: 5, height: 5 }));
        assert!(a.contains(&LabelRect { x: 0, y: 0, width: 10, height: 10 }));
        assert!(!a.contains(&LabelRect { x: 1, y: 0, width: 10, height: 10 }));
    }
}
