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
        "{} branches, {} segments, {} warnings. Red: spine; yellow: thickness; blue: segment ticks; green: base; \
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
        // Ticks at every cut, the segment index beside every few.
        let label_every =
            ((branch.cuts.len() as f64 * 12.0 / (length * f64::from(zoom)).max(1.0)).ceil() as usize).max(1);
        for (index, &s) in branch.cuts.iter().enumerate() {
            let point = branch.spine.at(s);
            let half = branch.profile.at(s) / 2.0 + 3.0;
            let a = [point.position[0] - half * point.normal[0], point.position[1] - half * point.normal[1]];
            let b = [point.position[0] + half * point.normal[0], point.position[1] + half * point.normal[1]];
            line(&mut canvas, to_canvas(a), to_canvas(b), TICK, 1.0);
            if index + 1 < branch.cuts.len() && index % label_every == 0 {
                let at = to_canvas(b);
                text(&mut canvas, at[0] as u32 + 1, at[1] as u32, &index.to_string(), TICK);
            }
        }
        let base = to_canvas(branch.spine.at(0.0).position);
        let tip = to_canvas(branch.spine.at(length).position);
        disc(&mut canvas, base, 3.0, BASE);
        disc(&mut canvas, tip, 3.0, if out.clipped_tip { [255, 0, 0] } else { TIP });
        text(&mut canvas, base[0] as u32 + 4, base[1] as u32 + 2, &out.name, TEXT);
    }
    if let Some(info) = input.auto {
        for &junction in &info.junctions {
            disc(&mut canvas, to_canvas(junction), 4.0, JUNCTION);
        }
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
