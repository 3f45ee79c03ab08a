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
//! Per row, the three neighbours of the previous row are tested in a loop the compiler
//! vectorises; then the two horizontal sweeps run as two independent dependency chains in one loop
//! (left to right and right to left over the same candidates) and are merged, which halves the
//! serial latency of the published "forward row, then reverse row" order and can only add
//! candidates. The forward state is written once; the backward pass turns it into the signed field
//! in place, so the transform needs the mask plus 4 bytes a pixel.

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
    let mut state = vec![0u32; width * height];
    let mut rows = Rows::new(width);

    // Forward pass: top to bottom; the row above the image is the frame (no targets).
    rows.neighbour.clear_to_frame();
    for y in 0..height {
        rows.load_classes(mask, y);
        rows.seed();
        rows.take_vertical(-1);
        rows.sweep_horizontally();
        let out = &mut state[y * width..(y + 1) * width];
        for (x, packed) in out.iter_mut().enumerate() {
            *packed = pack(rows.merged.dx[x], rows.merged.dy[x]);
        }
        rows.merged_becomes_neighbour();
    }

    // Backward pass: bottom to top, from the forward state; writes the field over it.
    rows.neighbour.clear_to_frame();
    for y in (0..height).rev() {
        rows.load_classes(mask, y);
        let row = &mut state[y * width..(y + 1) * width];
        for (x, &packed) in row.iter().enumerate() {
            let (dx, dy) = unpack(packed);
            rows.own.set(x, dx, dy);
        }
        rows.take_vertical(1);
        rows.sweep_horizontally();
        for (x, out) in row.iter_mut().enumerate() {
            let inside = rows.class[x + 1] == 1;
            *out = signed_distance(inside, rows.merged.d2[x] as f32).to_bits();
        }
        rows.merged_becomes_neighbour();
    }
    // Same size and alignment: this reuses the allocation.
    let values = state.into_iter().map(f32::from_bits).collect();
    Field { width, height, values }
}

fn pack(dx: i32, dy: i32) -> u32 {
    u32::from(dx as i16 as u16) | (u32::from(dy as i16 as u16) << 16)
}

fn unpack(packed: u32) -> (i32, i32) {
    (i32::from(packed as u16 as i16), i32::from((packed >> 16) as u16 as i16))
}

/// Offsets and squared lengths of one row, structure of arrays so loops vectorise.
#[derive(Debug)]
struct Offsets {
    dx: Vec<i32>,
    dy: Vec<i32>,
    d2: Vec<i32>,
}

impl Offsets {
    fn new(len: usize) -> Self {
        Self { dx: vec![0; len], dy: vec![NO_TARGET_DY; len], d2: vec![NO_TARGET_D2; len] }
    }

    fn set(&mut self, x: usize, dx: i32, dy: i32) {
        self.dx[x] = dx;
        self.dy[x] = dy;
        // Unpacking keeps "no target" as (0, -32768), whose square is NO_TARGET_D2.
        self.d2[x] = dx * dx + dy * dy;
    }
}

/// The finished row next to the one being computed, padded by one frame pixel on each side.
#[derive(Debug)]
struct Neighbour {
    offsets: Offsets,
    /// Class of each pixel (0 outside, 1 inside), or [`NO_TARGET_TAG`].
    tag: Vec<i32>,
}

impl Neighbour {
    fn clear_to_frame(&mut self) {
        self.offsets.dx.fill(0);
        self.offsets.dy.fill(NO_TARGET_DY);
        self.offsets.d2.fill(NO_TARGET_D2);
        self.tag.fill(NO_TARGET_TAG);
    }
}

/// Per-row working buffers; every image-sized array lives outside.
#[derive(Debug)]
struct Rows {
    width: usize,
    /// Classes of the previous, current and next rows, padded with the frame (outside, 0).
    class_up: Vec<i32>,
    class: Vec<i32>,
    class_down: Vec<i32>,
    /// The pixel's own state entering the row (seed, or the forward result).
    own: Offsets,
    neighbour: Neighbour,
    vertical: Offsets,
    left: Offsets,
    right: Offsets,
    merged: Offsets,
    penalty_left: Vec<i32>,
    penalty_right: Vec<i32>,
}

impl Rows {
    fn new(width: usize) -> Self {
        Self {
            width,
            class_up: vec![0; width + 2],
            class: vec![0; width + 2],
            class_down: vec![0; width + 2],
            own: Offsets::new(width),
            neighbour: Neighbour { offsets: Offsets::new(width + 2), tag: vec![NO_TARGET_TAG; width + 2] },
            vertical: Offsets::new(width),
            left: Offsets::new(width),
            right: Offsets::new(width),
            merged: Offsets::new(width),
            penalty_left: vec![CLASS_CHANGE_PENALTY; width],
            penalty_right: vec![CLASS_CHANGE_PENALTY; width],
        }
    }

    fn load_classes(&mut self, mask: &Mask, y: usize) {
        let width = self.width;
        let row = |y: usize| &mask.inside[y * width..(y + 1) * width];
        let fill = |target: &mut [i32], source: Option<&[bool]>| match source {
            Some(source) => {
                for (out, &inside) in target[1..=width].iter_mut().zip(source) {
                    *out = i32::from(inside);
                }
            }
            None => target.fill(0),
        };
        fill(&mut self.class_up, y.checked_sub(1).map(row));
        fill(&mut self.class, Some(row(y)));
        fill(&mut self.class_down, (y + 1 < mask.height).then(|| row(y + 1)));
        let class = &self.class[..width + 2];
        for x in 0..width {
            let here = class[x + 1];
            self.penalty_left[x] = if x > 0 && class[x] == here { 1 } else { CLASS_CHANGE_PENALTY };
            self.penalty_right[x] = if x + 1 < width && class[x + 2] == here { 1 } else { CLASS_CHANGE_PENALTY };
        }
    }

