//! The formats of `build-out/`, shared by the pipeline (writer) and the runtime (reader).
//!
//! Conventions for every format here:
//! - Image space is pixels, x to the right, y down, origin at the top-left corner of the image;
//!   pixel (i, j) covers [i, i+1) x [j, j+1) and its centre is (i + 0.5, j + 0.5).
//! - Angles are radians, measured from +x towards +y; with y down that is clockwise on screen.
//! - Every file carries a `format` tag and a `format_version`; a reader refuses any other version.

pub mod build_manifest;
pub mod effects;
pub mod limits;
pub mod plant;
pub mod scene;
pub mod sdf;

use serde::{Deserialize, Serialize};

/// A content hash as written into build outputs: `blake3:` followed by 64 lowercase hex digits.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(transparent)]
pub struct ContentHash(pub String);

impl ContentHash {
    pub const PREFIX: &'static str = "blake3:";

    /// Builds the textual form from the 32 raw hash bytes.
    pub fn from_bytes(bytes: &[u8; 32]) -> Self {
        let mut text = String::with_capacity(Self::PREFIX.len() + 64);
        text.push_str(Self::PREFIX);
        for byte in bytes {
            text.push_str(&format!("{byte:02x}"));
        }
        Self(text)
    }

    /// True when the text has the documented shape.
    pub fn is_well_formed(&self) -> bool {
        self.0
            .strip_prefix(Self::PREFIX)
            .is_some_and(|hex| hex.len() == 64 && hex.bytes().all(|b| b.is_ascii_hexdigit() && !b.is_ascii_uppercase()))
    }
}
