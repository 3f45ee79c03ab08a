//! Dead reckoning: G. Grevera, "The 'dead reckoning' signed distance transform", CVIU 95(3),
//! 317-333, 2004 (docs/techniques.md §1.5), with two changes, both checked against the exact
//! transform in `tests/sdf_transforms.rs`:
//!
//! - every row also propagates right to left in the forward pass and left to right in the
//!   backward pass (8SSEDT-style reverse row sweeps), which makes the 8-bit band exact;
//! - a candidate is accepted when its true squared distance (an exact integer) is smaller, instead
//!   of Grevera's chamfer increment `d(n) + δ < d(p)`, which brings the whole field within 0.1 px.
//!
//! What is propagated is the offset from each pixel to its nearest pixel of the other class, as
//! Grevera's nearest-point array; distances are recomputed from it. Neighbours of the other class
//! pass nothing on (their targets are pixels of this pixel's own class). Seeds are pixels with a
//! 4-neighbour of the other class, the frame beyond the border counting as outside.
//!
//! How it is made fast (the loops are lane loops over [`super::lanes`]: `wide`'s vectors for the
//! baseline SSE2 build and, in a second copy of the row kernels chosen at run time, AVX2
//! registers; both give the same bits):
//! - No multiplication in the propagation: a neighbour's candidate is its own squared distance
//!   plus an increment (`(dx ± 1)^2 = dx^2 ± 2 dx + 1`), and each finished row is turned once into
//!   the three candidates it offers the row after it (up-left, up, up-right), so the
//!   three-neighbour step is compares and selects over whole rows.
//! - Squared distances are kept minus one and biased by `i32::MIN`, so that a signed compare
//!   orders them as unsigned numbers: the one impossible candidate, a pixel's own position
//!   (squared distance 0, biased to `i32::MAX`), can never win, which refuses every candidate
//!   crossing a class change between 4-neighbours without a test. Diagonal neighbours of the other
//!   class are refused with a mask.
//! - The two horizontal sweeps are the serial part. They run in place and the "inherit from the
//!   neighbour" branch predicts well (runs of inheritance are long), so a sweep costs a few
//!   instructions a pixel and its dependency chain is one add.
//! - Seeding is fused into the forward rows, sign and output into the backward rows; everything
//!   per row stays in cache. The forward pass keeps the packed offsets in the field's own buffer,
//!   which the backward pass overwrites row by row: the transform needs the mask and the field.
//! - Each vector step of a row, once its right-to-left sweep has passed it, is at once (still in
//!   L1) turned into what it offers the next row and stored into the field buffer (the forward
//!   offsets, or the field over them); the backward rows read their forward offsets in place. So
//!   no row is copied, and a row takes three loops instead of five (six backward).

use wide::bytemuck;

pub use super::lanes::Vectors;
use wide::i32x8;

use super::lanes::{LANES, Lanes};
use super::{Field, empty_mask_value, signed_distance};
use crate::huge_pages::advise_huge_pages;
use crate::mask::Mask;

/// Squared distances are stored as `d2 - 1 + BIAS` (wrapping): see the module comment.
const BIAS: i32 = i32::MIN;
/// Stored distance of a pixel without a target yet: squared distance 2^30, beyond every real one
/// (at most 2 * 16385^2 < 2^30), far enough from `i32::MAX` that increments cannot wrap.
const NO_TARGET: i32 = (1 << 30) - 1 + BIAS;
/// What a refused or absent neighbour offers: never smaller than anything.
const REFUSED: i32 = i32::MAX;
/// One row down, in a packed offset `dy * ROW + dx` (|dx|, |dy| < 2^15).
const ROW: i32 = 1 << 16;

/// Bands of fewer rows than this are not worth a thread of their own.
const MIN_BAND_ROWS: usize = 128;

/// The signed field of `mask` (conventions in [`super`]). Sides must be at most
/// [`super::settings::MAX_SIDE`] so that offsets fit 16 bits; the conversion API checks this.
/// Runs in as many bands as the current rayon pool has threads (see [`signed_field_in_bands`]);
/// the bits do not depend on it.
pub fn signed_field(mask: &Mask) -> Field {
    let bands = rayon::current_num_threads().min(mask.height / MIN_BAND_ROWS).max(1);
    signed_field_in_bands(mask, bands)
}

/// [`signed_field`] with the rows cut into `bands` horizontal bands, each swept on its own (in
/// parallel) as if nothing lay beyond it, then stitched: every band but the first of each pass is
/// recomputed row by row from the true state of the row before it, until a recomputed row equals
/// the row the band found. From there on the band is right, because each row of a pass depends
/// only on the offsets of the row before it and on the mask. So the bits are those of the single
/// band for any `bands`; only the time differs. Any number of bands needs the mask and the field
/// only, plus a few rows per band (see `stitch_backward`).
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
    assert!(width <= super::settings::MAX_SIDE as usize && height <= super::settings::MAX_SIDE as usize);
    if !mask.inside.contains(&true) {
        return Field { width, height, values: vec![empty_mask_value(width, height); width * height] };
    }
    if bands.clamp(1, height) == 1 {
        return sequential(mask, vectors);
    }
    banded(mask, bands.min(height), vectors)
}

