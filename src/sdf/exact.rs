//! Exact Euclidean signed distance transform: Felzenszwalb and Huttenlocher, "Distance Transforms of
//! Sampled Functions", Theory of Computing 8(19), 2012 — the lower envelope of parabolas, once along
//! columns and once along rows, on squared distances.

use super::{Field, empty_mask_value};
use crate::mask::Mask;

/// Squared distance meaning "no feature pixel in reach".
const FAR: f64 = f64::INFINITY;

/// The signed field of `mask` in the crate's convention.
pub fn signed_field(mask: &Mask) -> Field {
    let (width, height) = (mask.width, mask.height);
    if mask.inside_count() == 0 {
        return Field { width, height, values: vec![empty_mask_value(width, height); width * height] };
    }
    // Inside pixels measure to outside pixels, with a frame of outside pixels beyond the border.
    let to_outside = squared_edt(width, height, |x, y| !mask.at(x, y), true);
    let to_inside = squared_edt(width, height, |x, y| mask.at(x, y), false);
    let values = (0..width * height)
        .map(|i| if mask.inside[i] { to_outside[i].sqrt() as f32 - 0.5 } else { -(to_inside[i].sqrt() as f32 - 0.5) })
        .collect();
    Field { width, height, values }
}

/// Squared distance from every pixel centre to the nearest feature pixel centre. With `frame`, the
/// pixels just beyond the border (x = -1, x = width, y = -1, y = height) are features too.
fn squared_edt(width: usize, height: usize, is_feature: impl Fn(usize, usize) -> bool, frame: bool) -> Vec<f64> {
    let mut grid = vec![FAR; width * height];
    let mut column = vec![0.0; height + 2];
    let mut scratch = Scratch::new(width.max(height) + 2);
    for x in 0..width {
        let mut samples = 0;
        if frame {
            column[samples] = 0.0;
            samples += 1;
        }
        for y in 0..height {
            column[samples] = if is_feature(x, y) { 0.0 } else { FAR };
            samples += 1;
        }
        if frame {
            column[samples] = 0.0;
            samples += 1;
        }
        let result = scratch.envelope(&column[..samples]);
        let offset = usize::from(frame);
        for y in 0..height {
            grid[y * width + x] = result[y + offset];
        }
    }
    let mut row = vec![0.0; width + 2];
    for y in 0..height {
        let mut samples = 0;
        if frame {
            row[samples] = 0.0;
            samples += 1;
        }
        row[samples..samples + width].copy_from_slice(&grid[y * width..(y + 1) * width]);
        samples += width;
        if frame {
            row[samples] = 0.0;
            samples += 1;
        }
        let result = scratch.envelope(&row[..samples]);
        let offset = usize::from(frame);
        grid[y * width..(y + 1) * width].copy_from_slice(&result[offset..offset + width]);
    }
    grid
}

/// Buffers of the 1-D lower-envelope pass, reused across rows and columns.
struct Scratch {
    vertices: Vec<usize>,
    boundaries: Vec<f64>,
    output: Vec<f64>,
}

impl Scratch {
    fn new(capacity: usize) -> Self {
        Self { vertices: vec![0; capacity], boundaries: vec![0.0; capacity + 1], output: vec![0.0; capacity] }
    }

    /// D(p) = min_q (p - q)^2 + f(q) for every p, in O(n).
    fn envelope(&mut self, f: &[f64]) -> &[f64] {
        let n = f.len();
        let output = &mut self.output[..n];
        let Some(first) = f.iter().position(|value| value.is_finite()) else {
            output.fill(FAR);
            return output;
        };
        let (vertices, boundaries) = (&mut self.vertices, &mut self.boundaries);
        let mut k = 0;
        vertices[0] = first;
        boundaries[0] = f64::NEG_INFINITY;
        boundaries[1] = f64::INFINITY;
        for q in first + 1..n {
            if !f[q].is_finite() {
                continue;
            }
            let intersection = |v: usize| ((f[q] + (q * q) as f64) - (f[v] + (v * v) as f64)) / (2.0 * (q - v) as f64);
            let mut s = intersection(vertices[k]);
            // boundaries[0] is -inf, so this stops at k = 0 at the latest.
            while s <= boundaries[k] {
                k -= 1;
                s = intersection(vertices[k]);
            }
            k += 1;
            vertices[k] = q;
            boundaries[k] = s;
            boundaries[k + 1] = f64::INFINITY;
        }
        let mut k = 0;
        for (p, out) in output.iter_mut().enumerate() {
            while boundaries[k + 1] < p as f64 {
                k += 1;
            }
            let v = vertices[k];
            let delta = p as f64 - v as f64;
            *out = delta * delta + f[v];
        }
        output
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Brute force over every pixel pair, with the outside frame, in the crate's convention.
    fn signed_field_reference(mask: &Mask) -> Vec<f32> {
        let (w, h) = (mask.width as i64, mask.height as i64);
        let mut values = Vec::new();
        for y in 0..h {
            for x in 0..w {
                let inside = mask.at(x as usize, y as usize);
                let mut best = f64::INFINITY;
                for qy in -1..=h {
                    for qx in -1..=w {
                        let in_image = (0..w).contains(&qx) && (0..h).contains(&qy);
                        let q_inside = in_image && mask.at(qx as usize, qy as usize);
                        if q_inside != inside && (in_image || inside) {
                            let d = (((qx - x).pow(2) + (qy - y).pow(2)) as f64).sqrt();
                            best = best.min(d);
                        }
                    }
                }
                values.push(if inside { best as f32 - 0.5 } else { -(best as f32 - 0.5) });
            }
        }
        values
    }

    #[test]
    fn exact_equals_brute_force_on_random_masks() {
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        for &(w, h) in &[(1, 1), (1, 9), (9, 1), (7, 13), (16, 5), (23, 17)] {
            for _ in 0..20 {
                let fill = next() % 100;
                let mask = Mask::from_fn(w, h, |_, _| next() % 100 < fill);
                if mask.inside_count() == 0 {
                    continue;
                }
                let field = signed_field(&mask);
                for (got, want) in field.values.iter().zip(signed_field_reference(&mask)) {
                    assert!((got - want).abs() < 1e-4, "{w}x{h}: {got} vs {want}");
                }
            }
        }
    }

    #[test]
    fn empty_mask_is_finite_and_documented() {
        let field = signed_field(&Mask::from_fn(4, 3, |_, _| false));
        assert!(field.values.iter().all(|&v| v == empty_mask_value(4, 3)));
    }

    #[test]
    fn full_mask_measures_to_the_border() {
        let field = signed_field(&Mask::from_fn(5, 5, |_, _| true));
        assert_eq!(field.at(0, 0), 0.5);
        assert_eq!(field.at(2, 2), 2.5);
    }
}
