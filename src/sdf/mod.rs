//! Signed distance fields from masks (docs/techniques.md §1): the transforms, resampling, mip chains, the
//! 8-bit encoding, and [`convert()`], the one entry point `sprig sdf` and the asset graph call.
//!
//! Convention (also in the README and the sidecar, [`sprig_runtime::format::sdf`]): the edge lies
//! halfway between the centres of pixels of different classes. An inside pixel holds its Euclidean
//! distance to the nearest outside pixel centre minus 0.5; an outside pixel holds minus (its distance
//! to the nearest inside pixel centre minus 0.5). Positive inside, in pixels. Beyond the image border
//! counts as outside, so a full mask is a well-defined field; a mask with no inside pixel holds
//! [`empty_mask_value`] everywhere.

pub mod convert;
pub mod dead_reckoning;
pub mod exact;
pub mod lanes;
pub mod quantize;
pub mod reference;
pub mod resample;
pub mod settings;
pub mod shapes;
pub mod subpixel;

pub use convert::{
    Conversion, ConvertedFile, OutputKind, OutputRequest, PartSink, SDF_STAGE_VERSION, convert, convert_streaming,
    source_field,
};
pub use settings::{MAX_SIDE, Method, SdfSettings, SettingError};

use crate::mask::Mask;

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

/// The field value of a pixel whose nearest pixel of the other class is `squared` (an integer)
/// away. Every transform goes through this one function, so equal distances give equal bits.
#[inline]
pub fn signed_distance(inside: bool, squared: f32) -> f32 {
    let distance = squared.sqrt() - 0.5;
    if inside { distance } else { -distance }
}

/// The signed field of a binary mask by `method`.
pub fn signed_field(mask: &Mask, method: Method) -> Field {
    match method {
        Method::DeadReckoning => dead_reckoning::signed_field(mask),
        Method::Exact => exact::signed_field(mask),
    }
}
