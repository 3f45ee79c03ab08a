//! Dead reckoning: G. Grevera, "The 'dead reckoning' signed distance transform", CVIU 95(3),
//! 317-333, 2004 (digest §1.5), with two changes measured in `shared/research/sdf-anchors.md` §1:
//!
//! - every row also propagates right to left in the forward pass and left to right in the
//!   backward pass (8SSEDT-style reverse row sweeps), which makes the 8-bit band exact;
//! - a candidate is accepted when its true squared distance (an exact integer) is smaller, instead
//!   of Grevera's chamfer increment `d(n) + δ < d(p)`, which brings the whole field within 0.1 px.
//!
//! What is propagated is the offset from each pixel to its nearest pixel of the other class (two
//! signed 16-bit integers, 4 bytes a pixel), as Grevera's nearest-point array; distances are
//! recomputed from it. Neighbours of the other class pass nothing on (their targets are pixels of
//! this pixel's own class). Seeds are pixels with a 4-neighbour of the other class, the frame
//! beyond the border counting as outside.
//!
//! Per row, the seeds and the three neighbours of the finished row are tested in a loop the
//! compiler vectorises; then the two horizontal sweeps run in place over the row, each as a loop
//! whose "inherit from the neighbour" branch is rarely taken (a neighbour's target, shifted, is
//! usually the one the pixel already holds), so the branch predicts well and the serial chain of
//! a sweep mostly dissolves. Row buffers are padded by one frame pixel and swapped, never copied.
//! The forward state (two i16 offsets) is written once and read once by the backward pass, which
//! writes the field: the transform needs the mask plus 8 bytes a pixel.

use super::{Field, empty_mask_value, signed_distance};
use crate::mask::Mask;

/// Offset (0, -32768) of a pixel that has no target yet: its squared length, 2^30, exceeds every
/// real one, and with dx = 0 neither horizontal sweep can turn it into a smaller candidate.
const NO_TARGET_DY: i32 = i16::MIN as i32;
const NO_TARGET_D2: i32 = 1 << 30;
/// Tag of a neighbour that passes nothing on (no target yet, or the frame).
const NO_TARGET_TAG: i32 = 2;
/// Squared distance of a candidate that must never win.
const REFUSED_D2: i32 = i32::MAX;
/// Added to a horizontal candidate that crosses a class change: larger than every real squared
/// distance (at most 2 * 16384^2 = 2^29) even after the `-2 dx` term, yet free of i32 overflow.
const CLASS_CHANGE_PENALTY: i32 = (1 << 29) + (1 << 17);

/// The signed field of `mask` (conventions in [`super`]). Sides must be at most
/// [`super::settings::MAX_SIDE`] so that offsets fit 16 bits; the conversion API checks this.
pub fn signed_field(mask: &Mask) -> Field {
    let (width, height) = (mask.width, mask.height);
    assert!(width <= super::settings::MAX_SIDE as usize && height <= super::settings::MAX_SIDE as usize);
    if mask.inside_count() == 0 {
        return Field { width, height, values: vec![empty_mask_value(width, height); width * height] };
    }
    let mut forward_dx = vec![0i16; width * height];
    let mut forward_dy = vec![0i16; width * height];
    let mut rows = Rows::new(width);

    // Forward pass, top to bottom; above the image is the frame (no targets).
    rows.start(mask, 0, 1);
    for y in 0..height {
        rows.seed_and_take_vertical(-1);
        rows.sweep_horizontally();
        let range = y * width..(y + 1) * width;
        for ((dx, dy), (&row_dx, &row_dy)) in forward_dx[range.clone()]
            .iter_mut()
            .zip(&mut forward_dy[range])
            .zip(rows.current.dx[1..=width].iter().zip(&rows.current.dy[1..=width]))
        {
            *dx = row_dx as i16;
            *dy = row_dy as i16;
        }
        rows.advance(mask, y as isize + 2, 1);
    }

    // Backward pass, bottom to top, from the forward state.
    let mut values = vec![0.0f32; width * height];
    rows.start(mask, height as isize - 1, -1);
    for y in (0..height).rev() {
        let range = y * width..(y + 1) * width;
        rows.take_vertical_over(&forward_dx[range.clone()], &forward_dy[range.clone()], 1);
        rows.sweep_horizontally();
        let (class, d2) = (&rows.class[1..=width], &rows.current.d2[1..=width]);
        for ((out, &class), &d2) in values[range].iter_mut().zip(class).zip(d2) {
            *out = signed_distance(class == 1, d2 as f32);
        }
        rows.advance(mask, y as isize - 2, -1);
    }
    Field { width, height, values }
}

/// Offsets to the target and their squared lengths for one row, padded by one frame pixel on
/// each side (index x + 1 is pixel x), structure of arrays so loops vectorise.
#[derive(Debug)]
struct Offsets {
    dx: Vec<i32>,
    dy: Vec<i32>,
    d2: Vec<i32>,
}

