//! Resampling a field to a smaller grid (Green 2007: compute at source resolution, store small),
//! the mip chain built the same way, and the fidelity measure of a small field.
//!
//! A small field is sampled, bilinearly, from the source-resolution field at the centres of its
//! own texels, and its distances are rescaled to its own pixels: each texel holds the signed
//! distance from its centre to the source's edge. This is what "a correct distance field for its
//! own resolution" means for every mip level too, unlike a box-filtered average of bytes.

use rayon::prelude::*;

use super::Field;
use crate::mask::Mask;

/// Samples `source` at the texel centres of a `width x height` grid covering the same image and
/// multiplies every distance by `distance_scale`.
pub fn resample(source: &Field, width: usize, height: usize, distance_scale: f32) -> Field {
    let step_x = source.width as f64 / width as f64;
    let step_y = source.height as f64 / height as f64;
    let mut values = vec![0.0f32; width * height];
    values.par_chunks_mut(width).enumerate().for_each(|(j, row)| {
        let v = (j as f64 + 0.5) * step_y - 0.5;
        for (i, out) in row.iter_mut().enumerate() {
            let u = (i as f64 + 0.5) * step_x - 0.5;
            *out = sample_bilinear(source, u, v) * distance_scale;
        }
    });
    Field { width, height, values }
}

/// Bilinear sample at continuous index coordinates (`u = 0` is the centre of column 0), clamped
/// to the edge texels.
pub fn sample_bilinear(field: &Field, u: f64, v: f64) -> f32 {
    let clamp = |t: f64, size: usize| t.clamp(0.0, (size - 1) as f64);
    let (u, v) = (clamp(u, field.width), clamp(v, field.height));
    let (x0, y0) = (u.floor() as usize, v.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(field.width - 1), (y0 + 1).min(field.height - 1));
    let (fx, fy) = ((u - x0 as f64) as f32, (v - y0 as f64) as f32);
    let top = field.at(x0, y0) + (field.at(x1, y0) - field.at(x0, y0)) * fx;
    let bottom = field.at(x0, y1) + (field.at(x1, y1) - field.at(x0, y1)) * fx;
    top + (bottom - top) * fy
}

/// The factor from source pixels to the pixels of a `width x height` output: the geometric mean
/// of the two axes (the settings keep them within 2 % of each other).
pub fn distance_scale(source_width: usize, source_height: usize, width: usize, height: usize) -> f32 {
    ((width as f64 / source_width as f64) * (height as f64 / source_height as f64)).sqrt() as f32
}

/// Levels 1.. of the mip chain below a `width x height` level 0, `levels` in all (level 0 is not
/// returned). Level i is sampled from `source` at its own texel centres, in its own pixels: level-0
/// pixels divided by 2^i, as the sidecar's `level_spread` assumes.
pub fn mip_levels(source: &Field, width: usize, height: usize, levels: usize) -> Vec<Field> {
    let level0_scale = distance_scale(source.width, source.height, width, height);
    (1..levels)
        .map(|level| {
            let (level_width, level_height) = ((width >> level).max(1), (height >> level).max(1));
            resample(source, level_width, level_height, level0_scale / (1u64 << level) as f32)
        })
        .collect()
}

/// How well a small field reproduces its source mask when magnified back (docs/techniques.md §1.2): every
/// source pixel centre sampled bilinearly from the small field, inside where the value is > 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct Fidelity {
    /// Source pixels whose magnified class differs from the mask.
    pub differing_pixels: u64,
    pub total_pixels: u64,
}

impl Fidelity {
    pub fn differing_fraction(&self) -> f64 {
        self.differing_pixels as f64 / self.total_pixels.max(1) as f64
    }
}

/// Magnifies `small` to the size of `mask`, thresholds it at 0, and counts differing pixels.
pub fn magnification_fidelity(mask: &Mask, small: &Field) -> Fidelity {
    let step_x = small.width as f64 / mask.width as f64;
    let step_y = small.height as f64 / mask.height as f64;
    let differing_pixels = mask
        .inside
        .par_chunks(mask.width)
        .enumerate()
        .map(|(y, row)| {
            let v = (y as f64 + 0.5) * step_y - 0.5;
            row.iter()
                .enumerate()
                .filter(|&(x, &inside)| {
                    let u = (x as f64 + 0.5) * step_x - 0.5;
                    (sample_bilinear(small, u, v) > 0.0) != inside
                })
                .count() as u64
        })
        .sum();
    Fidelity { differing_pixels, total_pixels: (mask.width * mask.height) as u64 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resampling_a_linear_ramp_keeps_it_linear_in_output_pixels() {
        // d(x) = x + 0.5 - 8 in source pixels: an edge at x = 8 (a vertical line).
        let source = Field { width: 32, height: 4, values: (0..128).map(|i| (i % 32) as f32 + 0.5 - 8.0).collect() };
        let small = resample(&source, 8, 1, distance_scale(32, 4, 8, 1));
        for (i, &value) in small.values.iter().enumerate() {
            // Output centre i + 0.5 is at source 4 (i + 0.5); the edge at source 8 is output 2.
            let expected = i as f32 + 0.5 - 2.0;
            assert!((value - expected).abs() < 1e-5, "{i}: {value} vs {expected}");
        }
    }

    #[test]
    fn mip_levels_halve_and_measure_in_their_own_pixels() {
        let source = Field { width: 16, height: 16, values: (0..256).map(|i| (i % 16) as f32 + 0.5 - 8.0).collect() };
        let levels = mip_levels(&source, 16, 16, 5);
        assert_eq!(
            levels.iter().map(|level| (level.width, level.height)).collect::<Vec<_>>(),
            [(8, 8), (4, 4), (2, 2), (1, 1)]
        );
        // Level 2: texel centre i + 0.5 is at source 4 (i + 0.5); the edge at 8 is at 2.
        for (i, &value) in levels[1].values[..4].iter().enumerate() {
            assert!((value - (i as f32 + 0.5 - 2.0)).abs() < 1e-5);
        }
    }
}