    /// Pixels with a 4-neighbour of the other class start with that neighbour as their target
    /// (the frame is outside, so inside pixels on the border see it). Order: up, left, right, down.
    fn seed(&mut self) {
        let width = self.width;
        let (up, class, down) = (&self.class_up[..width + 2], &self.class[..width + 2], &self.class_down[..width + 2]);
        for x in 0..width {
            let here = class[x + 1];
            let (dx, dy) = if up[x + 1] != here {
                (0, -1)
            } else if class[x] != here {
                (-1, 0)
            } else if class[x + 2] != here {
                (1, 0)
            } else if down[x + 1] != here {
                (0, 1)
            } else {
                (0, NO_TARGET_DY)
            };
            self.own.set(x, dx, dy);
        }
    }

    /// Best of the pixel's own state and the three neighbours of the finished row, which lies
    /// `row_step` rows away (-1 above, +1 below). Each neighbour's target is offset by
    /// (neighbour - pixel); neighbours of the other class or without a target are refused.
    fn take_vertical(&mut self, row_step: i32) {
        let width = self.width;
        let Rows { class, own, neighbour, vertical, .. } = self;
        let class = &class[1..=width];
        let (own_dx, own_dy, own_d2) = (&own.dx[..width], &own.dy[..width], &own.d2[..width]);
        let (n_dx, n_dy, n_tag) =
            (&neighbour.offsets.dx[..width + 2], &neighbour.offsets.dy[..width + 2], &neighbour.tag[..width + 2]);
        let (v_dx, v_dy, v_d2) = (&mut vertical.dx[..width], &mut vertical.dy[..width], &mut vertical.d2[..width]);
        for x in 0..width {
            let here = class[x];
            let mut best_dx = own_dx[x];
            let mut best_dy = own_dy[x];
            let mut best_d2 = own_d2[x];
            for column in 0..3 {
                let j = x + column;
                let dx = n_dx[j] + column as i32 - 1;
                let dy = n_dy[j] + row_step;
                let d2 = if n_tag[j] == here { dx * dx + dy * dy } else { REFUSED_D2 };
                if d2 < best_d2 {
                    best_dx = dx;
                    best_dy = dy;
                    best_d2 = d2;
                }
            }
            v_dx[x] = best_dx;
            v_dy[x] = best_dy;
            v_d2[x] = best_d2;
        }
    }

    /// The two horizontal sweeps over the vertical result, as independent chains, then merged.
    fn sweep_horizontally(&mut self) {
        let width = self.width;
        let Rows { vertical, left, right, merged, penalty_left, penalty_right, .. } = self;
        let (v_dx, v_dy, v_d2) = (&vertical.dx[..width], &vertical.dy[..width], &vertical.d2[..width]);
        let (pen_l, pen_r) = (&penalty_left[..width], &penalty_right[..width]);
        let (l_dx, l_dy, l_d2) = (&mut left.dx[..width], &mut left.dy[..width], &mut left.d2[..width]);
        let (r_dx, r_dy, r_d2) = (&mut right.dx[..width], &mut right.dy[..width], &mut right.d2[..width]);
        let (mut ldx, mut ldy, mut ld2) = (0, NO_TARGET_DY, NO_TARGET_D2);
        let (mut rdx, mut rdy, mut rd2) = (0, NO_TARGET_DY, NO_TARGET_D2);
        for i in 0..width {
            // Left to right: the target of x - 1 seen from x is offset by (-1, 0).
            let x = i;
            let candidate = ld2 - 2 * ldx + pen_l[x];
            if candidate < v_d2[x] {
                ldx -= 1;
                ld2 = candidate;
            } else {
                (ldx, ldy, ld2) = (v_dx[x], v_dy[x], v_d2[x]);
            }
            l_dx[x] = ldx;
            l_dy[x] = ldy;
            l_d2[x] = ld2;
            // Right to left: the target of x + 1 seen from x is offset by (+1, 0).
            let x = width - 1 - i;
            let candidate = rd2 + 2 * rdx + pen_r[x];
            if candidate < v_d2[x] {
                rdx += 1;
                rd2 = candidate;
            } else {
                (rdx, rdy, rd2) = (v_dx[x], v_dy[x], v_d2[x]);
            }
            r_dx[x] = rdx;
            r_dy[x] = rdy;
            r_d2[x] = rd2;
        }
        let (m_dx, m_dy, m_d2) = (&mut merged.dx[..width], &mut merged.dy[..width], &mut merged.d2[..width]);
        for x in 0..width {
            let take_left = l_d2[x] <= r_d2[x];
            m_dx[x] = if take_left { l_dx[x] } else { r_dx[x] };
            m_dy[x] = if take_left { l_dy[x] } else { r_dy[x] };
            m_d2[x] = if take_left { l_d2[x] } else { r_d2[x] };
        }
    }

    fn merged_becomes_neighbour(&mut self) {
        let width = self.width;
        let Rows { merged, neighbour, class, .. } = self;
        neighbour.offsets.dx[1..=width].copy_from_slice(&merged.dx);
        neighbour.offsets.dy[1..=width].copy_from_slice(&merged.dy);
        neighbour.offsets.d2[1..=width].copy_from_slice(&merged.d2);
        for x in 0..width {
            neighbour.tag[x + 1] = if merged.d2[x] == NO_TARGET_D2 { NO_TARGET_TAG } else { class[x + 1] };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn offsets_pack_into_sixteen_bits_each() {
        for (dx, dy) in [(0, 0), (-1, 1), (16384, -16384), (0, NO_TARGET_DY), (-16385, 123)] {
            assert_eq!(unpack(pack(dx, dy)), (dx, dy));
        }
    }
}