impl Offsets {
    fn new(width: usize) -> Self {
        Self { dx: vec![0; width + 2], dy: vec![NO_TARGET_DY; width + 2], d2: vec![NO_TARGET_D2; width + 2] }
    }

    fn clear(&mut self) {
        self.dx.fill(0);
        self.dy.fill(NO_TARGET_DY);
        self.d2.fill(NO_TARGET_D2);
    }
}

/// Per-row working state; every image-sized array lives outside.
#[derive(Debug)]
struct Rows {
    width: usize,
    /// Classes (0 outside, 1 inside) of the row being computed, the finished row next to it
    /// (`class_done`) and the row on its other side (`class_next`); padded with the frame, 0.
    class: Vec<i32>,
    class_done: Vec<i32>,
    class_next: Vec<i32>,
    /// The finished row's classes, or [`NO_TARGET_TAG`] where it holds no target: a neighbour
    /// passes its target on only when its tag equals the pixel's class.
    tag_done: Vec<i32>,
    /// 1 where a pixel and its left neighbour share a class, else the class-change penalty.
    penalty: Vec<i32>,
    /// The finished row and the row being computed; swapped after each row.
    done: Offsets,
    current: Offsets,
}

impl Rows {
    fn new(width: usize) -> Self {
        Self {
            width,
            class: vec![0; width + 2],
            class_done: vec![0; width + 2],
            class_next: vec![0; width + 2],
            tag_done: vec![NO_TARGET_TAG; width + 2],
            penalty: vec![CLASS_CHANGE_PENALTY; width + 2],
            done: Offsets::new(width),
            current: Offsets::new(width),
        }
    }

    fn load_class(target: &mut [i32], mask: &Mask, y: isize) {
        let width = mask.width;
        if (0..mask.height as isize).contains(&y) {
            let y = y as usize;
            for (out, &inside) in target[1..=width].iter_mut().zip(&mask.inside[y * width..(y + 1) * width]) {
                *out = i32::from(inside);
            }
        } else {
            target.fill(0);
        }
    }

    /// Prepares row `first` of a pass walking by `step` rows: the finished row is the frame.
    fn start(&mut self, mask: &Mask, first: isize, step: isize) {
        self.done.clear();
        self.tag_done.fill(NO_TARGET_TAG);
        Self::load_class(&mut self.class_done, mask, first - step);
        Self::load_class(&mut self.class, mask, first);
        Self::load_class(&mut self.class_next, mask, first + step);
        self.update_penalty();
    }

    /// Moves on by one row: the computed row becomes the finished one; `incoming` is the new
    /// "next" row.
    fn advance(&mut self, mask: &Mask, incoming: isize, _step: isize) {
        let width = self.width;
        let (tag, class, d2) =
            (&mut self.tag_done[1..][..width], &self.class[1..][..width], &self.current.d2[1..][..width]);
        for x in 0..width {
            tag[x] = if d2[x] == NO_TARGET_D2 { NO_TARGET_TAG } else { class[x] };
        }
        std::mem::swap(&mut self.done, &mut self.current);
        std::mem::swap(&mut self.class_done, &mut self.class);
        std::mem::swap(&mut self.class, &mut self.class_next);
        Self::load_class(&mut self.class_next, mask, incoming);
        self.update_penalty();
    }

    fn update_penalty(&mut self) {
        let width = self.width;
        let (class, penalty) = (&self.class[..width + 2], &mut self.penalty[..width + 2]);
        for j in 1..width + 2 {
            penalty[j] = if class[j] == class[j - 1] { 1 } else { CLASS_CHANGE_PENALTY };
        }
    }

    /// Forward rows: seeds (a 4-neighbour of the other class; the frame is outside), then the
    /// three neighbours of the finished row.
    fn seed_and_take_vertical(&mut self, row_step: i32) {
        let width = self.width;
        let Rows { class, class_done, class_next, current, .. } = self;
        let (class, up, down) = (&class[..width + 2], &class_done[..width + 2], &class_next[..width + 2]);
        let (own_dx, own_dy, own_d2) =
            (&mut current.dx[..width + 2], &mut current.dy[..width + 2], &mut current.d2[..width + 2]);
        for j in 1..=width {
            let here = class[j];
            let (up, left, right, down) = (up[j] != here, class[j - 1] != here, class[j + 1] != here, down[j] != here);
            // The first of up, left, right, down that is of the other class.
            own_dx[j] = if up {
                0
            } else if left {
                -1
            } else if right {
                1
            } else {
                0
            };
            own_dy[j] = if up {
                -1
            } else if left | right {
                0
            } else if down {
                1
            } else {
                NO_TARGET_DY
            };
            own_d2[j] = if up | left | right | down { 1 } else { NO_TARGET_D2 };
        }
        self.take_vertical(row_step);
    }

