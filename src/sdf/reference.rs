//! Brute-force twins of the transforms: every pixel against every pixel of the other class (and
//! the frame), O(n^2). The definition the fast transforms are tested against; small masks only.

use super::{Field, empty_mask_value, signed_distance};
use crate::mask::Mask;

/// The signed field of `mask` by exhaustive search, in the crate's convention.
pub fn signed_field_reference(mask: &Mask) -> Field {
    let (width, height) = (mask.width as i64, mask.height as i64);
    if mask.inside_count() == 0 {
        return Field {
            width: mask.width,
            height: mask.height,
            values: vec![empty_mask_value(mask.width, mask.height); mask.width * mask.height],
        };
    }
    let mut values = Vec::with_capacity(mask.width * mask.height);
    for y in 0..height {
        for x in 0..width {
            let inside = mask.at(x as usize, y as usize);
            let mut best = i64::MAX;
            // The frame (x or y = -1, width, height) is outside: a target of inside pixels only.
            for target_y in -1..=height {
                for target_x in -1..=width {
                    let in_image = (0..width).contains(&target_x) && (0..height).contains(&target_y);
                    let target_inside = in_image && mask.at(target_x as usize, target_y as usize);
                    if target_inside != inside && (in_image || inside) {
                        best = best.min((target_x - x).pow(2) + (target_y - y).pow(2));
                    }
                }
            }
            values.push(signed_distance(inside, best as f32));
        }
    }
    Field { width: mask.width, height: mask.height, values }
}