fn sequential(mask: &Mask, vectors: Vectors) -> Field {
    let (width, height) = (mask.width, mask.height);
    // Forward pass, top to bottom: the packed offset of every pixel, kept for the backward pass
    // in the buffer that will hold the field (same size, and each row is read before it is
    // overwritten), so no second image-sized array is allocated.
    let mut values = vec![0.0f32; width * height];
    advise_huge_pages(&mut values);
    let mut rows = Rows::new(width, vectors);
    forward_pass(&mut rows, mask, bytemuck::cast_slice_mut::<f32, i32>(&mut values));
    // Backward pass, bottom to top, from the forward state; writes the field over it.
    rows.start(mask, height as isize - 1, -1);
    backward_pass(&mut rows, mask, &mut values, 0);
    Field { width, height, values }
}

/// The backward pass over `values`, whole rows of the mask from row `first` on, bottom to top,
/// from the forward offsets they hold, whose field it writes over them.
fn backward_pass(rows: &mut Rows, mask: &Mask, values: &mut [f32], first: usize) {
    let width = mask.width;
    let rows_above = values.as_ptr();
    for (row, out) in values.chunks_exact_mut(width).enumerate().rev() {
        prefetch_row_above(rows_above, row, width);
        rows.backward_field_row(bytemuck::cast_slice_mut::<f32, i32>(out));
        rows.finish_row(mask, first + row);
    }
}

/// Prefetches the row before `row` of the rows of `width` at `rows`: the next one a backward
/// pass reads.
#[inline(always)]
fn prefetch_row_above<T>(rows: *const T, row: usize, width: usize) {
    if row > 0 {
        prefetch(rows.wrapping_add((row - 1) * width), width * std::mem::size_of::<T>());
    }
}

/// The forward pass of one band covering the whole mask, top to bottom: the packed offset of
/// every pixel into `offsets` (exactly the mask's size).
fn forward_pass(rows: &mut Rows, mask: &Mask, offsets: &mut [i32]) {
    rows.start(mask, 0, 1);
    for (y, forward_row) in offsets.chunks_exact_mut(mask.width).enumerate() {
        rows.forward_row(Some(forward_row));
        rows.finish_row(mask, y);
    }
}

/// The first row of each of `bands` bands of `height` rows, and `height`.
fn band_starts(height: usize, bands: usize) -> Vec<usize> {
    (0..=bands).map(|band| band * height / bands).collect()
}

/// `buffer` (whole rows of `width`) cut at the band starts.
fn split_bands<'a>(buffer: &'a mut [i32], starts: &[usize], width: usize) -> Vec<&'a mut [i32]> {
    let mut rest = buffer;
    let mut parts = Vec::with_capacity(starts.len() - 1);
    for pair in starts.windows(2) {
        let (part, tail) = rest.split_at_mut((pair[1] - pair[0]) * width);
        parts.push(part);
        rest = tail;
    }
    parts
}

fn banded(mask: &Mask, bands: usize, vectors: Vectors) -> Field {
    use rayon::prelude::*;
    let (width, height) = (mask.width, mask.height);
    let starts = band_starts(height, bands);
    // Forward: each band from "nothing above", as offsets in the field's buffer (as in
    // `sequential`, no second image-sized array), then stitched top to bottom. The true state
    // before each band is kept: a backward stitch that runs past its kept rows starts from it.
    let mut values = vec![0.0f32; width * height];
    advise_huge_pages(&mut values);
    let offsets = bytemuck::cast_slice_mut::<f32, i32>(&mut values);
    let mut forward_bands = split_bands(offsets, &starts, width);
    let mut ends: Vec<Rows> = forward_bands
        .par_iter_mut()
        .enumerate()
        .map(|(band, offsets)| {
            let mut rows = Rows::new(width, vectors);
            rows.start(mask, starts[band] as isize, 1);
            for (row, out) in offsets.chunks_exact_mut(width).enumerate() {
                rows.forward_row(Some(out));
                rows.finish_row(mask, starts[band] + row);
            }
            rows
        })
        .collect();
    let mut carry = ends.remove(0);
    let mut before_band = Vec::with_capacity(bands);
    let mut before_first = Rows::new(width, vectors);
    before_first.start(mask, 0, 1);
    before_band.push(before_first);
    let mut longest_stitch = 0;
    for (band, own_end) in (1..bands).zip(ends) {
        before_band.push(carry.clone());
        let mut recomputed = 0;
        carry = stitch(carry, own_end, forward_bands[band].chunks_exact_mut(width).enumerate(), |rows, row, out| {
            recomputed += 1;
            rows.forward_row(None);
            rows.keep_or_replace(out, mask, starts[band] + row)
        });
        longest_stitch = longest_stitch.max(recomputed);
    }
    drop(forward_bands);
    // Targets that reach far across a cut (a long slanted line) make every stitch run through
    // its band; then bands in the backward pass would cost more than they save, and one band
    // sweeps it, as in `sequential`.
    if longest_stitch > KEPT_ROWS {
        let mut rows = Rows::new(width, vectors);
        rows.start(mask, height as isize - 1, -1);
        backward_pass(&mut rows, mask, &mut values, 0);
        return Field { width, height, values };
    }

    // Backward: each band from "nothing below", writing its field over the forward offsets it
    // has read, as in `sequential`. The last band is right from the start; every other one keeps
    // the forward offsets and its own of its first rows, the ones its stitch compares.
    let mut backward_bands = split_bands(offsets, &starts, width);
    let mut ends: Vec<(Rows, KeptRows)> = backward_bands
        .par_iter_mut()
        .enumerate()
        .map(|(band, rows_of_band)| {
            let mut rows = Rows::new(width, vectors);
            rows.start(mask, starts[band + 1] as isize - 1, -1);
            let keep = if band + 1 == bands { 0 } else { KEPT_ROWS.min(starts[band + 1] - starts[band]) };
            let mut kept =
                KeptRows { forward: Vec::with_capacity(keep * width), own: Vec::with_capacity(keep * width) };
            let rows_above = rows_of_band.as_ptr();
            for (row, out) in rows_of_band.chunks_exact_mut(width).enumerate().rev() {
                prefetch_row_above(rows_above, row, width);
                let keeping = kept.forward.len() < keep * width;
                if keeping {
                    kept.forward.extend_from_slice(out);
                }
                rows.backward_field_row(out);
                if keeping {
                    kept.own.extend_from_slice(rows.row_offsets());
                }
                rows.finish_row(mask, starts[band] + row);
            }
            (rows, kept)
        })
        .collect();
    drop(backward_bands);
    let (mut carry, _) = ends.pop().expect("bands");
    for band in (0..bands - 1).rev() {
        let (own_end, kept) = ends.pop().expect("one per band");
        let band_rows = starts[band]..starts[band + 1];
        carry = stitch_backward(carry, own_end, &kept, &mut values, mask, band_rows, &before_band[band]);
    }
    Field { width, height, values }
}

