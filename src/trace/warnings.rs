//! What the artist is warned about, never fatal: the automatic trace and what it dropped, a hand
//! trace drawn on another painting, and the geometry (fold-over, a coarse hand trace, a tip cut
//! by the image border).

use super::auto::AutoTraceInfo;
use super::document::{Trace, TraceSource};
use super::geometry::BuiltBranch;
use super::report::Warning;
use super::spline::{self, Spine};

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

/// Warnings about the built branches, in a fixed order: fold-over and coarse hand traces branch
/// by branch, then clipped tips.
pub(super) fn geometry_warnings(trace: &Trace, built: &[BuiltBranch]) -> Vec<Warning> {
    let mut warnings = Vec::new();
    for (branch, built_branch) in trace.branches.iter().zip(built) {
        if let Some(warning) = fold_over_warning(&branch.name, built_branch) {
            warnings.push(warning);
        }
        if trace.source == TraceSource::Json {
            warnings.extend(coarse_trace_warnings(&branch.name, &branch.points, &built_branch.spine));
        }
    }
    for (branch, built_branch) in trace.branches.iter().zip(built) {
        if built_branch.clipped_tip {
            let tip = built_branch.spine.at(built_branch.spine.length());
            warnings.push(Warning::branch(
                "clipped-tip",
                &branch.name,
                tip.position,
                format!("the tip of {:?} touches the image border: the painting may be cut off there", branch.name),
            ));
        }
    }
    warnings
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
