//! Exact Euclidean signed distance transform, separable: a column pass (Meijster, Roerdink and
//! Hesselink, "A general algorithm for computing distance transforms in linear time", 2000) then a
//! row pass taking the lower envelope of parabolas (Felzenszwalb and Huttenlocher, "Distance
//! Transforms of Sampled Functions", Theory of Computing 8(19), 2012).
//!
//! Signed in one transform: the column pass stores, per pixel, the vertical distance to the
//! nearest pixel of the other class in its column (the frame rows above and below count as
//! outside). The row pass then works run by run: for a pixel in a run of pixels of one class,
//! the pixels of the other class just beyond the run's ends (or the frame, which is outside) are
//! at row distance 0 from the other class, so nothing farther along the row can be nearer. Each
//! run therefore needs only the envelope over itself and those two end pixels, and every pixel of
//! the row is in one envelope, not two. The column distances are stored in the output buffer and
//! replaced by the field in place: the mask plus 4 bytes a pixel.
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
    let frame = vec![false; STRIPE_WIDTH.min(width)];
    stripes.into_par_iter().enumerate().for_each(|(index, mut rows)| {
        let first = index * STRIPE_WIDTH;
        let columns = rows[0].len();
        let inside_at = |y: usize| &mask.inside[y * width + first..][..columns];
        // Distance to the nearest pixel of the other class on one side, run by run: one more than
        // the neighbour's where the class goes on, 1 where it changes. The frame rows are outside
        // and have no inside pixel beyond them (FAR_COLUMN, which + 1 rounds back to in f32).
        // Branch-free over a row's columns, so the loops vectorise.
        let step = |run: &mut [f32], here: &[bool], beside: &[bool]| {
            for ((run, &here), &beside) in run.iter_mut().zip(here).zip(beside) {
                *run = if here == beside { (*run + 1.0).min(FAR_COLUMN) } else { 1.0 };
            }
        };
        let mut run = vec![FAR_COLUMN; columns];
        let mut beside = &frame[..columns];
        for (y, row) in rows.iter_mut().enumerate() {
            let here = inside_at(y);
            step(&mut run, here, beside);
            row.copy_from_slice(&run);
            beside = here;
        }
        run.fill(FAR_COLUMN);
        let mut beside = &frame[..columns];
        for (y, row) in rows.iter_mut().enumerate().rev() {
            let here = inside_at(y);
            step(&mut run, here, beside);
            for (out, &up) in row.iter_mut().zip(&run) {
                *out = out.min(up);
            }
            beside = here;
        }
    });
}

/// Buffers of the row pass, one set per worker.
struct RowScratch {
    /// Squared column distances of one run, with a 0 for each end pixel of the other class.
    squared: Vec<f64>,
    envelope: Envelope,
    result: Vec<f64>,
}

impl RowScratch {
    fn new(width: usize) -> Self {
        Self { squared: vec![0.0; width + 2], envelope: Envelope::new(width + 2), result: vec![0.0; width + 2] }
    }

    /// Turns one row of column distances into the signed field, run by run.
    fn signed_row(&mut self, row: &mut [f32], inside: &[bool]) {
        let width = row.len();
        let mut start = 0;
        while start < width {
            let class = inside[start];
            let end = start + inside[start..].iter().position(|&other| other != class).unwrap_or(width - start);
            // The pixel before and after the run are of the other class; beyond the image is
            // outside, which is the other class only for an inside run.
            let before = start > 0 || class;
            let after = end < width || class;
            let first = usize::from(before);
            let count = first + (end - start) + usize::from(after);
            let squared = &mut self.squared[..count];
            if before {
                squared[0] = 0.0;
            }
            if after {
                squared[count - 1] = 0.0;
            }
            for (out, &column) in squared[first..].iter_mut().zip(&row[start..end]) {
                *out = f64::from(column) * f64::from(column);
            }
            let result = &mut self.result[..count];
            self.envelope.lower_envelope(squared, result);
            for (value, &squared) in row[start..end].iter_mut().zip(&result[first..]) {
                *value = signed_distance(class, squared as f32);
            }
            start = end;
        }
    }
}

/// The 1-D pass of Felzenszwalb and Huttenlocher: D(p) = min_q (p - q)^2 + f(q), in O(n).
/// Positions are kept as f64 (exact integers) so that no integer conversion sits in the loops.
struct Envelope {
    /// Per vertex of the envelope: its position q, f(q) and its key f(q) + q^2.
    positions: Vec<f64>,
    values: Vec<f64>,
    keys: Vec<f64>,
    /// Where each vertex's parabola starts to be the lowest.
    boundaries: Vec<f64>,
}

impl Envelope {
    fn new(capacity: usize) -> Self {
        Self {
            positions: vec![0.0; capacity],
            values: vec![0.0; capacity],
            keys: vec![0.0; capacity],
            boundaries: vec![0.0; capacity + 1],
        }
    }

    fn lower_envelope(&mut self, f: &[f64], out: &mut [f64]) {
        let n = f.len();
        let (positions, values, keys) = (&mut self.positions[..n], &mut self.values[..n], &mut self.keys[..n]);
        let boundaries = &mut self.boundaries[..n + 1];
        let mut k = 0;
        (positions[0], values[0], keys[0]) = (0.0, f[0], f[0]);
        boundaries[0] = f64::NEG_INFINITY;
        boundaries[1] = f64::INFINITY;
        let mut q = 0.0;
        for &f_q in &f[1..] {
            q += 1.0;
            let key_q = f_q + q * q;
            // Numerator and denominator are exact integers, so the quotient is correctly rounded.
            let mut s = (key_q - keys[k]) / (2.0 * (q - positions[k]));
            // boundaries[0] is -inf, so this stops at k = 0 at the latest.
            while s <= boundaries[k] {
                k -= 1;
                s = (key_q - keys[k]) / (2.0 * (q - positions[k]));
            }
            k += 1;
            (positions[k], values[k], keys[k]) = (q, f_q, key_q);
            boundaries[k] = s;
            boundaries[k + 1] = f64::INFINITY;
        }
        let mut k = 0;
        let mut p = 0.0;
        for out in &mut out[..n] {
            while boundaries[k + 1] < p {
                k += 1;
            }
            let delta = p - positions[k];
            *out = delta * delta + values[k];
            p += 1.0;
        }
    }
}
