//! The rest-pose re-skin: the straightened strip mapped back through the segment chain, to check
//! that a segment list reproduces the painting it was traced from.
//!
//! Each branch becomes a quad strip: every segment is drawn as the circular arc through its
//! joints with its rest curvature, subdivided, with two vertices at +-h/2 along the normal
//! (h = the height of the branch's strip rectangle, mitred at joints), u from the segment's
//! `u_range`, v across the rectangle. Inside a quad the texel coordinate comes from the exact
//! inverse of the bilinear map (no diagonal seam), and the strip is sampled bilinearly with
//! texel centres at +0.5, as a GPU would. Branches are composited in order, parents first.

use sprig_runtime::format::plant::{Branch, SegmentList};

use super::raster::{Raster, psnr};
use super::spline::{Vec2, add, scale, sub};

/// A straight-alpha RGBA8 strip texture, as written.
#[derive(Debug, Clone, Copy)]
pub struct StripTexels<'a> {
    pub width: usize,
    pub height: usize,
    pub rgba: &'a [u8],
    pub premultiplied: bool,
}

impl StripTexels<'_> {
    /// Bilinear sample at texel coordinates (u, v), centres at +0.5; premultiplied result.
    fn sample(&self, u: f64, v: f64) -> [f32; 4] {
        // A GPU filters the stored values; for straight alpha that means filtering colour and
        // alpha separately, then premultiplying.
        let (fx, fy) = (u - 0.5, v - 0.5);
        let (ix, iy) = (fx.floor(), fy.floor());
        let (tx, ty) = ((fx - ix) as f32, (fy - iy) as f32);
        let (ix, iy) = (ix as i64, iy as i64);
        let stored = |x: i64, y: i64| {
            let x = x.clamp(0, self.width as i64 - 1) as usize;
            let y = y.clamp(0, self.height as i64 - 1) as usize;
            let offset = 4 * (y * self.width + x);
            [0, 1, 2, 3].map(|c| f32::from(self.rgba[offset + c]) / 255.0)
        };
        let (a, b, c, d) = (stored(ix, iy), stored(ix + 1, iy), stored(ix, iy + 1), stored(ix + 1, iy + 1));
        let mut out = [0.0; 4];
        for channel in 0..4 {
            let top = a[channel] + (b[channel] - a[channel]) * tx;
            let bottom = c[channel] + (d[channel] - c[channel]) * tx;
            out[channel] = top + (bottom - top) * ty;
        }
        if self.premultiplied { out } else { [out[0] * out[3], out[1] * out[3], out[2] * out[3], out[3]] }
    }
}

/// Renders every branch of `segments` in rest pose into a raster of the painting's size.
pub fn rest_pose(segments: &SegmentList, strip: StripTexels) -> Raster {
    let [width, height] = segments.image_size;
    let mut canvas = Raster::new(width as usize, height as usize);
    for branch in &segments.branches {
        draw_branch(&mut canvas, branch, strip);
    }
    canvas
}

/// Vertices along a branch: (position, half-extent vector to the +n side, u). Each segment is
/// drawn as the circular arc through its two joints that turns by its rest curvature times its
/// arc length (the "intermediate polygons" of docs/techniques.md §3.2), subdivided every 2 px or so; at a
/// joint the two segments' normals are averaged (mitred) so neighbouring quads share an edge.
fn vertices(branch: &Branch) -> Vec<(Vec2, Vec2, f64)> {
    let half = f64::from(branch.strip_rect[3]) / 2.0;
    let mut out: Vec<(Vec2, Vec2, f64)> = Vec::new();
    let mut previous_end_tangent: Option<f64> = None;
    for segment in &branch.segments {
        let start = [f64::from(segment.start[0]), f64::from(segment.start[1])];
        let chord = f64::from(segment.length);
        let arc = f64::from(segment.s_range[1] - segment.s_range[0]);
        let turning = f64::from(segment.rest_curvature) * arc;
        let start_tangent = f64::from(segment.angle) - turning / 2.0;
        let pieces = ((arc / 2.0).ceil() as usize).max(1);
        let [u0, u1] = segment.u_range.map(f64::from);
        for piece in 0..=pieces {
            let t = piece as f64 / pieces as f64;
            if piece == 0 && !out.is_empty() {
                // Shared joint: mitre between the previous segment's end and this one's start.
                let Some(last) = out.last_mut() else { continue };
                let before = previous_end_tangent.unwrap_or(start_tangent);
                let bisector = angle_mean(before, start_tangent);
                let miter = 1.0 / ((bisector - start_tangent).cos()).max(0.25);
                last.1 = scale([-bisector.sin(), bisector.cos()], half * miter);
                continue;
            }
            let tangent = start_tangent + turning * t;
            // Position on the arc (or the chord when straight), scaled to end exactly at the joint.
            let position = if turning.abs() < 1e-6 {
                add(start, scale([f64::from(segment.angle).cos(), f64::from(segment.angle).sin()], chord * t))
            } else {
                let radius = chord / (2.0 * (turning / 2.0).sin());
                let offset =
                    [radius * (tangent.sin() - start_tangent.sin()), -radius * (tangent.cos() - start_tangent.cos())];
                add(start, offset)
            };
            out.push((position, scale([-tangent.sin(), tangent.cos()], half), u0 + (u1 - u0) * t));
        }
        previous_end_tangent = Some(start_tangent + turning);
    }
    out
}

fn angle_mean(a: f64, b: f64) -> f64 {
    let (x, y) = (a.cos() + b.cos(), a.sin() + b.sin());
    if x.hypot(y) < 1e-9 { b } else { y.atan2(x) }
}

