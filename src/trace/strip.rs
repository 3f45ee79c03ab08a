//! The strip texture: one rectangle per branch, stacked, each with a bleed ring, filled by
//! straightening the painting along the branch's spine, stored as 8-bit RGBA (straight colour
//! with edge extension, or premultiplied).

use super::geometry::BuiltBranch;
use super::raster::Raster;
use super::reskin::StripTexels;
use super::settings::TraceSettings;
use super::straighten;

/// The packed strip texture.
pub(super) struct Strip {
    pub(super) width: usize,
    pub(super) height: usize,
    /// Top row of every branch's rectangle (inside its bleed ring).
    pub(super) rect_y: Vec<usize>,
    pub(super) rgba: Vec<u8>,
}

impl Strip {
    /// The texels as the re-skin samples them.
    pub(super) fn texels(&self, premultiplied: bool) -> StripTexels<'_> {
        StripTexels { width: self.width, height: self.height, rgba: &self.rgba, premultiplied }
    }
}

/// The widest and tallest strip texture: the largest 2D texture every Direct3D 11 GPU loads.
pub const MAX_STRIP_SIDE: usize = 16384;
/// Strip texels allowed per painting pixel (with a floor of [`MIN_STRIP_TEXELS`]): filling the
/// strip costs about 60 bytes per texel.
pub const STRIP_TEXELS_PER_PIXEL: usize = 4;
pub const MIN_STRIP_TEXELS: usize = 1 << 22;

/// `Err` naming the trace when the strip of `built` would be wider or taller than a texture may
/// be, or hold more texels than the painting justifies; checked before it is allocated.
pub(super) fn check_size(
    painting: &Raster,
    built: &[BuiltBranch],
    names: &[&str],
    settings: &TraceSettings,
    trace_file: &str,
) -> Result<(), String> {
    let bleed = settings.bleed as usize;
    if let Some((index, branch)) = built.iter().enumerate().find(|(_, b)| b.columns + 2 * bleed > MAX_STRIP_SIDE) {
        return Err(format!(
            "{trace_file}: branch {:?} needs a strip {} texels wide; a strip texture is at most {MAX_STRIP_SIDE} wide \
             (split the branch)",
            names[index],
            branch.columns + 2 * bleed
        ));
    }
    let width = built.iter().map(|b| b.columns + 2 * bleed).max().unwrap_or(1);
    let height: usize = built.iter().map(|b| b.rows + 2 * bleed).sum();
    let allowed = (STRIP_TEXELS_PER_PIXEL * painting.width * painting.height).max(MIN_STRIP_TEXELS);
    if height > MAX_STRIP_SIDE || width.saturating_mul(height) > allowed {
        return Err(format!(
            "{trace_file}: the strip of its {} branches would be {width}x{height} texels; at most {MAX_STRIP_SIDE} a \
             side and {allowed} texels for a {}x{} painting",
            built.len(),
            painting.width,
            painting.height
        ));
    }
    Ok(())
}

/// Lays out and fills the strip of `built`.
pub(super) fn pack_strip(painting: &Raster, built: &[BuiltBranch], settings: &TraceSettings) -> Strip {
    // Strip layout: one rectangle per branch, stacked, each with a bleed ring.
    let bleed = settings.bleed as usize;
    let strip_width = round_up4(built.iter().map(|b| b.columns + 2 * bleed).max().unwrap_or(1));
    let mut rect_y = Vec::with_capacity(built.len());
    let mut cursor = 0;
    for branch in built {
        rect_y.push(cursor + bleed);
        cursor += branch.rows + 2 * bleed;
    }
    let strip_height = round_up4(cursor.max(1));
    let mut strip = Raster::new(strip_width, strip_height);
    // One edge extension of the painting serves every branch.
    let mut extended = Raster::new(painting.width, painting.height);
    extended.pixels = straighten::edge_extend(painting, straighten::EXTEND_MIN_ALPHA);
    for (branch, &y) in built.iter().zip(&rect_y) {
        let straight = straighten::straighten_extended(
            &extended,
            &branch.spine,
            0.0,
            branch.columns,
            branch.rows,
            settings.sampler,
        );
        // Copy with clamp-to-edge into the bleed ring.
        let (x0, y0) = (bleed as i64, y as i64);
        for ty in (y0 - bleed as i64)..(y0 + branch.rows as i64 + bleed as i64) {
            for tx in (x0 - bleed as i64)..(x0 + branch.columns as i64 + bleed as i64) {
                let sx = (tx - x0).clamp(0, branch.columns as i64 - 1) as usize;
                let sy = (ty - y0).clamp(0, branch.rows as i64 - 1) as usize;
                strip.set(tx as usize, ty as usize, straight.get(sx, sy));
            }
        }
    }
    let strip_rgba = if settings.premultiplied {
        rgba8(&strip.pixels)
    } else {
        rgba8(&straighten::edge_extend(&strip, 0.5 / 255.0))
    };
    Strip { width: strip_width, height: strip_height, rect_y, rgba: strip_rgba }
}

/// Texels in [0, 1] as 8-bit RGBA, rounded.
fn rgba8(texels: &[[f32; 4]]) -> Vec<u8> {
    texels.iter().flat_map(|texel| texel.map(|value| (value.clamp(0.0, 1.0) * 255.0).round() as u8)).collect()
}

fn round_up4(value: usize) -> usize {
    value.div_ceil(4) * 4
}
