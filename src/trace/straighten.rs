//! Texture straightening: resampling a bent branch into a straight strip along its spine's
//! normals (after ImageJ's Straighten, Kocsis et al. 1991, with the offsets corrected).
//!
//! Strip texel (i, k) of a branch sits at arc length s = i + 0.5 and normal offset
//! n = k + 0.5 - rows / 2 (pixel centres at integer + 0.5 on both axes: ImageJ samples at s = i
//! and n = k - W/2, half a pixel off, which costs about 14 dB against a centred reference). The
//! painting is sampled premultiplied with a bicubic kernel, so transparent pixels carry no colour
//! into the branch's edge.

use super::raster::{BSplineImage, Raster};
use super::spline::Spine;

/// Which reconstruction filter samples the painting.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Sampler {
    /// Interpolating cubic B-spline (prefiltered): the most accurate.
    #[default]
    BSpline,
    /// Keys cubic convolution (a = -0.5).
    Bicubic,
    /// Bilinear (about 10 dB worse on the round trip; kept for comparison).
    Bilinear,
}

/// Alpha below which a painting pixel's colour is not trusted and is extended from neighbours.
pub const EXTEND_MIN_ALPHA: f32 = 1.0 / 512.0;

/// Straightens the `columns` x `rows` strip of `spine` out of `painting`, premultiplied.
/// Column i is at s = s_offset + i + 0.5.
///
/// Colour and alpha are interpolated separately: the straight colour is first extended from the
/// covered pixels into the transparent ones (so the kernel never pulls in the undefined colour
/// of empty pixels, and an interpolated premultiplied colour is never divided by a small,
/// ringing alpha), then both are sampled with the same kernel.
pub fn straighten(
    painting: &Raster,
    spine: &Spine,
    s_offset: f64,
    columns: usize,
    rows: usize,
    sampler: Sampler,
) -> Raster {
    let mut source = Raster::new(painting.width, painting.height);
    source.pixels = edge_extend(painting, EXTEND_MIN_ALPHA);
    straighten_extended(&source, spine, s_offset, columns, rows, sampler)
}

/// [`straighten`] on a painting already converted by [`edge_extend`] (straight colour, extended),
/// so several branches can share the conversion.
pub fn straighten_extended(
    source: &Raster,
    spine: &Spine,
    s_offset: f64,
    columns: usize,
    rows: usize,
    sampler: Sampler,
) -> Raster {
    let mut strip = Raster::new(columns, rows);
    let spline = (sampler == Sampler::BSpline).then(|| BSplineImage::new(source));
    for i in 0..columns {
        let point = spine.at(s_offset + i as f64 + 0.5);
        for k in 0..rows {
            let n = k as f64 + 0.5 - rows as f64 / 2.0;
            let x = point.position[0] + n * point.normal[0];
            let y = point.position[1] + n * point.normal[1];
            let sample = match (sampler, &spline) {
                (_, Some(spline)) => spline.sample(x, y),
                (Sampler::Bicubic, None) => source.bicubic(x, y),
                _ => source.bilinear(x, y),
            };
            // Kernel overshoot: keep a valid colour and alpha.
            let alpha = sample[3].clamp(0.0, 1.0);
            strip.set(
                i,
                k,
                [0, 1, 2]
                    .map(|c| sample[c].clamp(0.0, 1.0) * alpha)
                    .into_iter()
                    .chain([alpha])
                    .collect::<Vec<_>>()
                    .try_into()
                    .unwrap_or([0.0; 4]),
            );
        }
    }
    strip
}

/// Straight (un-premultiplied) colour of a premultiplied texel; `None` where alpha is too small
/// for the colour to mean anything.
pub fn unpremultiply(texel: [f32; 4], min_alpha: f32) -> Option<[f32; 3]> {
    (texel[3] >= min_alpha).then(|| [texel[0] / texel[3], texel[1] / texel[3], texel[2] / texel[3]])
}

/// Fills the colour of (nearly) transparent texels from their nearest opaque-enough neighbours,
/// ring by ring (edge extension), so bilinear filtering of straight-alpha texels shows no dark
/// fringe. Returns straight RGBA with the original alpha.
pub fn edge_extend(premultiplied: &Raster, min_alpha: f32) -> Vec<[f32; 4]> {
    let (width, height) = (premultiplied.width, premultiplied.height);
    let mut colour: Vec<Option<[f32; 3]>> =
        premultiplied.pixels.iter().map(|&texel| unpremultiply(texel, min_alpha)).collect();
    // The 8 neighbours inside the image, always in the same order (so the sums are too).
    let neighbours = |index: usize| {
        let (x, y) = ((index % width) as i64, (index / width) as i64);
        NEIGHBOURS.into_iter().filter_map(move |(dx, dy)| {
            let (nx, ny) = (x + dx, y + dy);
            (nx >= 0 && ny >= 0 && nx < width as i64 && ny < height as i64).then(|| ny as usize * width + nx as usize)
        })
    };
    // Ring by ring: each ring is the uncoloured pixels next to a coloured one, all filled from
    // the colours before the ring. Only the frontier is visited, so this is linear in pixels.
    let mut queued: Vec<bool> = colour.iter().map(Option::is_some).collect();
    let mut frontier: Vec<usize> = (0..colour.len())
        .filter(|&index| colour[index].is_none() && neighbours(index).any(|next| colour[next].is_some()))
        .collect();
    for &index in &frontier {
        queued[index] = true;
    }
    while !frontier.is_empty() {
        // Every ring pixel has a coloured neighbour, so every fill is some colour.
        let fills: Vec<Option<[f32; 3]>> =
            frontier.iter().map(|&index| mean_colour(neighbours(index).filter_map(|next| colour[next]))).collect();
        for (&index, fill) in frontier.iter().zip(fills) {
            colour[index] = fill;
        }
        let mut next_ring = Vec::new();
        for &index in &frontier {
            for next in neighbours(index) {
                if !queued[next] {
                    queued[next] = true;
                    next_ring.push(next);
                }
            }
        }
        frontier = next_ring;
    }
    with_alpha(&colour, premultiplied)
}