fn draw_branch(canvas: &mut Raster, branch: &Branch, strip: StripTexels) {
    let [_, rect_y, _, rect_height] = branch.strip_rect.map(f64::from);
    let vertices = vertices(branch);
    for pair in vertices.windows(2) {
        let ((p0, n0, u0), (p1, n1, u1)) = (pair[0], pair[1]);
        // Corners in bilinear order: a = (0, 0), b = (1, 0), c = (1, 1), d = (0, 1) in (along, across).
        let (a, b, c, d) = (sub(p0, n0), sub(p1, n1), add(p1, n1), add(p0, n0));
        let xs = [a[0], b[0], c[0], d[0]];
        let ys = [a[1], b[1], c[1], d[1]];
        let min_x = xs.iter().copied().fold(f64::INFINITY, f64::min).floor().max(0.0) as usize;
        let max_x = (xs.iter().copied().fold(f64::NEG_INFINITY, f64::max).ceil() as i64).min(canvas.width as i64 - 1);
        let min_y = ys.iter().copied().fold(f64::INFINITY, f64::min).floor().max(0.0) as usize;
        let max_y = (ys.iter().copied().fold(f64::NEG_INFINITY, f64::max).ceil() as i64).min(canvas.height as i64 - 1);
        if max_x < 0 || max_y < 0 {
            continue;
        }
        for y in min_y..=max_y as usize {
            for x in min_x..=max_x as usize {
                let point = [x as f64 + 0.5, y as f64 + 0.5];
                let Some((along, across)) = inverse_bilinear(point, a, b, c, d) else { continue };
                let sample = strip.sample(u0 + along * (u1 - u0), rect_y + across * rect_height);
                let under = canvas.get(x, y);
                let keep = 1.0 - sample[3];
                canvas.set(x, y, [0, 1, 2, 3].map(|channel| sample[channel] + under[channel] * keep));
            }
        }
    }
}

/// (s, t) in [0, 1]^2 with p = lerp(lerp(a, b, s), lerp(d, c, s), t), if p is inside the quad.
fn inverse_bilinear(p: Vec2, a: Vec2, b: Vec2, c: Vec2, d: Vec2) -> Option<(f64, f64)> {
    let cross = |u: Vec2, v: Vec2| u[0] * v[1] - u[1] * v[0];
    let e = sub(b, a);
    let f = sub(d, a);
    let g = add(sub(a, b), sub(c, d));
    let h = sub(p, a);
    let k2 = cross(g, f);
    let k1 = cross(e, f) + cross(h, g);
    let k0 = cross(h, e);
    let t = if k2.abs() < 1e-10 {
        if k1.abs() < 1e-12 {
            return None;
        }
        -k0 / k1
    } else {
        let discriminant = k1 * k1 - 4.0 * k0 * k2;
        if discriminant < 0.0 {
            return None;
        }
        let root = discriminant.sqrt();
        let t1 = (-k1 - root) / (2.0 * k2);
        let t2 = (-k1 + root) / (2.0 * k2);
        if (0.0..=1.0).contains(&t1) { t1 } else { t2 }
    };
    if !(0.0..=1.0).contains(&t) {
        return None;
    }
    let denominator_x = e[0] + g[0] * t;
    let denominator_y = e[1] + g[1] * t;
    let s = if denominator_x.abs() > denominator_y.abs() {
        (h[0] - f[0] * t) / denominator_x
    } else {
        (h[1] - f[1] * t) / denominator_y
    };
    (0.0..=1.0).contains(&s).then_some((s, t))
}

/// PSNR (dB) of the re-skin against the painting, premultiplied RGBA, over the pixels where
/// either has alpha; also returns the per-pixel absolute error (max over channels) for a heat map.
pub fn compare(painting: &Raster, reskin: &Raster) -> (f64, Vec<f32>) {
    let mut sum = 0.0f64;
    let mut count = 0usize;
    let mut errors = vec![0.0f32; painting.pixels.len()];
    for (index, (original, skinned)) in painting.pixels.iter().zip(&reskin.pixels).enumerate() {
        if original[3] <= 0.0 && skinned[3] <= 0.0 {
            continue;
        }
        let mut worst = 0.0f32;
        for channel in 0..4 {
            let difference = original[channel] - skinned[channel];
            sum += f64::from(difference * difference);
            worst = worst.max(difference.abs());
        }
        errors[index] = worst;
        count += 4;
    }
    (if count == 0 { f64::INFINITY } else { psnr(sum / count as f64) }, errors)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_bilinear_inverts_the_bilinear_map() {
        let (a, b, c, d) = ([0.0, 0.0], [10.0, 1.0], [11.0, 8.0], [-1.0, 6.0]);
        for (s, t) in [(0.25, 0.5), (0.9, 0.1), (0.5, 0.99)] {
            let top = [a[0] + (b[0] - a[0]) * s, a[1] + (b[1] - a[1]) * s];
            let bottom = [d[0] + (c[0] - d[0]) * s, d[1] + (c[1] - d[1]) * s];
            let p = [top[0] + (bottom[0] - top[0]) * t, top[1] + (bottom[1] - top[1]) * t];
            let (s2, t2) = inverse_bilinear(p, a, b, c, d).expect("inside");
            assert!((s - s2).abs() < 1e-9 && (t - t2).abs() < 1e-9, "{s} {t} -> {s2} {t2}");
        }
        assert!(inverse_bilinear([20.0, 20.0], a, b, c, d).is_none());
    }
}