/// Rows a backward band keeps for its stitch, from its last row up: their forward offsets (which
/// its field overwrote) and the offsets the band found.
#[derive(Debug)]
struct KeptRows {
    forward: Vec<i32>,
    own: Vec<i32>,
}

/// Backward rows kept per band for the stitch. Most stitches end within a few rows; one that
/// does not recomputes the band's forward rows (from `before_band`) and then its backward rows.
const KEPT_ROWS: usize = 64;

/// [`stitch`] for a backward band whose field is already written: recomputes the band's rows
/// (`band_rows`, bottom to top) from `carry` and rewrites their field until a recomputed row equals
/// the one the band found. Past the kept rows, the band's forward offsets are recomputed from
/// `before_band`, the true forward state before its first row, and the rest of the band redone.
fn stitch_backward(
    mut carry: Rows,
    own_end: Rows,
    kept: &KeptRows,
    values: &mut [f32],
    mask: &Mask,
    band_rows: std::ops::Range<usize>,
    before_band: &Rows,
) -> Rows {
    let width = mask.width;
    let kept_rows = kept.forward.len() / width;
    for (index, y) in band_rows.clone().rev().take(kept_rows).enumerate() {
        carry.backward_row(&kept.forward[index * width..][..width]);
        if carry.row_offsets() == &kept.own[index * width..][..width] {
            return own_end;
        }
        carry.write_field(&mut values[y * width..][..width]);
        carry.finish_row(mask, y);
    }
    let rest = band_rows.start..band_rows.end - kept_rows;
    if rest.is_empty() {
        return carry;
    }
    let offsets = bytemuck::cast_slice_mut::<f32, i32>(&mut values[rest.start * width..rest.end * width]);
    let mut forward = before_band.clone();
    for (row, out) in offsets.chunks_exact_mut(width).enumerate() {
        forward.forward_row(Some(out));
        forward.finish_row(mask, rest.start + row);
    }
    backward_pass(&mut carry, mask, &mut values[rest.start * width..rest.end * width], rest.start);
    carry
}

/// Recomputes a band's rows (`row`, in the pass's order) from `carry`, the true state after the
/// row before the band, with `recompute` (which returns whether the row came out as stored and
/// stores it otherwise), until one came out as stored: then the rest of the band is right, and
/// so is `own_end`, the band's own state after its last row. Returns the true state after it.
fn stitch<T>(
    mut carry: Rows,
    own_end: Rows,
    rows_in_order: impl Iterator<Item = (usize, T)>,
    mut recompute: impl FnMut(&mut Rows, usize, T) -> bool,
) -> Rows {
    for (row, item) in rows_in_order {
        if recompute(&mut carry, row, item) {
            return own_end;
        }
    }
    carry
}

/// `row[start..]` as `count` values. Every loop cuts its rows to exactly `count` values, so the
/// compiler drops the bounds checks.
#[inline(always)]
fn steps<V: Lanes>(row: &[i32], start: usize, count: usize) -> &[V::Array] {
    &V::view(&row[start..])[..count]
}

#[inline(always)]
fn steps_mut<V: Lanes>(row: &mut [i32], start: usize, count: usize) -> &mut [V::Array] {
    &mut V::view_mut(&mut row[start..])[..count]
}

