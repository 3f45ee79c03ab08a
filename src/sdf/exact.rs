//! Exact Euclidean signed distance transform, separable: a column pass (Meijster, Roerdink and
//! Hesselink, "A general algorithm for computing distance transforms in linear time", 2000) then a
//! row pass taking the lower envelope of parabolas (Felzenszwalb and Huttenlocher, "Distance
//! Transforms of Sampled Functions", Theory of Computing 8(19), 2012).
//!
//! Signed in one transform: the column pass stores, per pixel, the vertical distance to the
//! nearest pixel of the other class in its column (the frame rows above and below count as
//! outside). The row pass then runs two envelopes per row, one over "distance to outside" (inside
//! pixels' column distances, 0 at outside pixels and at the frame columns) and one over "distance
//! to inside", and each pixel reads the one for its class. The column distances are stored in the
//! output buffer and replaced by the field in place: the mask plus 4 bytes a pixel.
//!
//! Parallel with rayon over column stripes, then over rows. Every column and every row is computed
//! the same way whatever the split, so the result does not depend on the thread count. Squared
//! distances are exact integers in f64.

use rayon::prelude::*;

use super::{Field, empty_mask_value, signed_distance};
use crate::mask::Mask;

/// A column distance meaning "no pixel of the other class in this column": farther than any real
/// one (sides are at most 16384), small enough that its square stays an exact f64 integer.
const FAR_COLUMN: f32 = (1u32 << 24) as f32;

/// Columns per parallel task of the column pass: wide enough for whole cache lines per row.
const STRIPE_WIDTH: usize = 256;

/// The signed field of `mask` (conventions in [`super`]).
pub fn signed_field(mask: &Mask) -> Field {
    let (width, height) = (mask.width, mask.height);
    if mask.inside_count() == 0 {
        return Field { width, height, values: vec![empty_mask_value(width, height); width * height] };
    }
    let mut values = vec![0.0f32; width * height];
    column_pass(mask, &mut values);
    values
        .par_chunks_mut(width)
        .zip(mask.inside.par_chunks(width))
        .for_each_init(|| RowScratch::new(width), |scratch, (row, inside)| scratch.signed_row(row, inside));
    Field { width, height, values }
}

/// Vertical distance from every pixel to the nearest pixel of the other class in its column.
fn column_pass(mask: &Mask, values: &mut [f32]) {
    let (width, height) = (mask.width, mask.height);
    // Hand each task the same columns of every row.
    let stripe_count = width.div_ceil(STRIPE_WIDTH);
    let mut stripes: Vec<Vec<&mut [f32]>> = (0..stripe_count).map(|_| Vec::with_capacity(height)).collect();
    for row in values.chunks_mut(width) {
        let mut rest = row;
        for stripe in &mut stripes {
            let (head, tail) = rest.split_at_mut(STRIPE_WIDTH.min(rest.len()));
            stripe.push(head);
            rest = tail;
        }
    }
    stripes.into_par_iter().enumerate().for_each(|(index, mut rows)| {
        let first = index * STRIPE_WIDTH;
        let columns = rows[0].len();
        let inside_at = |y: usize| &mask.inside[y * width + first..y * width + first + columns];
        // Down: distance to the last pixel of each class seen above (the frame above is outside).
        let mut last_inside = vec![-(FAR_COLUMN as i64); columns];
        let mut last_outside = vec![-1i64; columns];
        for (y, row) in rows.iter_mut().enumerate() {
            let y_here = y as i64;
            for (((out, &inside), last_in), last_out) in
                row.iter_mut().zip(inside_at(y)).zip(&mut last_inside).zip(&mut last_outside)
            {
                let other = if inside { *last_out } else { *last_in };
                *out = (y_here - other).min(FAR_COLUMN as i64) as f32;
                if inside {
                    *last_in = y_here;
                } else {
                    *last_out = y_here;
                }
            }
        }
        // Up: the same from below (the frame below is outside), keeping the nearer.
        let mut next_inside = vec![(height as i64) + FAR_COLUMN as i64; columns];
        let mut next_outside = vec![height as i64; columns];
        for (y, row) in rows.iter_mut().enumerate().rev() {
            let y_here = y as i64;
            for (((out, &inside), next_in), next_out) in
                row.iter_mut().zip(inside_at(y)).zip(&mut next_inside).zip(&mut next_outside)
            {
                let other = if inside { *next_out } else { *next_in };
                *out = out.min((other - y_here).min(FAR_COLUMN as i64) as f32);
                if inside {
                    *next_in = y_here;
                } else {
                    *next_out = y_here;
                }
            }
        }
    });
}

/// Buffers of the row pass, one set per worker.
struct RowScratch {
    /// Squared column distance to the nearest outside pixel, with the frame column at each end.
    to_outside: Vec<f64>,
    /// Squared column distance to the nearest inside pixel (no frame: the frame is outside).
    to_inside: Vec<f64>,
    envelope: Envelope,
    outside_result: Vec<f64>,
    inside_result: Vec<f64>,
}

impl RowScratch {
    fn new(width: usize) -> Self {
        Self {
            to_outside: vec![0.0; width + 2],
            to_inside: vec![0.0; width],
            envelope: Envelope::new(width + 2),
            outside_result: vec![0.0; width + 2],
            inside_result: vec![0.0; width],
        }
    }

    /// Turns one row of column distances into the signed field.
    fn signed_row(&mut self, row: &mut [f32], inside: &[bool]) {
        let width = row.len();
        self.to_outside[0] = 0.0;
        self.to_outside[width + 1] = 0.0;
        for x in 0..width {
            let column_squared = f64::from(row[x]) * f64::from(row[x]);
            self.to_outside[x + 1] = if inside[x] { column_squared } else { 0.0 };
            self.to_inside[x] = if inside[x] { 0.0 } else { column_squared };
        }
        // Each envelope only where some pixel of the row reads it.
        if inside.iter().any(|&inside| inside) {
            self.envelope.lower_envelope(&self.to_outside, &mut self.outside_result);
        }
        if inside.iter().any(|&inside| !inside) {
            self.envelope.lower_envelope(&self.to_inside, &mut self.inside_result);
        }
        for x in 0..width {
            row[x] = if inside[x] {
                signed_distance(true, self.outside_result[x + 1] as f32)
            } else {
                signed_distance(false, self.inside_result[x] as f32)
            };
        }
    }
}

/// The 1-D pass of Felzenszwalb and Huttenlocher: D(p) = min_q (p - q)^2 + f(q), in O(n).
struct Envelope {
    vertices: Vec<usize>,
    boundaries: Vec<f64>,
}

impl Envelope {
    fn new(capacity: usize) -> Self {
        Self { vertices: vec![0; capacity], boundaries: vec![0.0; capacity + 1] }
    }

    fn lower_envelope(&mut self, f: &[f64], out: &mut [f64]) {
        let n = f.len();
        let (vertices, boundaries) = (&mut self.vertices[..n], &mut self.boundaries[..n + 1]);
        let mut k = 0;
        vertices[0] = 0;
        boundaries[0] = f64::NEG_INFINITY;
        boundaries[1] = f64::INFINITY;
        for q in 1..n {
            let key_q = f[q] + (q * q) as f64;
            let intersection = |v: usize| (key_q - (f[v] + (v * v) as f64)) / (2 * (q - v)) as f64;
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
        for (p, out) in out[..n].iter_mut().enumerate() {
            while boundaries[k + 1] < p as f64 {
                k += 1;
            }
            let v = vertices[k];
            let delta = p as f64 - v as f64;
            *out = delta * delta + f[v];
        }
    }
}
