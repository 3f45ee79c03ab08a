//! Signed distance fields from masks (digest §1): the transforms, and the field type they produce.
//!
//! Convention (also in the README and the sidecar, [`sprig_runtime::format::sdf`]): the edge lies
//! halfway between the centres of pixels of different classes. An inside pixel holds its Euclidean
//! distance to the nearest outside pixel centre minus 0.5; an outside pixel holds minus (its distance
//! to the nearest inside pixel centre minus 0.5). Positive inside, in pixels. Beyond the image border
//! counts as outside, so a full mask is a well-defined field; a mask with no inside pixel holds
//! [`empty_mask_value`] everywhere.

pub mod exact;

/// A signed distance field, row-major, top row first, in pixels, positive inside.
#[derive(Debug, Clone, PartialEq)]
pub struct Field {
    pub width: usize,
    pub height: usize,
    pub values: Vec<f32>,
}

impl Field {
    pub fn at(&self, x: usize, y: usize) -> f32 {
        self.values[y * self.width + x]
    }
}

/// The value of every pixel of a field whose mask has no inside pixel: farther outside than any
/// pixel of the image could be from anything inside it, and finite.
pub fn empty_mask_value(width: usize, height: usize) -> f32 {
    -((width + height) as f32)
}
