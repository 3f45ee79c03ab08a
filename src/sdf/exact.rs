//! Exact Euclidean signed distance transform, separable: 1-D distances along columns, then the
//! lower envelope of parabolas along rows (Felzenszwalb and Huttenlocher, "Distance Transforms of
//! Sampled Functions", Theory of Computing 8(19), 2012), all in integers.
//!
//! Signed in one transform: per pixel, the column distance is the vertical distance to the
//! nearest pixel of the other class in its column (the frame rows above and below count as
//! outside). The row pass then works run by run: for a pixel in a run of pixels of one class,
//! the pixels of the other class just beyond the run's ends (or the frame, which is outside) are
//! at row distance 0 from the other class, so nothing farther along the row can be nearer. Each
//! run therefore needs only the envelope over itself and those two end pixels.
//!
//! The image is cut into bands of rows, one per thread, and each band is done start to finish by
//! one task. A band first sweeps up, storing each pixel's distance to the other class below it
//! (as `i16` in the first half of the row's bytes in the output buffer), then sweeps down, keeping
//! the distance above in a row buffer, and turns each row into the field in place while it is
//! still in cache. The distances from beyond a band's ends are found by scanning the mask outwards
//! from them. Every value is an exact integer until the final square root, so the result does not
//! depend on the band count or on the instruction set the band is compiled for.

use rayon::prelude::*;
use wide::bytemuck;

use super::lanes::Vectors;
use super::{Field, empty_mask_value, signed_distance};
use crate::mask::Mask;

/// A column distance meaning "no pixel of the other class in this column": farther than any real
/// distance (sides are at most 16384, so below 16384 * sqrt(2)), so a parabola standing on it is
/// never the lowest, and its square plus a squared row offset still fits an `i32`. Column
/// distances are `i16`, which saturate there (and vectorise 8 to a 16-byte register).
const FAR_COLUMN: i16 = i16::MAX;

/// [`FAR_COLUMN`] squared: a parabola that is never the lowest in a run, so it is not added.
const FAR_SQUARED: i32 = FAR_COLUMN as i32 * FAR_COLUMN as i32;

/// The signed field of `mask` (conventions in [`super`]), in one band per rayon thread.
pub fn signed_field(mask: &Mask) -> Field {
    signed_field_in_bands(mask, rayon::current_num_threads())
}

/// The signed field of `mask` computed in `bands` bands of rows (at least one), in parallel. The
/// result is the same for every band count.
pub fn signed_field_in_bands(mask: &Mask, bands: usize) -> Field {
    signed_field_with(mask, bands, Vectors::best())
}

/// [`signed_field_in_bands`] on the given instructions: the bits do not depend on them.
///
/// # Panics
/// If `vectors` is [`Vectors::Avx2`] and this CPU has no AVX2.
pub fn signed_field_with(mask: &Mask, bands: usize, vectors: Vectors) -> Field {
    assert!(vectors == Vectors::Baseline || Vectors::avx2_available(), "this CPU has no AVX2");
    let (width, height) = (mask.width, mask.height);
    if mask.inside_count() == 0 {
        return Field { width, height, values: vec![empty_mask_value(width, height); width * height] };
    }
    let band_rows = height.div_ceil(bands.clamp(1, height));
    // The largest buffer of the transform, written first by the up sweep.
    let mut values = crate::huge_pages::zeroed::<f32>(width * height);
    values
        .par_chunks_mut(band_rows * width)
        .enumerate()
        .for_each(|(index, band)| Band::new(mask, index * band_rows, band.len() / width).transform(band, vectors));
    Field { width, height, values }
}

/// One band of rows and the row buffers of its sweeps.
struct Band<'a> {
    mask: &'a Mask,
    first: usize,
    rows: usize,
    /// Column distances to the other class on the side the sweep came from.
    run: Vec<i16>,
    /// Squared column distances of the current row.
    squared: Vec<i32>,
    /// The row's squared distances, and a vector's width more (see [`row_envelopes`]).
    nearest: Vec<i32>,
    envelope: Vec<Vertex>,
}

impl<'a> Band<'a> {
    fn new(mask: &'a Mask, first: usize, rows: usize) -> Self {
        let width = mask.width;
        Self {
            mask,
            first,
            rows,
            run: vec![0; width],
            squared: vec![0; width],
            nearest: vec![0; width + FILL_LANES],
            // A run of the whole row and its two end pixels.
            envelope: vec![Vertex::default(); width + 2],
        }
    }

