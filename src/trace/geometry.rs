//! The geometric steps of every branch of a trace: its spline spine, its thickness profile (from
//! the painting's coverage or the trace's radii), where it attaches to its parent, its segment
//! cuts, the thickness correction at junctions, and the size of its strip rectangle.

use anyhow::Result;

use super::document::{BranchTrace, Trace, TraceLimits};
use super::raster::Raster;
use super::segments;
use super::settings::{ThicknessFrom, TraceSettings};
use super::spline::{self, Spine, wrap_angle};
use super::thickness::ThicknessProfile;
use crate::error::input_error;

/// A branch after the geometric steps, before it is written.
pub(super) struct BuiltBranch {
    pub(super) spine: Spine,
    pub(super) profile: ThicknessProfile,
    /// Arc lengths of the segment boundaries, both ends included.
    pub(super) cuts: Vec<f64>,
    pub(super) attach_s: f64,
    pub(super) parent_segment: Option<u32>,
    /// Size of the branch's rectangle in the strip, texels.
    pub(super) rows: usize,
    pub(super) columns: usize,
    /// The tip touches the image border where the painting is still covered.
    pub(super) clipped_tip: bool,
}

/// Every branch of `trace` built, parents before children (the trace's order); `trace_file`
/// names the trace in messages.
pub(super) fn build_branches(
    trace: &Trace,
    painting: &Raster,
    trace_file: &str,
    settings: &TraceSettings,
) -> Result<Vec<BuiltBranch>> {
    let max_bend = settings.max_segment_bend_degrees.to_radians();
    let mut built: Vec<BuiltBranch> = Vec::with_capacity(trace.branches.len());
    let mut length_left = TraceLimits::for_painting([painting.width as u32, painting.height as u32]).max_length;
    for branch in &trace.branches {
        let spine = Spine::through_within(&branch.points, settings.spline, length_left)
            .map_err(|problem| branch_error(trace_file, branch, problem))?;
        length_left -= spine.length();
        if spine.length() < 1.0 {
            return Err(branch_error(
                trace_file,
                branch,
                format!("is {:.2} px long; a branch must be at least 1 px long", spine.length()),
            ));
        }
        let profile = match (&branch.radii, settings.thickness_from) {
            (Some(radii), ThicknessFrom::TraceRadius) => ThicknessProfile::from_radii(&spine, radii),
            _ => ThicknessProfile::measure(painting, &spine, settings.max_thickness / 2.0),
        };
        let (attach_s, parent_segment) = attachment(trace, branch, &built, trace_file)?;
        let cuts = segments::cut_points(&spine, settings.max_segment_length, max_bend);
        built.push(BuiltBranch {
            spine,
            profile,
            cuts,
            attach_s,
            parent_segment,
            rows: 0,
            columns: 0,
            clipped_tip: false,
        });
    }
    correct_thickness_at_junctions(trace, &mut built);
    for branch in &mut built {
        let thickest = branch.profile.max().max(1.0);
        branch.rows = 2 * ((thickest / 2.0 + settings.strip_margin).ceil() as usize).max(1);
        branch.columns = (branch.spine.length().ceil() as usize).max(1);
        branch.clipped_tip = tip_is_clipped(painting, &branch.spine, &branch.profile);
    }
    Ok(built)
}

/// A problem with one branch of the trace, as bad input.
fn branch_error(trace_file: &str, branch: &BranchTrace, problem: impl std::fmt::Display) -> anyhow::Error {
    input_error(format!("{trace_file}: branch {:?} {problem}", branch.name))
}

/// Where `branch` attaches: its arc length along its parent and the parent's segment there
/// (the root: 0 and none).
fn attachment(
    trace: &Trace,
    branch: &BranchTrace,
    built: &[BuiltBranch],
    trace_file: &str,
) -> Result<(f64, Option<u32>)> {
    let Some(parent) = branch.parent else { return Ok((0.0, None)) };
    let parent_built = &built[parent];
    let parent_length = parent_built.spine.length();
    let attach_s = match branch.attach_s {
        Some(attach_s) if attach_s > parent_length + 1.0 => {
            return Err(branch_error(
                trace_file,
                branch,
                format!(
                    "attaches at s = {attach_s} but its parent {:?} is only {parent_length:.1} px long",
                    trace.branches[parent].name
                ),
            ));
        }
        Some(attach_s) => attach_s.min(parent_length),
        None => parent_built.spine.nearest_arc_length(branch.points[0]),
    };
    let segment =
        parent_built.cuts.windows(2).position(|pair| attach_s < pair[1]).unwrap_or(parent_built.cuts.len() - 2);
    Ok((attach_s, Some(segment as u32)))
}

