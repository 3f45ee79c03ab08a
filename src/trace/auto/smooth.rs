//! Pixel paths as polylines: their length and end directions, Gaussian smoothing by arc length
//! (sigma 2 px by default, ends reflected), and resampling into evenly spaced control points.

use crate::trace::spline::{Vec2, distance, normalize, sub};

pub(super) fn path_length(path: &[Vec2]) -> f64 {
    path.windows(2).map(|pair| distance(pair[0], pair[1])).sum()
}

/// Drops repeated points.
pub(super) fn dedup(path: &mut Vec<Vec2>) {
    path.dedup_by(|b, a| distance(*a, *b) < 1e-9);
}

/// Unit direction of the last `window` px of a path, pointing forwards.
pub(super) fn direction_back(points: &[Vec2], window: f64) -> Vec2 {
    let end = points[points.len() - 1];
    let mut walked = 0.0;
    let mut start = end;
    for pair in points.windows(2).rev() {
        walked += distance(pair[0], pair[1]);
        start = pair[0];
        if walked >= window {
            break;
        }
    }
    normalize(sub(end, start))
}

/// Unit direction of the first `window` px of a path.
pub(super) fn direction_forward(points: &[Vec2], window: f64) -> Vec2 {
    let start = points[0];
    let mut walked = 0.0;
    let mut end = start;
    for pair in points.windows(2) {
        walked += distance(pair[0], pair[1]);
        end = pair[1];
        if walked >= window {
            break;
        }
    }
    normalize(sub(end, start))
}

/// Gaussian smoothing by arc length; beyond the ends the path is point-reflected, which keeps
/// straight ends straight and the end points in place.
pub(super) fn smooth(points: &[Vec2], sigma: f64) -> Vec<Vec2> {
    if sigma <= 0.0 || points.len() < 3 {
        return points.to_vec();
    }
    let n = points.len();
    let mut arc = vec![0.0; n];
    for i in 1..n {
        arc[i] = arc[i - 1] + distance(points[i - 1], points[i]);
    }
    let total = arc[n - 1];
    let reach = 3.0 * sigma;
    // Extended samples: reflections of the first and last `reach` px.
    let mut samples: Vec<(f64, Vec2)> = Vec::new();
    for i in (1..n).rev() {
        if arc[i] > reach {
            continue;
        }
        samples.push((-arc[i], [2.0 * points[0][0] - points[i][0], 2.0 * points[0][1] - points[i][1]]));
    }
    samples.extend(arc.iter().copied().zip(points.iter().copied()));
    for i in (0..n - 1).rev() {
        if total - arc[i] > reach {
            break;
        }
        samples.push((
            2.0 * total - arc[i],
            [2.0 * points[n - 1][0] - points[i][0], 2.0 * points[n - 1][1] - points[i][1]],
        ));
    }
    samples.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut out = Vec::with_capacity(n);
    let mut low = 0;
    for i in 0..n {
        while samples[low].0 < arc[i] - reach {
            low += 1;
        }
        let mut sum = [0.0, 0.0];
        let mut weights = 0.0;
        let mut j = low;
        while j < samples.len() && samples[j].0 <= arc[i] + reach {
            let d = samples[j].0 - arc[i];
            let w = (-(d * d) / (2.0 * sigma * sigma)).exp();
            sum[0] += w * samples[j].1[0];
            sum[1] += w * samples[j].1[1];
            weights += w;
            j += 1;
        }
        out.push([sum[0] / weights, sum[1] / weights]);
    }
    out
}

/// Points every about `spacing` px along a polyline, both ends included.
pub(super) fn resample(points: &[Vec2], spacing: f64) -> Vec<Vec2> {
    let total = path_length(points);
    let count = ((total / spacing).round() as usize).max(1);
    let step = total / count as f64;
    let mut out = vec![points[0]];
    let mut walked = 0.0;
    let mut target = step;
    for pair in points.windows(2) {
        let length = distance(pair[0], pair[1]);
        while length > 0.0 && walked + length >= target - 1e-9 && out.len() < count {
            let t = (target - walked) / length;
            out.push([pair[0][0] + t * (pair[1][0] - pair[0][0]), pair[0][1] + t * (pair[1][1] - pair[0][1])]);
            target += step;
        }
        walked += length;
    }
    out.push(points[points.len() - 1]);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn smoothing_keeps_a_straight_line_and_its_ends() {
        let line: Vec<Vec2> = (0..20).map(|i| [i as f64 + 0.5, 3.5]).collect();
        let smoothed = smooth(&line, 2.0);
        for (a, b) in line.iter().zip(&smoothed) {
            assert!(distance(*a, *b) < 1e-9);
        }
    }

    #[test]
    fn resampling_keeps_both_ends_and_even_spacing() {
        let line: Vec<Vec2> = (0..=20).map(|i| [i as f64, 0.0]).collect();
        let points = resample(&line, 4.0);
        assert_eq!(points.len(), 6);
        for (i, p) in points.iter().enumerate() {
            assert!((p[0] - 4.0 * i as f64).abs() < 1e-9, "{points:?}");
        }
    }
}