    fn row(&self, y: usize) -> &'a [bool] {
        let width = self.mask.width;
        &self.mask.inside[y * width..][..width]
    }

    #[allow(unsafe_code)]
    fn transform(self, values: &mut [f32], vectors: Vectors) {
        #[cfg(target_arch = "x86_64")]
        if vectors == Vectors::Avx2 {
            // SAFETY: `signed_field_with` asks for AVX2 only on a CPU that has it.
            return unsafe { self.transform_avx2(values) };
        }
        let _ = vectors;
        self.transform_here(values);
    }

    /// [`Band::transform_here`] with the column loops in 256-bit steps.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn transform_avx2(self, values: &mut [f32]) {
        self.transform_here(values);
    }

    #[inline(always)]
    fn transform_here(mut self, values: &mut [f32]) {
        let (width, height) = (self.mask.width, self.mask.height);
        let last = self.first + self.rows - 1;
        let frame = vec![false; width];

        // Up: the distance to the other class below each pixel, stored as `i16` in the first half
        // of the row's bytes (the down sweep reads it back before it writes the row).
        let mut beside = if last + 1 < height {
            nearest_other_beyond(self.mask, last + 1, Toward::Bottom, &mut self.run);
            self.row(last + 1)
        } else {
            self.run.fill(FAR_COLUMN);
            &frame
        };
        for y in (self.first..=last).rev() {
            let here = self.row(y);
            step(&mut self.run, here, beside);
            let out: &mut [i16] = bytemuck::cast_slice_mut(&mut values[(y - self.first) * width..][..width]);
            out[..width].copy_from_slice(&self.run);
            beside = here;
        }

        // Down: the distance above, the nearer of the two, then the row pass.
        let mut beside = if self.first > 0 {
            nearest_other_beyond(self.mask, self.first - 1, Toward::Top, &mut self.run);
            self.row(self.first - 1)
        } else {
            self.run.fill(FAR_COLUMN);
            &frame
        };
        for y in self.first..=last {
            let here = self.row(y);
            step(&mut self.run, here, beside);
            let out = &mut values[(y - self.first) * width..][..width];
            let below: &[i16] = &bytemuck::cast_slice(out)[..width];
            for ((squared, &above), &below) in self.squared.iter_mut().zip(&self.run).zip(below) {
                let column = i32::from(above.min(below));
                *squared = column * column;
            }
            row_envelopes(here, &self.squared, &mut self.envelope, &mut self.nearest);
            for ((out, &squared), &inside) in out.iter_mut().zip(&self.nearest).zip(here) {
                *out = signed_distance(inside, squared as f32);
            }
            beside = here;
        }
    }
}

/// Carries the column distances of the row `beside` (the row before in the sweep) to `here`: one
/// more where the class goes on, 1 where it changes. Branch-free, so it vectorises.
#[inline(always)]
fn step(run: &mut [i16], here: &[bool], beside: &[bool]) {
    for ((run, &here), &beside) in run.iter_mut().zip(here).zip(beside) {
        *run = if here == beside { run.saturating_add(1) } else { 1 };
    }
}

#[derive(Clone, Copy, PartialEq)]
enum Toward {
    Top,
    Bottom,
}

/// Columns a scan checks at once before it looks at them one by one (at most 255, a `u8` count).
const SCAN_CHUNK: usize = 64;

/// For each pixel of row `y`, the distance to the nearest pixel of the other class strictly
/// beyond it toward `toward` in its column (the frame there is outside), by scanning the mask.
/// Columns not yet resolved are counted chunk by chunk in bytes (which vectorises), and only a
/// chunk where one resolves is visited column by column.
#[inline(always)]
fn nearest_other_beyond(mask: &Mask, y: usize, toward: Toward, distances: &mut [i16]) {
    let width = mask.width;
    let row = |y: usize| &mask.inside[y * width..][..width];
    let here = row(y);
    let beyond = if toward == Toward::Top { y } else { mask.height - 1 - y };
    let mut open = vec![true; width];
    let mut remaining = width;
    for distance in 1..=beyond {
        if remaining == 0 {
            return;
        }
        let other = row(if toward == Toward::Top { y - distance } else { y + distance });
        let distance = distance as i16;
        let chunks = distances.chunks_mut(SCAN_CHUNK).zip(open.chunks_mut(SCAN_CHUNK));
        for ((found, open), (other, here)) in chunks.zip(other.chunks(SCAN_CHUNK).zip(here.chunks(SCAN_CHUNK))) {
            let columns = open.iter().zip(other).zip(here);
            let resolved = columns.fold(0u8, |sum, ((&open, &other), &here)| sum + u8::from(open & (other != here)));
            if resolved == 0 {
                continue;
            }
            remaining -= usize::from(resolved);
            for (((found, open), &other), &here) in found.iter_mut().zip(open.iter_mut()).zip(other).zip(here) {
                if *open && other != here {
                    *found = distance;
                    *open = false;
                }
            }
        }
    }
    let frame = beyond as i16 + 1;
    for ((found, &open), &here) in distances.iter_mut().zip(&open).zip(here) {
        if open {
            *found = if here { frame } else { FAR_COLUMN };
        }
    }
}

