//! Plant formats: the segment list of one traced branch part, and the plant assembly that puts
//! parts together (docs/techniques.md §3.1-§3.5, §4.1).
//!
//! Units: positions and lengths in part pixels (image space, y down, see [`crate::format`]); angles
//! in radians from +x towards +y (clockwise on screen); times in seconds; mass in kilograms per
//! segment, stiffness in N·m/rad, damping in N·m·s/rad, all in a world where one part pixel is one
//! metre unless a scene scales it.

use serde::{Deserialize, Serialize};

use super::ContentHash;

pub const SEGMENT_LIST_FORMAT: &str = "sprig-segments";
/// Bumped whenever the meaning or layout of a segment list changes.
pub const SEGMENT_LIST_VERSION: u32 = 1;
pub const PLANT_FORMAT: &str = "sprig-plant";
pub const PLANT_VERSION: u32 = 1;

/// The traced result of one branch part: every branch, split into segments, with the strip texture
/// its skin samples.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SegmentList {
    pub format: String,
    pub format_version: u32,
    /// Part name (the asset name in the manifest).
    pub name: String,
    /// Hash of the painting the part was traced from.
    pub source_hash: ContentHash,
    /// Size of the painting in pixels.
    pub image_size: [u32; 2],
    /// The straightened strip texture, relative to this file's folder.
    pub strip: StripRef,
    /// Branches in an order where every parent comes before its children.
    pub branches: Vec<Branch>,
}

/// Where the straightened texture lives and how it is laid out.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StripRef {
    /// DDS file (RGBA8, legacy header), relative to the segment list's folder.
    pub file: String,
    pub width: u32,
    pub height: u32,
    /// Colour bleed around each branch's rectangle, in texels.
    pub bleed: u32,
    /// True when colour is premultiplied by alpha.
    pub premultiplied: bool,
}

/// One branch: a chain of segments from base to tip.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Branch {
    pub name: String,
    /// Index of the parent branch in [`SegmentList::branches`]; `None` for a root branch.
    pub parent: Option<u32>,
    /// Index of the parent's segment this branch is attached to.
    pub parent_segment: Option<u32>,
    /// Arc length along the parent where the base attaches, in pixels.
    pub attach_s: f32,
    /// Total arc length of the smoothed spine, in pixels.
    pub length: f32,
    /// True when the tip touches the image border, so the painting may have been cut off.
    pub clipped_tip: bool,
    /// The branch's rectangle in the strip, in texels: [x, y, width, height]; u runs along the
    /// branch (base to tip) and v across it, v = 0 on the branch's left when looking base to tip.
    ///
    /// Texel column i of the rectangle holds arc length s = i + 0.5 (so u = x + s in texels, as in
    /// `Segment::u_range`); texel row k holds the normal offset n = k + 0.5 - height / 2 pixels,
    /// where the normal is the tangent turned by +90 degrees (the branch's right on screen). The
    /// visible branch, `thickness` wide, sits in the middle; the rest of the height is a
    /// transparent margin for the antialiased edge. A skin drawn `w` pixels wide around the
    /// spine therefore maps across it v = y + height / 2 -+ w / 2 (texels), not the whole
    /// rectangle; drawn at the full `height` it maps the whole rectangle.
    pub strip_rect: [u32; 4],
    pub segments: Vec<Segment>,
}

/// One rigid simulation segment (docs/techniques.md §3.1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Segment {
    /// Start point in part pixels.
    pub start: [f32; 2],
    /// Rest length in pixels.
    pub length: f32,
    /// Absolute rest angle, radians from +x towards +y.
    pub angle: f32,
    /// Rest angle relative to the previous segment (or to the parent segment for a branch's first
    /// segment, or to +x for a root), wrapped to (-pi, pi].
    pub relative_angle: f32,
    /// Diameter across the branch at the start and end, in pixels.
    pub thickness_start: f32,
    pub thickness_end: f32,
    /// Arc-length range along the branch, in pixels.
    pub s_range: [f32; 2],
    /// Range of u in the strip (texels from the strip's left edge), matching `s_range`.
    pub u_range: [f32; 2],
    /// Signed rest curvature (1/px), positive when the branch turns towards +angle: the mean
    /// over `s_range`, so the segment's rest shape is the circular arc through its two joints
    /// that turns by `rest_curvature * (s_range[1] - s_range[0])` (its chord is `length` at
    /// `angle`). Skinning along that arc instead of the chord reproduces the painting (the trace
    /// stage's rest-pose check does so).
    pub rest_curvature: f32,
    pub mass: f32,
    pub stiffness: f32,
    pub damping: f32,
    /// Time after the plant is planted at which this segment starts growing (docs/techniques.md
    /// §3.5).
    pub growth_start: f32,
    /// Time constant of the exponential chase towards `length` (docs/techniques.md §3.4).
    pub growth_tau: f32,
}

/// A plant: parts assembled by declarative data (docs/techniques.md §4.1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plant {
    pub format: String,
    pub format_version: u32,
    pub name: String,
    /// Parts in an order where every part's parent comes first.
    pub parts: Vec<PlantPart>,
}

/// One part instance inside a plant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantPart {
    /// Segment list file, relative to the plant file's folder.
    pub segments: String,
    /// Where this part attaches; `None` for the plant's root part, planted at the plant origin.
    pub attach: Option<Attachment>,
    /// Uniform scale applied to the part (part pixels to plant units).
    pub scale: f32,
    /// Multipliers of this part's segment presets (the plant description's per-part preset);
    /// all 1 when absent.
    #[serde(default)]
    pub preset: PartPreset,
}

/// Multipliers the runtime applies to every segment of one part instance.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PartPreset {
    pub mass_scale: f32,
    pub stiffness_scale: f32,
    pub damping_scale: f32,
}

impl Default for PartPreset {
    fn default() -> Self {
        Self { mass_scale: 1.0, stiffness_scale: 1.0, damping_scale: 1.0 }
    }
}

/// Attachment of a part's root branch to a segment of an earlier part.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Attachment {
    /// Index of the parent part in [`Plant::parts`].
    pub part: u32,
    /// Branch and segment of the parent part.
    pub branch: u32,
    pub segment: u32,
    /// Position along that segment, 0 at its start and 1 at its end.
    pub at: f32,
    /// Angle of the child's first segment relative to the parent segment, radians.
    pub angle: f32,
}
