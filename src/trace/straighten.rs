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
    source.pixels = edge_extend(painting, 1.0 / 512.0);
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
    let mut frontier_changed = true;
    while frontier_changed && colour.iter().any(Option::is_none) {
        frontier_changed = false;
        let previous = colour.clone();
        for y in 0..height {
            for x in 0..width {
                if previous[y * width + x].is_some() {
                    continue;
                }
                let mut sum = [0.0f32; 3];
                let mut count = 0.0f32;
                for (dx, dy) in [(-1i64, 0i64), (1, 0), (0, -1), (0, 1), (-1, -1), (1, -1), (-1, 1), (1, 1)] {
                    let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                    if nx < 0 || ny < 0 || nx >= width as i64 || ny >= height as i64 {
                        continue;
                    }
                    if let Some(value) = previous[ny as usize * width + nx as usize] {
                        for channel in 0..3 {
                            sum[channel] += value[channel];
                        }
                        count += 1.0;
                    }
                }
                if count > 0.0 {
                    colour[y * width + x] = Some([sum[0] / count, sum[1] / count, sum[2] / count]);
                    frontier_changed = true;
                }
            }
        }
    }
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