/// One parabola of a lower envelope: its vertex at `position` with height `key - position^2`,
/// and the boundary `numerator / denominator` (denominator > 0) past which it is the lowest.
/// Integers, so boundaries compare exactly by cross-multiplication (in i64: the products reach
/// 2^47).
#[derive(Clone, Copy, Default)]
struct Vertex {
    position: i32,
    /// Height plus position^2, below 2^31 (heights are at most 2^30, positions at most 16385):
    /// the parabola is x^2 - 2 x position + key.
    key: i32,
    numerator: i32,
    denominator: i32,
}

impl Vertex {
    /// The first vertex: lowest from minus infinity, so never removed (0 <= -denominator fails).
    fn first(position: i32, height: i32) -> Self {
        Self { position, key: height + position * position, numerator: -1, denominator: 0 }
    }

    /// The first integer past this vertex's boundary, where it starts being the lowest.
    fn start(self) -> i32 {
        self.numerator.div_euclid(self.denominator) + 1
    }
}

/// Pixels the envelope's regions are filled in at once (one 256-bit vector of `i32`).
const FILL_LANES: usize = 8;

/// One row's squared distances into `nearest` (its first `squared.len()` values), from its squared
/// column distances `squared`, run by run: D(p) = min_q (p - q)^2 + f(q) over the run and its end
/// pixels of the other class (f = 0 there). Each vertex's region is written a whole vector at a
/// time, so `nearest` holds [`FILL_LANES`] more values, which a region may write past its end;
/// regions are filled left to right, so the next one overwrites them.
#[inline(always)]
fn row_envelopes(inside: &[bool], squared: &[i32], envelope: &mut [Vertex], nearest: &mut [i32]) {
    let width = inside.len();
    let mut start = 0;
    while start < width {
        let class = inside[start];
        let end = start + inside[start..].iter().position(|&other| other != class).unwrap_or(width - start);
        // The pixel before and after the run are of the other class; beyond the image is
        // outside, which is the other class only for an inside run.
        let mut top = 0;
        let from = if start > 0 || class {
            envelope[0] = Vertex::first(start as i32 - 1, 0);
            start
        } else {
            envelope[0] = Vertex::first(start as i32, squared[start]);
            start + 1
        };
        for (q, &f_q) in (from as i32..).zip(&squared[from..end]) {
            // Never the lowest: a run always holds a nearer parabola (a mask with an inside
            // pixel has one in every row's column set or at a run end).
            if f_q != FAR_SQUARED {
                push(envelope, &mut top, q, f_q);
            }
        }
        if end < width || class {
            push(envelope, &mut top, end as i32, 0);
        }
        // Each vertex is the lowest from its start to the next one's: fill those pixels.
        let (first, last) = (start as i32, end as i32);
        let mut from = first;
        for (k, vertex) in envelope[..=top].iter().enumerate() {
            let to = if k == top { last } else { envelope[k + 1].start().clamp(first, last) };
            let (twice_position, key) = (2 * vertex.position, vertex.key);
            let mut p = from;
            while p < to {
                for (lane, out) in (p..).zip(&mut nearest[p as usize..][..FILL_LANES]) {
                    *out = lane * (lane - twice_position) + key;
                }
                p += FILL_LANES as i32;
            }
            from = from.max(to);
        }
        start = end;
    }
}

/// Adds the parabola with vertex (q, f_q) to the envelope, removing those it hides.
#[inline(always)]
fn push(envelope: &mut [Vertex], top: &mut usize, q: i32, f_q: i32) {
    let key = f_q + q * q;
    loop {
        let last = envelope[*top];
        // Where the new parabola goes below the last one: (key - last.key) / (2 (q - last.position)).
        let numerator = key - last.key;
        let denominator = 2 * (q - last.position);
        if i64::from(numerator) * i64::from(last.denominator) <= i64::from(last.numerator) * i64::from(denominator) {
            *top -= 1;
        } else {
            *top += 1;
            envelope[*top] = Vertex { position: q, key, numerator, denominator };
            return;
        }
    }
}