    /// Backward rows: the forward state, then the three neighbours of the finished row.
    fn take_vertical_over(&mut self, forward_dx: &[i16], forward_dy: &[i16], row_step: i32) {
        let width = self.width;
        let current = &mut self.current;
        let (own_dx, own_dy, own_d2) =
            (&mut current.dx[1..=width], &mut current.dy[1..=width], &mut current.d2[1..=width]);
        for x in 0..width {
            let (dx, dy) = (i32::from(forward_dx[x]), i32::from(forward_dy[x]));
            own_dx[x] = dx;
            own_dy[x] = dy;
            own_d2[x] = dx * dx + dy * dy;
        }
        self.take_vertical(row_step);
    }

    /// Best of each pixel's own state and the three neighbours of the finished row, which lies
    /// `row_step` rows away (-1 above, +1 below). A neighbour's target is offset by
    /// (neighbour - pixel); neighbours of the other class or without a target are refused.
    fn take_vertical(&mut self, row_step: i32) {
        let width = self.width;
        let Rows { class, tag_done, done, current, .. } = self;
        // Every slice is cut to exactly `width` elements, so the loop needs no bounds checks and
        // vectorises: pixel x sees neighbours x - 1, x, x + 1 at padded indices x, x + 1, x + 2.
        let here = &class[1..][..width];
        let (l_dx, l_dy, l_tag) = (&done.dx[..width], &done.dy[..width], &tag_done[..width]);
        let (m_dx, m_dy, m_tag) = (&done.dx[1..][..width], &done.dy[1..][..width], &tag_done[1..][..width]);
        let (r_dx, r_dy, r_tag) = (&done.dx[2..][..width], &done.dy[2..][..width], &tag_done[2..][..width]);
        let c_dx = &mut current.dx[1..][..width];
        let c_dy = &mut current.dy[1..][..width];
        let c_d2 = &mut current.d2[1..][..width];
        // A neighbour of another class or without a target (tag 2) is refused.
        for x in 0..width {
            let own = here[x];
            let (mut best_dx, mut best_dy, mut best_d2) = (c_dx[x], c_dy[x], c_d2[x]);
            let (dx, dy) = (l_dx[x] - 1, l_dy[x] + row_step);
            let d2 = if l_tag[x] == own { dx * dx + dy * dy } else { REFUSED_D2 };
            let better = d2 < best_d2;
            best_dx = if better { dx } else { best_dx };
            best_dy = if better { dy } else { best_dy };
            best_d2 = if better { d2 } else { best_d2 };
            let (dx, dy) = (m_dx[x], m_dy[x] + row_step);
            let d2 = if m_tag[x] == own { dx * dx + dy * dy } else { REFUSED_D2 };
            let better = d2 < best_d2;
            best_dx = if better { dx } else { best_dx };
            best_dy = if better { dy } else { best_dy };
            best_d2 = if better { d2 } else { best_d2 };
            let (dx, dy) = (r_dx[x] + 1, r_dy[x] + row_step);
            let d2 = if r_tag[x] == own { dx * dx + dy * dy } else { REFUSED_D2 };
            let better = d2 < best_d2;
            c_dx[x] = if better { dx } else { best_dx };
            c_dy[x] = if better { dy } else { best_dy };
            c_d2[x] = if better { d2 } else { best_d2 };
        }
    }

    /// Left to right, then right to left, in place: a pixel inherits its neighbour's target,
    /// shifted by one pixel, when that is nearer than its own.
    fn sweep_horizontally(&mut self) {
        let width = self.width;
        let Rows { penalty, current, .. } = self;
        let penalty = &penalty[..width + 2];
        let (c_dx, c_dy, c_d2) =
            (&mut current.dx[..width + 2], &mut current.dy[..width + 2], &mut current.d2[..width + 2]);
        // The target of pixel j - 1 seen from j is offset by (-1, 0): d2 - 2 dx + 1.
        let (mut dx, mut dy, mut d2) = (c_dx[1], c_dy[1], c_d2[1]);
        for j in 2..=width {
            let candidate = d2 - 2 * dx + penalty[j];
            if candidate < c_d2[j] {
                dx -= 1;
                d2 = candidate;
                c_dx[j] = dx;
                c_dy[j] = dy;
                c_d2[j] = d2;
            } else {
                (dx, dy, d2) = (c_dx[j], c_dy[j], c_d2[j]);
            }
        }
        // The target of pixel j + 1 seen from j is offset by (+1, 0): d2 + 2 dx + 1.
        let (mut dx, mut dy, mut d2) = (c_dx[width], c_dy[width], c_d2[width]);
        for j in (1..width).rev() {
            let candidate = d2 + 2 * dx + penalty[j + 1];
            if candidate < c_d2[j] {
                dx += 1;
                d2 = candidate;
                c_dx[j] = dx;
                c_dy[j] = dy;
                c_d2[j] = d2;
            } else {
                (dx, dy, d2) = (c_dx[j], c_dy[j], c_d2[j]);
            }
        }
    }
}