/// Where another branch crosses a parent's normals or a child starts inside its parent, the
/// coverage integral measures both: bridge the parent over the crossing and hold the child's
/// base at its value where it leaves the parent.
fn correct_thickness_at_junctions(trace: &Trace, built: &mut [BuiltBranch]) {
    for index in 0..built.len() {
        let Some(parent) = trace.branches[index].parent else { continue };
        let parent_half = built[parent].profile.at(built[index].attach_s) / 2.0;
        let child = &built[index];
        // The child's own width, away from both ends, bounds how far its cross-sections reach.
        let mut middle: Vec<f64> = child.profile.values[child.profile.values.len() / 3
            ..(2 * child.profile.values.len() / 3).max(child.profile.values.len() / 3 + 1)]
            .to_vec();
        middle.sort_by(f64::total_cmp);
        let child_width = middle.get(middle.len() / 2).copied().unwrap_or(0.0);
        // First arc length where the child is clear of its parent.
        let mut exit = 0.0;
        let length = child.spine.length();
        while exit < length {
            let point = child.spine.at(exit).position;
            let nearest = built[parent].spine.nearest_arc_length(point);
            let distance = spline::distance(point, built[parent].spine.at(nearest).position);
            if distance > parent_half + child_width + 1.0 {
                break;
            }
            exit += 0.5;
        }
        let exit = exit.min(length);
        let attach = child.attach_s;
        // The parent's normals cross the child over about w / sin(a) + r / tan(a) either side of
        // the attachment, for a child w wide leaving at angle a from a parent of half width r.
        let angle = wrap_angle(child.spine.angle_at(exit.min(length)) - built[parent].spine.angle_at(attach)).abs();
        let angle = angle.min(std::f64::consts::PI - angle).max(0.3);
        let reach =
            (child_width / angle.sin() + parent_half / angle.tan()).min(4.0 * (child_width + parent_half)) + 1.0;
        built[index].profile.hold_before(exit);
        built[parent].profile.bridge(attach - reach, attach + reach);
    }
}

/// The tip is cut by the image border: the spine ends within 1.5 px of a border and the paint
/// touches that border across at least [`CUT_FRACTION`] of the branch's width (its longest run
/// of pixels with alpha >= 0.5 along the border, within a width of the tip). A tightly cropped
/// rounded tip, how most game art is stored, touches the border over a few pixels only.
fn tip_is_clipped(painting: &Raster, spine: &Spine, profile: &ThicknessProfile) -> bool {
    let tip = spine.at(spine.length()).position;
    let (width, height) = (painting.width as f64, painting.height as f64);
    // Distance to each border, and the border's pixel line as (fixed coordinate, along x?).
    let borders = [
        (tip[0], (0i64, false)),
        (tip[1], (0, true)),
        (width - tip[0], (painting.width as i64 - 1, false)),
        (height - tip[1], (painting.height as i64 - 1, true)),
    ];
    let Some(&(distance, (fixed, along_x))) = borders.iter().min_by(|a, b| a.0.total_cmp(&b.0)) else { return false };
    if distance > 1.5 {
        return false;
    }
    let branch_width = profile.at(spine.length()).max(1.0);
    let centre = if along_x { tip[0] } else { tip[1] };
    let (from, to) = ((centre - branch_width).floor() as i64, (centre + branch_width).ceil() as i64);
    let (mut run, mut longest) = (0usize, 0usize);
    for along in from..=to {
        let alpha = if along_x { painting.alpha(along, fixed) } else { painting.alpha(fixed, along) };
        run = if alpha >= 0.5 { run + 1 } else { 0 };
        longest = longest.max(run);
    }
    longest as f64 >= CUT_FRACTION * branch_width
}

/// Share of the branch's width that must touch the border for a tip to count as cut.
const CUT_FRACTION: f64 = 0.7;
