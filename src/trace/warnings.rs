//! What the artist is warned about, never fatal: the automatic trace and what it dropped, a hand
//! trace drawn on another painting, and the geometry (fold-over, a coarse hand trace, a tip cut
//! by the image border).

use super::auto::AutoTraceInfo;
use super::document::{Trace, TraceSource};
use super::geometry::BuiltBranch;
use super::raster::Raster;
use super::report::Warning;
use super::spline::{self, Spine};
use super::thickness::{END_INSET, width_across};

/// The automatic trace ran: say so, and what it dropped or split.
pub(super) fn auto_warnings(part: &str, trace: &Trace, info: &AutoTraceInfo) -> Vec<Warning> {
    let mut warnings = vec![Warning::part(
        "auto-trace",
        format!(
            "no hand trace: traced automatically from alpha ({} branches, {} junctions); check the preview and \
             correct {part}.trace.json, then pass it back with --trace",
            trace.branches.len(),
            info.junctions.len()
        ),
    )];
    if !info.pruned_spurs.is_empty() {
        warnings.push(Warning {
            at: info.pruned_spurs[0].last().map(|p| [p[0] as f32, p[1] as f32]),
            ..Warning::part(
                "pruned-spurs",
                format!(
                    "{} short skeleton spurs were pruned as corner or edge noise; a real branch that short is lost",
                    info.pruned_spurs.len()
                ),
            )
        });
    }
    if !info.filled_holes.is_empty() {
        let listed: Vec<String> = info
            .filled_holes
            .iter()
            .map(|(centre, pixels)| format!("{pixels} px at ({:.1}, {:.1})", centre[0], centre[1]))
            .collect();
        warnings.push(Warning {
            at: Some([info.filled_holes[0].0[0] as f32, info.filled_holes[0].0[1] as f32]),
            ..Warning::part(
                "filled-holes",
                format!(
                    "{} small hole(s) in the paint were filled before tracing: {}; paint them over if they are \
                     mistakes",
                    info.filled_holes.len(),
                    listed.join(", ")
                ),
            )
        });
    }
    if info.specks > 0 {
        warnings.push(Warning::part(
            "specks",
            format!("{} tiny separate pieces of the painting were ignored", info.specks),
        ));
    }
    if info.components > 1 {
        warnings.push(Warning::part(
            "several-pieces",
            format!("the painting has {} separate pieces; each became a root branch", info.components),
        ));
    }
    warnings
}

/// A trace whose `"image"` names another painting (by file name) was probably passed with the
/// wrong part; its points may still fit inside this one, so it is a warning, not an error.
pub(super) fn image_mismatch_warning(trace_file: &str, image: &str, painting: &str) -> Option<Warning> {
    let file_name = |path: &str| path.rsplit(['/', '\\']).next().unwrap_or(path).to_string();
    (file_name(image) != file_name(painting)).then(|| {
        Warning::part(
            "trace-image-mismatch",
            format!(
                "{trace_file} says it traces {image:?}, but it was given with {:?}; check that it is this part's trace",
                file_name(painting)
            ),
        )
    })
}

/// Shapes an SVG trace held that are not branches, skipped with `ignore_closed`: one warning
/// listing them all.
pub(super) fn ignored_shapes_warning(trace_file: &str, ignored: &[String]) -> Option<Warning> {
    (!ignored.is_empty()).then(|| {
        Warning::part(
            "ignored-shapes",
            format!(
                "{trace_file}: {} closed shape(s) or text ignored (--ignore-closed): {}",
                ignored.len(),
                ignored.join(", ")
            ),
        )
    })
}

/// Warnings about the built branches, in a fixed order: fold-over, coarse hand traces, hand
/// traces over bare transparency and paint past a hand trace's tip, branch by branch, then
/// clipped tips.
pub(super) fn geometry_warnings(trace: &Trace, built: &[BuiltBranch], painting: &Raster) -> Vec<Warning> {
    let mut warnings = Vec::new();
    for (index, (branch, built_branch)) in trace.branches.iter().zip(built).enumerate() {
        // Children attached at the tip (a fork) carry on the paint past it.
        let tip_reach = built_branch.spine.length() - built_branch.profile.at(built_branch.spine.length()).max(3.0);
        let forks_at_tip = trace
            .branches
            .iter()
            .zip(built)
            .any(|(child, child_built)| child.parent == Some(index) && child_built.attach_s >= tip_reach);
        if let Some(warning) = fold_over_warning(&branch.name, built_branch) {
            warnings.push(warning);
        }
        if trace.source == TraceSource::Json {
            warnings.extend(coarse_trace_warnings(&branch.name, &branch.points, &built_branch.spine));
        }
        if trace.source != TraceSource::Auto {
            warnings.extend(bare_trace_warning(&branch.name, built_branch, painting));
            if !built_branch.clipped_tip && !forks_at_tip {
                warnings.extend(paint_past_tip_warning(&branch.name, built_branch, painting));
            }
        }
    }
    for (branch, built_branch) in trace.branches.iter().zip(built) {
        if built_branch.clipped_tip {
            let tip = built_branch.spine.at(built_branch.spine.length());
            warnings.push(Warning::branch(
                "clipped-tip",
                &branch.name,
                tip.position,
                format!(
                    "the tip of {:?} is cut by the image border (the paint touches the border across the branch's \
                     width): the painting is cut off there",
                    branch.name
                ),
            ));
        }
    }
    warnings
}

