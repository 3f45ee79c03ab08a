//! Branch thickness from coverage: the integral of alpha across the branch along the spine's
//! normal, width(s) = sum of alpha(s, n) dn. On antialiased paintings this is accurate to about
//! 0.1 px, where twice the distance-transform radius of the thresholded mask is biased by up to
//! 0.45 px (measured by `skeleton_peer` in tests/trace_auto.rs).

use super::raster::Raster;
use super::spline::{Spine, SpinePoint};

/// Step of the integral across the branch, pixels.
const STEP: f64 = 0.25;
/// Alpha below which the branch has ended on that side.
const GONE: f64 = 0.01;
/// Consecutive samples below [`GONE`] that end the walk (one pixel).
const GONE_RUN: usize = 4;

/// Width across the branch at one spine point, walking out from the spine on both sides until
/// alpha stays below `GONE` for a pixel or `max_half_width` is reached. A neighbouring branch
/// separated by a gap is not counted.
pub fn width_across(painting: &Raster, point: SpinePoint, max_half_width: f64) -> f64 {
    let sample = |n: f64| {
        painting.alpha_bilinear(point.position[0] + n * point.normal[0], point.position[1] + n * point.normal[1])
    };
    let mut total = sample(0.0) * STEP;
    for side in [-1.0, 1.0] {
        let mut run = 0;
        let mut n = STEP;
        while n <= max_half_width {
            let alpha = sample(side * n);
            total += alpha * STEP;
            run = if alpha < GONE { run + 1 } else { 0 };
            if run >= GONE_RUN {
                break;
            }
            n += STEP;
        }
    }
    total
}

/// The smallest [`width_across`] over cross-sections turned up to 12 degrees either way: the
/// perpendicular cross-section is the shortest, so a spine whose tangent is a few degrees off
/// (an automatic trace) still measures the true width rather than width / cos(error).
pub fn narrowest_width_across(painting: &Raster, point: SpinePoint, max_half_width: f64) -> f64 {
    let mut best = f64::INFINITY;
    for step in -4..=4 {
        let angle = f64::from(step) * 3f64.to_radians();
        let (sin, cos) = angle.sin_cos();
        let normal = [point.normal[0] * cos - point.normal[1] * sin, point.normal[0] * sin + point.normal[1] * cos];
        let turned = SpinePoint { normal, tangent: [normal[1], -normal[0]], ..point };
        best = best.min(width_across(painting, turned, max_half_width));
    }
    best
}

/// Thickness sampled every pixel of arc length: `values[j]` is the width at s = j (clamped into
/// [inset, length - inset], so the antialiased end faces do not count as thin).
#[derive(Debug, Clone, PartialEq)]
pub struct ThicknessProfile {
    pub values: Vec<f64>,
}

/// How far inside the ends the thickness is measured, pixels.
pub const END_INSET: f64 = 2.0;

impl ThicknessProfile {
    pub fn measure(painting: &Raster, spine: &Spine, max_half_width: f64) -> Self {
        let length = spine.length();
        let count = length.ceil() as usize + 1;
        let (low, high) =
            if length > 2.0 * END_INSET { (END_INSET, length - END_INSET) } else { (length / 2.0, length / 2.0) };
        let values = (0..count)
            .map(|j| narrowest_width_across(painting, spine.at((j as f64).clamp(low, high)), max_half_width))
            .collect();
        Self { values }
    }

    /// A profile from radius hints, linear between the trace's points.
    pub fn from_radii(spine: &Spine, radii: &[f64]) -> Self {
        let knots = spine.knot_arc_lengths();
        let count = spine.length().ceil() as usize + 1;
        let values = (0..count)
            .map(|j| {
                let s = j as f64;
                let index = knots.partition_point(|&knot| knot <= s).clamp(1, knots.len() - 1);
                let (a, b) = (knots[index - 1], knots[index]);
                let t = if b > a { ((s - a) / (b - a)).clamp(0.0, 1.0) } else { 0.0 };
                2.0 * (radii[index - 1] + (radii[index] - radii[index - 1]) * t)
            })
            .collect();
        Self { values }
    }

    /// Width at arc length `s`, linear between samples.
    pub fn at(&self, s: f64) -> f64 {
        let last = self.values.len() - 1;
        let position = s.clamp(0.0, last as f64);
        let index = (position.floor() as usize).min(last.saturating_sub(1));
        if last == 0 {
            return self.values[0];
        }
        let t = position - index as f64;
        self.values[index] * (1.0 - t) + self.values[index + 1] * t
    }

    pub fn max(&self) -> f64 {
        self.values.iter().copied().fold(0.0, f64::max)
    }

    /// Replaces the samples over [a, b] (arc lengths) by a straight line between the samples just
    /// outside, where another branch crosses the normals and inflates the measure.
    pub fn bridge(&mut self, a: f64, b: f64) {
        let last = self.values.len() - 1;
        let first = (a.floor().max(0.0) as usize).min(last);
        let end = (b.ceil().max(0.0) as usize).min(last);
        if end <= first {
            return;
        }
        let (left, right) = match (first.checked_sub(1), (end < last).then_some(end + 1)) {
            (Some(l), Some(r)) => (self.values[l], self.values[r]),
            (Some(l), None) => (self.values[l], self.values[l]),
            (None, Some(r)) => (self.values[r], self.values[r]),
            (None, None) => return,
        };
        let (start, stop) = (first as f64 - 1.0, end as f64 + 1.0);
        for j in first..=end {
            let t = (j as f64 - start) / (stop - start);
            self.values[j] = left + (right - left) * t;
        }
    }

    /// Holds the samples before `s` at the value at `s` (a child's base inside its parent).
    pub fn hold_before(&mut self, s: f64) {
        let index = (s.ceil().max(0.0) as usize).min(self.values.len() - 1);
        let value = self.values[index];
        for sample in &mut self.values[..index] {
            *sample = value;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trace::spline::SplineKind;
    use crate::trace::synthetic::{KnownCurve, PaintedBranch, StripTexture, paint};

    #[test]
    fn the_coverage_integral_measures_an_oblique_antialiased_strip_within_a_tenth_of_a_pixel() {
        let angle = 0.37f64;
        let branch = PaintedBranch {
            curve: KnownCurve::line([10.0, 10.0], angle, 80.0),
            width_base: 9.3,
            width_tip: 9.3,
            texture: StripTexture::soft(3),
        };
        let painting = paint(&[branch], 100, 60, 8);
        let spine = Spine::through(
            &[[10.0, 10.0], [10.0 + 80.0 * angle.cos(), 10.0 + 80.0 * angle.sin()]],
            SplineKind::Natural,
        )
        .expect("spine");
        let profile = ThicknessProfile::measure(&painting, &spine, 12.0);
        for s in 5..75 {
            assert!((profile.values[s] - 9.3).abs() < 0.1, "s = {s}: {}", profile.values[s]);
        }
    }
}