/// One vector step of a padded row from index `at`.
#[inline(always)]
fn load<V: Lanes>(row: &[i32], at: usize) -> V {
    // One bounds check, then a single vector load.
    let mut lanes = V::Array::default();
    lanes.as_mut().copy_from_slice(&row[at..at + V::WIDTH]);
    V::from_array(lanes)
}

/// Asks for the `bytes` from `start` to be brought into the caches: a hint with no effect on
/// results, for any address.
#[inline(always)]
fn prefetch<T>(start: *const T, bytes: usize) {
    #[cfg(target_arch = "x86_64")]
    for offset in (0..bytes).step_by(64) {
        let line = start.cast::<i8>().wrapping_add(offset);
        // SAFETY: a prefetch never faults and reads nothing the program sees.
        #[allow(unsafe_code)]
        unsafe {
            std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(line);
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (start, bytes);
}

/// Where a row's final values go besides the working row: nowhere, its packed offsets (a
/// forward row), or its field bits (a backward row, over the forward offsets it was computed from).
enum Sink<'a> {
    Nothing,
    Offsets(&'a mut [i32]),
    Field(&'a mut [i32]),
}

/// The x components of packed offsets `dy * ROW + dx`.
#[inline(always)]
fn offset_x<V: Lanes>(packed: V) -> V {
    packed.shift_left(16).shift_right(16)
}

/// The y components of packed offsets.
#[inline(always)]
fn offset_y<V: Lanes>(packed: V) -> V {
    (packed - offset_x(packed)).shift_right(16)
}

/// The stored distance of packed offsets.
#[inline(always)]
fn own_distance<V: Lanes>(packed: V) -> V {
    let squared = (offset_y(packed).shift_left(16) | (packed & V::splat(0xffff))).halves_squared();
    // Offset (0, 0) is "no target": a target is never the pixel itself.
    squared.simd_eq(V::splat(0)).select(V::splat(NO_TARGET), squared + V::splat(BIAS.wrapping_sub(1)))
}

/// The field bits of stored distances: those [`signed_distance`] gives.
#[inline(always)]
fn field_bits<V: Lanes>(stored: V, class: V) -> V {
    V::field_bits(stored - V::splat(BIAS.wrapping_sub(1)), class)
}

/// Per-row working state, padded by one frame pixel on the left and to a whole number of vector
/// steps plus one on the right (index x + 1 is pixel x), structure of arrays. Lanes past the
/// row's end compute garbage that nothing reads; the frame entries are restored after each row.
/// Every image-sized array lives outside.
#[derive(Debug, Clone)]
struct Rows {
    /// Which copy of the row kernels runs; AVX2 only where the CPU has it.
    vectors: Vectors,
    width: usize,
    /// Vector steps per row.
    chunks: usize,
    /// Walking direction: +1 top to bottom (forward), -1 bottom to top.
    step: isize,
    /// Classes (0 outside, -1 inside) of the row being computed (`class`), the finished row next
    /// to it (`class_done`) and the row on its other side (`class_next`); the frame is 0.
    class: Vec<i32>,
    class_done: Vec<i32>,
    class_next: Vec<i32>,
    /// The row being computed: stored squared distance, slope `1 - 2 dx`, packed offset.
    distance: Vec<i32>,
    slope: Vec<i32>,
    offset: Vec<i32>,
    /// What each pixel of the finished row offers the row being computed: its target's stored
    /// distance seen from the pixel beside it across the rows (`straight`), from that pixel's right
    /// neighbour (`to_right`: this pixel is its diagonal neighbour on the left) and from its left
    /// neighbour (`to_left`), and its packed offset moved by one row. The frame offers nothing.
    straight: Vec<i32>,
    to_right: Vec<i32>,
    to_left: Vec<i32>,
    moved: Vec<i32>,
}

/// A row operation in two copies: `$name` runs `$lanes` (a method marked `#[inline(always)]`)
/// compiled for AVX2 (`$avx2`) when the rows were made for it, and for the build's target otherwise.
macro_rules! dispatched {
    ($(#[$doc:meta])* fn $name:ident, $avx2:ident => $lanes:ident(&mut self $(, $arg:ident: $ty:ty)*);) => {
        $(#[$doc])*
        #[allow(unsafe_code)]
        fn $name(&mut self $(, $arg: $ty)*) {
            #[cfg(target_arch = "x86_64")]
            if self.vectors == Vectors::Avx2 {
                // SAFETY: `Rows::new` makes rows for AVX2 only on a CPU that has it.
                return unsafe { self.$avx2($($arg),*) };
            }
            self.$lanes::<i32x8>($($arg),*)
        }

        /// On AVX2 registers, whose operations need this function's AVX2 code.
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        fn $avx2(&mut self $(, $arg: $ty)*) {
            self.$lanes::<super::lanes::Avx2>($($arg),*)
        }
    };
}

impl Rows {
    fn new(width: usize, vectors: Vectors) -> Self {
        assert!(vectors == Vectors::Baseline || Vectors::avx2_available(), "this CPU has no AVX2");
        let chunks = width.div_ceil(LANES);
        let padded = |value: i32| vec![value; chunks * LANES + 2];
        Self {
            vectors,
            width,
            chunks,
            step: 1,
            class: padded(0),
            class_done: padded(0),
            class_next: padded(0),
            distance: padded(NO_TARGET),
            slope: padded(1),
            offset: padded(0),
            straight: padded(REFUSED),
            to_right: padded(REFUSED),
            to_left: padded(REFUSED),
            moved: padded(0),
        }
    }

    dispatched! {
        /// Seeds and propagates one forward row (left in `offset`, and stored into `out` if given)
        /// and hands it on to the next row.
        fn forward_row, forward_row_avx2 => forward_row_lanes(&mut self, out: Option<&mut [i32]>);
    }

    #[inline(always)]
    fn forward_row_lanes<V: Lanes>(&mut self, out: Option<&mut [i32]>) {
        self.seed_and_take_vertical::<V>();
        self.sweep_right::<V>();
        self.sweep_left_and_offer::<V>(out.map_or(Sink::Nothing, Sink::Offsets));
    }

    dispatched! {
        /// Propagates one backward row from its forward offsets and hands it on to the next row.
        fn backward_row, backward_row_avx2 => backward_row_lanes(&mut self, forward: &[i32]);
    }

    #[inline(always)]
    fn backward_row_lanes<V: Lanes>(&mut self, forward: &[i32]) {
        self.load_and_take_vertical::<V>(forward);
        self.sweep_right::<V>();
        self.sweep_left_and_offer::<V>(Sink::Nothing);
    }

    dispatched! {
        /// [`Self::backward_row`] from the forward offsets in `row`, whose field it writes over them.
        fn backward_field_row, backward_field_row_avx2 => backward_field_row_lanes(&mut self, row: &mut [i32]);
    }

    #[inline(always)]
    fn backward_field_row_lanes<V: Lanes>(&mut self, row: &mut [i32]) {
        self.load_and_take_vertical::<V>(row);
        self.sweep_right::<V>();
        self.sweep_left_and_offer::<V>(Sink::Field(row));
    }

    /// The finished row's packed offsets.
    fn row_offsets(&self) -> &[i32] {
        &self.offset[1..][..self.width]
    }

    /// Whether the finished row `y` equals `stored`, which it replaces if not; then moves on.
    fn keep_or_replace(&mut self, stored: &mut [i32], mask: &Mask, y: usize) -> bool {
        let same = self.row_offsets() == stored;
        if !same {
            stored.copy_from_slice(self.row_offsets());
        }
        self.finish_row(mask, y);
        same
    }

    /// Moves on from the finished row `y` (already handed on) to the next one. Dispatched as
    /// the row kernels are, so that the class row is widened with AVX2 where the rows run on it.
    #[allow(unsafe_code)]
    fn finish_row(&mut self, mask: &Mask, y: usize) {
        #[cfg(target_arch = "x86_64")]
        if self.vectors == Vectors::Avx2 {
            // SAFETY: `Rows::new` makes rows for AVX2 only on a CPU that has it.
            return unsafe { self.finish_row_avx2(mask, y) };
        }
        self.advance(mask, y as isize + 2 * self.step);
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn finish_row_avx2(&mut self, mask: &Mask, y: usize) {
        self.advance(mask, y as isize + 2 * self.step);
    }

    #[inline(always)]
    fn load_class(target: &mut [i32], mask: &Mask, y: isize) {
        let width = mask.width;
        if (0..mask.height as isize).contains(&y) {
            let y = y as usize;
            for (out, &inside) in target[1..][..width].iter_mut().zip(&mask.inside[y * width..][..width]) {
                *out = -i32::from(inside);
            }
        } else {
            target.fill(0);
        }
    }

    /// Prepares row `first` of a pass walking by `step` rows: the finished row is the frame.
    fn start(&mut self, mask: &Mask, first: isize, step: isize) {
        self.step = step;
        for offered in [&mut self.straight, &mut self.to_right, &mut self.to_left] {
            offered.fill(REFUSED);
        }
        self.moved.fill(0);
        Self::load_class(&mut self.class_done, mask, first - step);
        Self::load_class(&mut self.class, mask, first);
        Self::load_class(&mut self.class_next, mask, first + step);
    }

    /// Moves on by one row; `incoming` is the new "next" row.
    #[inline(always)]
    fn advance(&mut self, mask: &Mask, incoming: isize) {
        std::mem::swap(&mut self.class_done, &mut self.class);
        std::mem::swap(&mut self.class, &mut self.class_next);
        Self::load_class(&mut self.class_next, mask, incoming);
        // The row after it, so that it is in cache when it comes (the hardware prefetchers stop
        // at every 4 KiB page, and a row of the mask is one).
        let after = incoming + self.step;
        if (0..mask.height as isize).contains(&after) {
            prefetch(mask.inside[after as usize * mask.width..].as_ptr(), mask.width);
        }
    }

    /// Forward rows: seeds (the first of up, left, right, down of the other class; the frame is
    /// outside), then the three neighbours of the finished row.
    #[inline(always)]
    fn seed_and_take_vertical<V: Lanes>(&mut self) {
        let n = self.width.div_ceil(V::WIDTH);
        let (here, left, right) =
            (steps::<V>(&self.class, 1, n), steps::<V>(&self.class, 0, n), steps::<V>(&self.class, 2, n));
        let (up, down) = (steps::<V>(&self.class_done, 1, n), steps::<V>(&self.class_next, 1, n));
        let finished =
            Finished::<V>::new(&self.class_done, &self.to_right, &self.straight, &self.to_left, &self.moved, n);
        let mut current = Current::<V>::new(&mut self.distance, &mut self.offset, &mut self.slope, n);
        for at in 0..n {
            let here_class = V::from_array(here[at]);
            let up = V::from_array(up[at]) ^ here_class;
            let left = V::from_array(left[at]) ^ here_class;
            let right = V::from_array(right[at]) ^ here_class;
            let down = V::from_array(down[at]) ^ here_class;
            // Each is 0 or -1 (differs); later selects take precedence.
            let mut packed = down & V::splat(ROW);
            packed = right.select(V::splat(1), packed);
            packed = left.select(V::splat(-1), packed);
            packed = up.select(V::splat(-ROW), packed);
            let seeded = up | left | right | down;
            let own = seeded.select(V::splat(BIAS), V::splat(NO_TARGET));
            current.set(at, finished.take_vertical(at, here_class, own, packed));
        }
    }

    /// Backward rows: the forward state (`forward`, read in place but for a last partial vector
    /// step, copied into `offset`), then the three neighbours of the finished row.
    #[inline(always)]
    fn load_and_take_vertical<V: Lanes>(&mut self, forward: &[i32]) {
        let (width, n) = (self.width, self.width.div_ceil(V::WIDTH));
        let whole = V::view(&forward[..width]);
        let full = whole.len();
        self.offset[1 + full * V::WIDTH..][..width - full * V::WIDTH].copy_from_slice(&forward[full * V::WIDTH..width]);
        let here = steps::<V>(&self.class, 1, n);
        let finished =
            Finished::<V>::new(&self.class_done, &self.to_right, &self.straight, &self.to_left, &self.moved, n);
        let mut current = Current::<V>::new(&mut self.distance, &mut self.offset, &mut self.slope, n);
        for (at, (&packed, &here)) in whole.iter().zip(here).enumerate() {
            let packed = V::from_array(packed);
            current.set(at, finished.take_vertical(at, V::from_array(here), own_distance(packed), packed));
        }
        // The last, partial step, from the copy in `offset`.
        for (at, &here) in here.iter().enumerate().skip(full) {
            let packed = V::from_array(current.offset[at]);
            current.set(at, finished.take_vertical(at, V::from_array(here), own_distance(packed), packed));
        }
    }

    /// Left to right, in place: a pixel inherits its left neighbour's target, shifted by one
    /// pixel, when that is nearer than its own. [`Self::sweep_left_and_offer`] then does the same
    /// right to left.
    ///
    /// Most pixels inherit nothing, so each sweep first tests a whole vector step at once against
    /// its neighbours as they stand and runs the serial loop only over steps where some pixel
    /// would inherit. Skipping is exact: the neighbour outside the step is already final, and if
    /// no pixel of the step inherits from its current neighbour, none of them changes.
    #[inline(always)]
    fn sweep_right<V: Lanes>(&mut self) {
        let (width, n) = (self.width, self.chunks);
        // The target of pixel x - 1 seen from x: d2 - 2 dx + 1, i.e. plus the slope.
        for chunk in 0..n {
            let at = chunk * LANES;
            let (left, left_slope) = (load::<V>(&self.distance, at), load::<V>(&self.slope, at));
            if !(left + left_slope).simd_lt(load(&self.distance, at + 1)).any() {
                continue;
            }
            // Pixels `first..end` of the row and the one before them (pixel 0 has only the frame
            // on its left).
            let (first, end) = (at.max(1), (at + LANES).min(width));
            if end <= first {
                continue;
            }
            let span = first..end + 1;
            let (distance, slope, offset) =
                (&mut self.distance[span.clone()], &mut self.slope[span.clone()], &mut self.offset[span]);
            let (mut best, mut slope_here, mut packed) = (distance[0], slope[0], offset[0]);
            for ((distance, slope), offset) in distance[1..].iter_mut().zip(&mut slope[1..]).zip(&mut offset[1..]) {
                let candidate = best.wrapping_add(slope_here);
                if candidate < *distance {
                    best = candidate;
                    slope_here += 2;
                    packed -= 1;
                    (*distance, *slope, *offset) = (best, slope_here, packed);
                } else {
                    (best, slope_here, packed) = (*distance, *slope, *offset);
                }
            }
        }
    }

    /// Right to left, as [`Self::sweep_right`]; each vector step, once final, is turned at once
    /// (still in cache) into what it offers the next row, `step` rows further on, and into `sink`.
    /// Then restores the frame.
    #[inline(always)]
    fn sweep_left_and_offer<V: Lanes>(&mut self, sink: Sink<'_>) {
        debug_assert_eq!(V::WIDTH, LANES);
        let (width, n) = (self.width, self.chunks);
        // Seen from a pixel of the next row, the target is `step` rows nearer: dy + s with
        // s = -step, so d2 grows by 2 s dy + 1.
        let flip = V::splat(if self.step > 0 { -1 } else { 0 });
        let moved_by = V::splat(-(self.step as i32) * ROW);
        let (straight, to_right, to_left, moved, class) = (
            steps_mut::<V>(&mut self.straight, 1, n),
            steps_mut::<V>(&mut self.to_right, 1, n),
            steps_mut::<V>(&mut self.to_left, 1, n),
            steps_mut::<V>(&mut self.moved, 1, n),
            steps::<V>(&self.class, 1, n),
        );
        // The sink's whole vector steps, and the rest of the row.
        let (field, out) = match sink {
            Sink::Nothing => (false, &mut [][..]),
            Sink::Offsets(out) => (false, out),
            Sink::Field(out) => (true, out),
        };
        let sinking = !out.is_empty();
        let out = &mut out[..if sinking { width } else { 0 }];
        let (whole, rest) = out.split_at_mut(out.len() / V::WIDTH * V::WIDTH);
        let whole = V::view_mut(whole);
        // The target of pixel x + 1 seen from x: d2 + 2 dx + 1 = d2 + 2 - slope.
        for chunk in (0..n).rev() {
            let at = chunk * LANES;
            let (right, right_slope) = (load::<V>(&self.distance, at + 2), load::<V>(&self.slope, at + 2));
            let rise = V::splat(2) - right_slope;
            // Pixels `at..end` of the row and the one after them.
            let end = (at + LANES).min(width - 1);
            if (right + rise).simd_lt(load(&self.distance, at + 1)).any() && end > at {
                let span = at + 1..end + 2;
                let (distance, slope, offset) =
                    (&mut self.distance[span.clone()], &mut self.slope[span.clone()], &mut self.offset[span]);
                let last = end - at;
                let (mut best, mut rise, mut packed) = (distance[last], 2 - slope[last], offset[last]);
                let pixels = distance[..last].iter_mut().zip(&mut slope[..last]).zip(&mut offset[..last]);
                for ((distance, slope), offset) in pixels.rev() {
                    let candidate = best.wrapping_add(rise);
                    if candidate < *distance {
                        best = candidate;
                        rise += 2;
                        packed += 1;
                        (*distance, *slope, *offset) = (best, 2 - rise, packed);
                    } else {
                        (best, rise, packed) = (*distance, 2 - *slope, *offset);
                    }
                }
            }
            // Pixels `at..at + LANES` are final.
            let (distance, slope, packed) =
                (load::<V>(&self.distance, at + 1), load::<V>(&self.slope, at + 1), load::<V>(&self.offset, at + 1));
            let twice_dy = offset_y(packed).shift_left(1);
            let vertical = distance + ((twice_dy ^ flip) - flip) + V::splat(1);
            straight[chunk] = vertical.to_array();
            // Seen from the right neighbour the target is one further left: + (1 - 2 dx).
            to_right[chunk] = (vertical + slope).to_array();
            to_left[chunk] = (vertical + V::splat(2) - slope).to_array();
            moved[chunk] = (packed + moved_by).to_array();
            if !sinking {
                continue;
            }
            let value = if field { field_bits(distance, V::from_array(class[chunk])) } else { packed };
            if let Some(lanes) = whole.get_mut(chunk) {
                *lanes = value.to_array();
            } else {
                rest.copy_from_slice(&value.to_array().as_ref()[..rest.len()]);
            }
        }
        // Whole vector steps ran past the row's end: the frame offers nothing.
        let frame = self.width + 1;
        for offered in [&mut self.straight, &mut self.to_right, &mut self.to_left] {
            offered[frame..].fill(REFUSED);
        }
        self.moved[frame..].fill(0);
    }

    dispatched! {
        /// The field of the finished backward row: the same bits as [`signed_distance`] gives.
        fn write_field, write_field_avx2 => write_field_lanes(&mut self, out: &mut [f32]);
    }

    #[inline(always)]
    fn write_field_lanes<V: Lanes>(&mut self, out: &mut [f32]) {
        let n = self.width.div_ceil(V::WIDTH);
        let (distance, class) = (steps::<V>(&self.distance, 1, n), steps::<V>(&self.class, 1, n));
        let row = bytemuck::cast_slice_mut::<f32, i32>(&mut out[..self.width]);
        // Whole vector steps, then the last, partial one (only when a value spans several
        // pixels) through a full-width copy; no closure, whose body would miss the AVX2 code.
        let whole = V::view_mut(row);
        let full = whole.len();
        for ((lanes, &distance), &class) in whole.iter_mut().zip(distance).zip(class) {
            *lanes = field_bits(V::from_array(distance), V::from_array(class)).to_array();
        }
        let rest = &mut row[full * V::WIDTH..];
        if !rest.is_empty() {
            let computed = field_bits(V::from_array(distance[full]), V::from_array(class[full])).to_array();
            rest.copy_from_slice(&computed.as_ref()[..rest.len()]);
        }
        debug_assert!(out.iter().zip(&self.distance[1..]).zip(&self.class[1..]).all(|((&value, &stored), &class)| {
            value.to_bits() == signed_distance(class != 0, (stored.wrapping_sub(BIAS) + 1) as f32).to_bits()
        }));
    }
}

/// The finished row, seen from the row being computed, as values aligned with it: `*_left` is
/// what each pixel's diagonal neighbour on the left offers, and so on.
struct Finished<'a, V: Lanes> {
    class_left: &'a [V::Array],
    class_right: &'a [V::Array],
    from_left: &'a [V::Array],
    from_middle: &'a [V::Array],
    from_right: &'a [V::Array],
    moved_left: &'a [V::Array],
    moved_middle: &'a [V::Array],
    moved_right: &'a [V::Array],
}

impl<'a, V: Lanes> Finished<'a, V> {
    #[inline(always)]
    fn new(
        class_done: &'a [i32],
        to_right: &'a [i32],
        straight: &'a [i32],
        to_left: &'a [i32],
        moved: &'a [i32],
        n: usize,
    ) -> Self {
        Self {
            class_left: steps::<V>(class_done, 0, n),
            class_right: steps::<V>(class_done, 2, n),
            from_left: steps::<V>(to_right, 0, n),
            from_middle: steps::<V>(straight, 1, n),
            from_right: steps::<V>(to_left, 2, n),
            moved_left: steps::<V>(moved, 0, n),
            moved_middle: steps::<V>(moved, 1, n),
            moved_right: steps::<V>(moved, 2, n),
        }
    }

    /// Best of a pixel's own state and what the three neighbours of the finished row offer, in
    /// the order own, left, middle, right (the first of equals is kept): distance and packed offset.
    #[inline(always)]
    fn take_vertical(&self, at: usize, here: V, own: V, own_packed: V) -> (V, V) {
        // A diagonal neighbour of the other class is refused (all bits set: larger than every
        // stored distance). A straight one needs no test: see the module comment.
        let left = V::from_array(self.from_left[at]) | (V::from_array(self.class_left[at]) ^ here);
        let middle = V::from_array(self.from_middle[at]);
        let right = V::from_array(self.from_right[at]) | (V::from_array(self.class_right[at]) ^ here);
        let better = left.simd_lt(own);
        let best = better.select(left, own);
        let packed = better.select(V::from_array(self.moved_left[at]) - V::splat(1), own_packed);
        let better = middle.simd_lt(best);
        let best = better.select(middle, best);
        let packed = better.select(V::from_array(self.moved_middle[at]), packed);
        let better = right.simd_lt(best);
        (better.select(right, best), better.select(V::from_array(self.moved_right[at]) + V::splat(1), packed))
    }
}

/// The row being computed, as values.
struct Current<'a, V: Lanes> {
    distance: &'a mut [V::Array],
    offset: &'a mut [V::Array],
    slope: &'a mut [V::Array],
}

impl<'a, V: Lanes> Current<'a, V> {
    #[inline(always)]
    fn new(distance: &'a mut [i32], offset: &'a mut [i32], slope: &'a mut [i32], n: usize) -> Self {
        Self {
            distance: steps_mut::<V>(distance, 1, n),
            offset: steps_mut::<V>(offset, 1, n),
            slope: steps_mut::<V>(slope, 1, n),
        }
    }

    /// Stores distances and offsets, and the slopes `1 - 2 dx` the sweeps use.
    #[inline(always)]
    fn set(&mut self, at: usize, (distance, packed): (V, V)) {
        self.distance[at] = distance.to_array();
        self.offset[at] = packed.to_array();
        self.slope[at] = (V::splat(1) - offset_x(packed).shift_left(1)).to_array();
    }
}

/// The field of [`signed_field`] handed on row by row instead of kept: `finished(y, row)` gets
/// each row's values (the same bits), bottom row first, as the backward pass finishes it. So a
/// caller that only encodes the field needs no image-sized float array; `offsets` (at least
/// `width * height` values, any contents) holds the forward pass's offsets, in memory the caller
/// chooses. One band, on this thread: what [`signed_field`] runs below three threads.
pub fn for_each_field_row(mask: &Mask, offsets: &mut [i32], mut finished: impl FnMut(usize, &[f32])) {
    let (width, height) = (mask.width, mask.height);
    assert!(width <= super::settings::MAX_SIDE as usize && height <= super::settings::MAX_SIDE as usize);
    let mut row_field = vec![empty_mask_value(width, height); width];
    if !mask.inside.contains(&true) {
        (0..height).rev().for_each(|y| finished(y, &row_field));
        return;
    }
    let offsets = &mut offsets[..width * height];
    let mut rows = Rows::new(width, Vectors::best());
    forward_pass(&mut rows, mask, offsets);
    rows.start(mask, height as isize - 1, -1);
    for (y, forward_row) in offsets.chunks_exact(width).enumerate().rev() {
        prefetch_row_above(offsets.as_ptr(), y, width);
        rows.backward_row(forward_row);
        rows.write_field(&mut row_field);
        finished(y, &row_field);
        rows.finish_row(mask, y);
    }
}