/// Alpha under the spine below which the spine has left the paint.
const BARE_ALPHA: f64 = 0.05;
/// Width across below which the trace measures no paint, pixels.
const BARE_WIDTH: f64 = 0.25;

/// A hand trace (or a span of it) lying over bare transparency: the spine outside the painted
/// alpha, or no paint measured across it, sampled every pixel of arc length away from the ends'
/// antialiasing. One warning per branch, listing the arc-length ranges.
fn bare_trace_warning(name: &str, branch: &BuiltBranch, painting: &Raster) -> Option<Warning> {
    let length = branch.spine.length();
    let mut spans: Vec<(f64, f64)> = Vec::new();
    let mut open: Option<f64> = None;
    let mut s = END_INSET.min(length / 2.0);
    let last = (length - END_INSET).max(s);
    while s <= last + 1e-9 {
        let point = branch.spine.at(s);
        let alpha = painting.alpha_bilinear(point.position[0], point.position[1]);
        let bare = alpha < BARE_ALPHA || width_across(painting, point, 2.0) < BARE_WIDTH;
        match (bare, open) {
            (true, None) => open = Some(s),
            (false, Some(start)) => {
                spans.push((start, s - 1.0));
                open = None;
            }
            _ => {}
        }
        s += 1.0;
    }
    if let Some(start) = open {
        spans.push((start, s - 1.0));
    }
    let first = *spans.first()?;
    let listed: Vec<String> = spans.iter().map(|(a, b)| format!("s = {a:.0} to {b:.0} px")).collect();
    Some(Warning::branch(
        "bare-trace",
        name,
        branch.spine.at(first.0).position,
        format!(
            "{name:?} lies over bare transparency at {} (of {length:.0} px): no paint measured across it or the spine \
             outside the painted alpha; move the trace onto the painted branch",
            listed.join(", ")
        ),
    ))
}

/// How far paint (alpha >= 0.5) goes on along the tip's tangent past a hand trace's last point;
/// warned about when it is more than a rounded tip's cap would be (3 px, or 0.75 of the width).
/// Not asked for a branch whose children fork from its tip.
fn paint_past_tip_warning(name: &str, branch: &BuiltBranch, painting: &Raster) -> Option<Warning> {
    let length = branch.spine.length();
    let tip = branch.spine.at(length);
    let width = branch.profile.at(length);
    let limit = 4.0 * width + 16.0;
    let mut extent = 0.0;
    let mut t = 0.5;
    while t <= limit {
        let (x, y) = (tip.position[0] + t * tip.tangent[0], tip.position[1] + t * tip.tangent[1]);
        if x < 0.0 || y < 0.0 || x > painting.width as f64 || y > painting.height as f64 {
            break;
        }
        if painting.alpha_bilinear(x, y) < 0.5 {
            break;
        }
        extent = t;
        t += 0.5;
    }
    (extent > (0.75 * width).max(3.0)).then(|| {
        Warning::branch(
            "paint-past-tip",
            name,
            tip.position,
            format!(
                "{name:?}: the paint goes on about {extent:.0} px past the trace's last point ({:.0}, {:.0}); extend \
                 the trace to the painted tip, or that paint is left out of the strip",
                tip.position[0], tip.position[1]
            ),
        )
    })
}

fn fold_over_warning(name: &str, branch: &BuiltBranch) -> Option<Warning> {
    // Half the branch's visible width, not the strip's margin.
    let length = branch.spine.length();
    let mut worst: Option<(f64, f64)> = None;
    let mut s = 0.0;
    while s <= length {
        let bend = branch.spine.at(s).curvature.abs() * branch.profile.at(s) / 2.0;
        if worst.is_none_or(|(value, _)| bend > value) {
            worst = Some((bend, s));
        }
        s += 0.5;
    }
    let (bend, s) = worst?;
    (bend >= 0.8).then(|| {
        Warning::branch(
            "fold-over",
            name,
            branch.spine.at(s).position,
            format!(
                "{name:?} bends so tightly at s = {s:.0} px (curvature x half width = {bend:.2}) that its inner edge \
                 folds over; no sampler can recover the texture there"
            ),
        )
    })
}

/// Control points spaced more than half the local bend radius apart cost about 12 dB on the
/// round trip (45 dB -> 33 dB at R = 24 px with 20 px spacing).
fn coarse_trace_warnings(name: &str, points: &[spline::Vec2], spine: &Spine) -> Vec<Warning> {
    let knots = spine.knot_arc_lengths();
    let mut worst: Option<(f64, usize)> = None;
    for index in 0..knots.len().saturating_sub(1) {
        let (a, b) = (knots[index], knots[index + 1]);
        // The span's mean bend radius (its length over its turning): robust to the spline's own
        // curvature wobble between points.
        let radius = (b - a) / spine.turning(a, b).max(1e-9);
        let ratio = (b - a) / (radius / 2.0);
        if ratio > 1.0 && worst.is_none_or(|(value, _)| ratio > value) {
            worst = Some((ratio, index));
        }
    }
    let Some((ratio, index)) = worst else { return Vec::new() };
    let at = points.get(index).copied().unwrap_or([0.0, 0.0]);
    vec![Warning::branch(
        "coarse-trace",
        name,
        at,
        format!(
            "{name:?}: trace points are {ratio:.1}x farther apart than half the local bend radius near ({:.0}, {:.0}); \
             add points there (spacing <= R/2 keeps the straightened strip above 40 dB)",
            at[0], at[1]
        ),
    )]
}
