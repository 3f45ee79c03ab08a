//! Re-extending a free end of a branch to the silhouette by following the ridge of alpha: the
//! thinned skeleton stops about one radius short of a square end.

use super::skeleton::Graph;
use super::smooth::path_length;
use crate::trace::raster::Raster;
use crate::trace::spline::{SpinePoint, Vec2, distance, norm, normalize, sub, wrap_angle};
use crate::trace::thickness::width_across;

impl Graph {
    /// Re-extends the free end of `path` (its last point) to the silhouette. Thinning leaves the
    /// last radius or so unreliable (it retracts, forks into the corners of a square end, or
    /// bends into one), so that stretch is cut off, and the path is continued along the circle
    /// that fits its next stretch until the alpha integral across it falls to half its width
    /// (the end face) or the image ends.
    pub(super) fn extend_free_end(&self, path: Vec<Vec2>, painting: &Raster) -> Vec<Vec2> {
        let total = path_length(&path);
        if path.len() < 3 || total < 3.0 {
            return path;
        }
        // Cut back one and a half radii (never more than a quarter of the path).
        let mut walked = 0.0;
        let mut radius: f64 = 0.5;
        let mut keep = path.len() - 1;
        while keep > 1 {
            radius = radius.max(self.radius_at(path[keep]));
            if walked >= (1.5 * radius).min(total / 4.0) {
                break;
            }
            walked += distance(path[keep], path[keep - 1]);
            keep -= 1;
        }
        let mut kept: Vec<Vec2> = path[..=keep].to_vec();
        // Circle through three points spread over the next stretch.
        // Long enough to average out the staircase of a thin skeleton.
        let window = (4.0 * radius).max(16.0).min(path_length(&kept) / 2.0).max(1.0);
        let end = kept[kept.len() - 1];
        let back = point_back(&kept, window);
        let middle = point_back(&kept, window / 2.0);
        let (a, b) = (sub(middle, back), sub(end, middle));
        let (la, lb, lc) = (norm(a), norm(b), distance(end, back));
        let curvature =
            if la > 0.0 && lb > 0.0 && lc > 0.0 { 2.0 * (a[0] * b[1] - a[1] * b[0]) / (la * lb * lc) } else { 0.0 };
        let chord = normalize(b);
        let mut heading = chord[1].atan2(chord[0]) + curvature * lb / 2.0;
        let cross_width = |p: Vec2, heading: f64| {
            let tangent = [heading.cos(), heading.sin()];
            width_across(
                painting,
                SpinePoint { position: p, tangent, normal: [-tangent[1], tangent[0]], curvature: 0.0 },
                4.0 * radius + 8.0,
            )
        };
        let reference = cross_width(end, heading);
        let (width, height) = (painting.width as f64, painting.height as f64);
        let inside_image = |p: Vec2| p[0] >= 0.0 && p[1] >= 0.0 && p[0] <= width && p[1] <= height;
        // Follow the ridge one pixel at a time: predict along the circle, re-centre across the
        // branch on the alpha centroid, and stop at the end face (cross width below half).
        let mut point = end;
        let limit = (4.0 * radius + 24.0) as usize;
        for _ in 0..limit {
            let predicted_heading = heading + curvature;
            let predicted = [point[0] + predicted_heading.cos(), point[1] + predicted_heading.sin()];
            if !inside_image(predicted) {
                break;
            }
            if cross_width(predicted, predicted_heading) < 0.5 * reference {
                // The face lies within this pixel: bisect along the step.
                let (mut a, mut b) = (0.0, 1.0);
                for _ in 0..16 {
                    let t = (a + b) / 2.0;
                    let probe = [point[0] + t * predicted_heading.cos(), point[1] + t * predicted_heading.sin()];
                    if cross_width(probe, predicted_heading) >= 0.5 * reference {
                        a = t;
                    } else {
                        b = t;
                    }
                }
                let t = (a + b) / 2.0;
                point = [point[0] + t * predicted_heading.cos(), point[1] + t * predicted_heading.sin()];
                break;
            }
            // Small corrections only: near the end face the centroid must not pull the path round
            // the corner.
            let offset = centre_across(painting, predicted, predicted_heading, 4.0 * radius + 8.0).clamp(-0.3, 0.3);
            let normal = [-predicted_heading.sin(), predicted_heading.cos()];
            let centred = [predicted[0] + offset * normal[0], predicted[1] + offset * normal[1]];
            let step = sub(centred, point);
            if norm(step) < 1e-6 {
                break;
            }
            let turned = wrap_angle(step[1].atan2(step[0]) - predicted_heading).clamp(-0.05, 0.05);
            heading = predicted_heading + turned;
            point = centred;
            kept.push(point);
        }
        if distance(point, kept[kept.len() - 1]) > 1e-6 {
            kept.push(point);
        }
        kept
    }
}

/// Offset along the normal (tangent at `heading` turned by +90 degrees) of the alpha centroid of
/// the branch's cross-section through `point`: the contiguous covered run around it.
fn centre_across(painting: &Raster, point: Vec2, heading: f64, max_half_width: f64) -> f64 {
    let normal = [-heading.sin(), heading.cos()];
    let sample = |n: f64| painting.alpha_bilinear(point[0] + n * normal[0], point[1] + n * normal[1]);
    let step = 0.25;
    let mut mass = sample(0.0);
    let mut moment = 0.0;
    for side in [-1.0, 1.0] {
        let mut run = 0;
        let mut n = step;
        while n <= max_half_width {
            let alpha = sample(side * n);
            mass += alpha;
            moment += alpha * side * n;
            run = if alpha < 0.01 { run + 1 } else { 0 };
            if run >= 4 {
                break;
            }
            n += step;
        }
    }
    if mass > 0.0 { moment / mass } else { 0.0 }
}

/// The point `window` px of arc length before the end of a path (or its start).
fn point_back(points: &[Vec2], window: f64) -> Vec2 {
    let mut walked = 0.0;
    for pair in points.windows(2).rev() {
        let length = distance(pair[0], pair[1]);
        if walked + length >= window {
            let t = (window - walked) / length;
            return [pair[1][0] + t * (pair[0][0] - pair[1][0]), pair[1][1] + t * (pair[0][1] - pair[1][1])];
        }
        walked += length;
    }
    points[0]
}