/// Offsets of the 8 neighbours, in the order their colours are summed.
const NEIGHBOURS: [(i64, i64); 8] = [(-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (1, -1), (-1, 1), (1, 1)];

/// The mean of `colours` (summed in the order given); `None` for no colours.
fn mean_colour(colours: impl Iterator<Item = [f32; 3]>) -> Option<[f32; 3]> {
    let mut sum = [0.0f32; 3];
    let mut count = 0.0f32;
    for value in colours {
        for channel in 0..3 {
            sum[channel] += value[channel];
        }
        count += 1.0;
    }
    (count > 0.0).then(|| [sum[0] / count, sum[1] / count, sum[2] / count])
}

/// Straight colours (black where there is none) with the alpha of `premultiplied`.
fn with_alpha(colour: &[Option<[f32; 3]>], premultiplied: &Raster) -> Vec<[f32; 4]> {
    colour
        .iter()
        .zip(&premultiplied.pixels)
        .map(|(value, texel)| {
            let [r, g, b] = value.unwrap_or([0.0; 3]);
            [r, g, b, texel[3]]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trace::spline::SplineKind;

    #[test]
    fn straightening_a_horizontal_spine_copies_the_rows_under_it() {
        let mut painting = Raster::new(16, 8);
        for y in 0..8 {
            for x in 0..16 {
                let value = (x + 16 * y) as f32 / 128.0;
                painting.set(x, y, [value, value, value, 1.0]);
            }
        }
        // Spine along y = 4 (between rows 3 and 4), from x = 2 to x = 12.
        let spine = Spine::through(&[[2.0, 4.0], [12.0, 4.0]], SplineKind::Natural).expect("spine");
        let strip = straighten(&painting, &spine, 0.0, 10, 4, Sampler::Bicubic);
        for k in 0..4 {
            for i in 0..10 {
                assert_eq!(strip.get(i, k), painting.get(i + 2, k + 2), "texel ({i}, {k})");
            }
        }
    }

    /// [`edge_extend`] by brute force: every ring rescans the whole image.
    fn edge_extend_reference(premultiplied: &Raster, min_alpha: f32) -> Vec<[f32; 4]> {
        let (width, height) = (premultiplied.width, premultiplied.height);
        let mut colour: Vec<Option<[f32; 3]>> =
            premultiplied.pixels.iter().map(|&texel| unpremultiply(texel, min_alpha)).collect();
        let mut changed = true;
        while changed {
            changed = false;
            let previous = colour.clone();
            for y in 0..height {
                for x in 0..width {
                    if previous[y * width + x].is_some() {
                        continue;
                    }
                    let inside = NEIGHBOURS
                        .into_iter()
                        .map(|(dx, dy)| (x as i64 + dx, y as i64 + dy))
                        .filter(|&(nx, ny)| nx >= 0 && ny >= 0 && nx < width as i64 && ny < height as i64);
                    let fill = mean_colour(inside.filter_map(|(nx, ny)| previous[ny as usize * width + nx as usize]));
                    if fill.is_some() {
                        colour[y * width + x] = fill;
                        changed = true;
                    }
                }
            }
        }
        with_alpha(&colour, premultiplied)
    }

    #[test]
    fn edge_extension_matches_its_brute_force_reference_bit_for_bit() {
        // Scattered coloured texels of varied alpha (some below the threshold) in a larger image.
        let mut raster = Raster::new(37, 23);
        let mut state = 12345u64;
        for index in 0..raster.pixels.len() {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            if (state >> 60) == 0 {
                let alpha = ((state >> 40) & 0xff) as f32 / 255.0;
                let value = |shift: u32| ((state >> shift) & 0xff) as f32 / 255.0 * alpha;
                raster.pixels[index] = [value(8), value(16), value(24), alpha];
            }
        }
        assert!(raster.pixels.iter().any(|p| p[3] > 0.0));
        assert_eq!(edge_extend(&raster, 1.0 / 512.0), edge_extend_reference(&raster, 1.0 / 512.0));
        // Nothing coloured: nothing to extend from.
        let empty = Raster::new(5, 4);
        assert_eq!(edge_extend(&empty, 0.01), edge_extend_reference(&empty, 0.01));
    }

    #[test]
    fn edge_extension_fills_every_transparent_texel_from_its_neighbours() {
        let mut strip = Raster::new(4, 3);
        strip.set(1, 1, [0.4, 0.2, 0.1, 0.5]);
        let extended = edge_extend(&strip, 0.01);
        for texel in &extended {
            assert_eq!(&texel[..3], &[0.8, 0.4, 0.2]);
        }
        assert_eq!(extended[5][3], 0.5);
        assert_eq!(extended[0][3], 0.0);
    }
}
