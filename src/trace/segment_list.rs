//! The segment list the runtime loads: every built branch cut into rigid segments with their rest
//! pose, strip coordinates and physical presets, and the reference to the strip texture.

use sprig_runtime::format::ContentHash;
use sprig_runtime::format::plant::{self as format, Branch, Segment, SegmentList, StripRef};

use super::document::{BranchTrace, Trace};
use super::geometry::BuiltBranch;
use super::settings::TraceSettings;
use super::spline::{self, wrap_angle};
use super::strip::Strip;

/// The runtime's branches of `built`, growth times still 0; `rect_y` is the top row of every
/// branch's strip rectangle.
pub(super) fn branches(
    trace: &Trace,
    built: &[BuiltBranch],
    rect_y: &[usize],
    settings: &TraceSettings,
) -> Vec<Branch> {
    let bleed = settings.bleed as usize;
    let mut branches_out: Vec<Branch> = Vec::with_capacity(built.len());
    for (index, (branch, built_branch)) in trace.branches.iter().zip(built).enumerate() {
        let parent_angle = branch.parent.and_then(|parent| {
            built_branch.parent_segment.map(|segment| f64::from(branches_out[parent].segments[segment as usize].angle))
        });
        branches_out.push(Branch {
            name: branch.name.clone(),
            parent: branch.parent.map(|parent| parent as u32),
            parent_segment: built_branch.parent_segment,
            attach_s: built_branch.attach_s as f32,
            length: built_branch.spine.length() as f32,
            clipped_tip: built_branch.clipped_tip,
            strip_rect: [bleed as u32, rect_y[index] as u32, built_branch.columns as u32, built_branch.rows as u32],
            segments: segments(branch, built_branch, parent_angle.unwrap_or(0.0), settings),
        });
    }
    branches_out
}

/// One segment per pair of cuts; `parent_angle` is the angle of the parent's segment the branch
/// starts on (0 for a root), which the first relative angle is measured from.
fn segments(branch: &BranchTrace, built: &BuiltBranch, parent_angle: f64, settings: &TraceSettings) -> Vec<Segment> {
    let mut previous_angle = parent_angle;
    let mut segments_out = Vec::with_capacity(built.cuts.len() - 1);
    let u0 = f64::from(settings.bleed);
    for pair in built.cuts.windows(2) {
        let (s0, s1) = (pair[0], pair[1]);
        let (a, b) = (built.spine.at(s0).position, built.spine.at(s1).position);
        let chord = spline::sub(b, a);
        let length = spline::norm(chord);
        let angle = chord[1].atan2(chord[0]);
        let turning = wrap_angle(built.spine.angle_at(s1) - built.spine.angle_at(s0));
        let (thickness_start, thickness_end) = (built.profile.at(s0), built.profile.at(s1));
        let (mass, stiffness, damping) = settings.physics.presets(thickness_start, length, &branch.preset);
        segments_out.push(Segment {
            start: [a[0] as f32, a[1] as f32],
            length: length as f32,
            angle: angle as f32,
            relative_angle: wrap_angle(angle - previous_angle) as f32,
            thickness_start: thickness_start as f32,
            thickness_end: thickness_end as f32,
            s_range: [s0 as f32, s1 as f32],
            u_range: [(u0 + s0) as f32, (u0 + s1) as f32],
            rest_curvature: (turning / (s1 - s0).max(1e-9)) as f32,
            mass: mass as f32,
            stiffness: stiffness as f32,
            damping: damping as f32,
            growth_start: 0.0,
            growth_tau: settings.growth.tau as f32,
        });
        previous_angle = angle;
    }
    segments_out
}

/// The segment list of part `part`, painted in `painting` (its bytes, hashed) of `image_size`.
pub(super) fn segment_list(
    part: &str,
    painting: &[u8],
    image_size: [u32; 2],
    strip: &Strip,
    settings: &TraceSettings,
    branches: Vec<Branch>,
) -> SegmentList {
    SegmentList {
        format: format::SEGMENT_LIST_FORMAT.into(),
        format_version: format::SEGMENT_LIST_VERSION,
        name: part.into(),
        source_hash: ContentHash::from_bytes(blake3::hash(painting).as_bytes()),
        image_size,
        strip: StripRef {
            file: format!("{part}.strip.dds"),
            width: strip.width as u32,
            height: strip.height as u32,
            bleed: settings.bleed,
            premultiplied: settings.premultiplied,
        },
        branches,
    }
}
