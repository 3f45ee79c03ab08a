//! The automatic trace from alpha: a fallback for parts without a hand trace, always with a
//! warning, and written out as an editable JSON trace.
//!
//! Steps, one file each:
//! 0. fill enclosed holes no wider than `max_hole_fraction` of the branch's width (`holes.rs`);
//! 1. threshold alpha at 0.5 and thin the mask to a one-pixel skeleton (`thinning.rs`, Zhang and
//!    Suen 1984);
//! 2. build the skeleton graph (`skeleton.rs`, after skan, Nunez-Iglesias et al., PeerJ 2018);
//! 3. simplify it: merge junction clusters, drop false cycles, prune spurs, refuse curls
//!    (`simplify.rs`);
//! 4. split the tree into branches from the root tip (`branches.rs`);
//! 5. smooth each pixel path, take control points every 4 px (`smooth.rs`), and re-extend free ends
//!    along their end tangent to the silhouette (alpha = 0.5, `ridge.rs`), since thinning stops
//!    about one radius short of a square end.

mod branches;
mod holes;
mod ridge;
mod settings;
mod simplify;
mod skeleton;
mod smooth;
mod thinning;

pub use holes::Hole;
pub use settings::{AutoTraceError, AutoTraceInfo, AutoTraceSettings, LoopHole};
pub use thinning::zhang_suen;

use super::document::{Trace, TraceSource};
use super::raster::Raster;
use crate::mask::Mask;
use skeleton::Graph;

/// Traces `painting` from its alpha.
pub fn auto_trace(painting: &Raster, settings: &AutoTraceSettings) -> Result<(Trace, AutoTraceInfo), AutoTraceError> {
    let (width, height) = (painting.width, painting.height);
    let mut mask = Mask::from_fn(width, height, |x, y| f64::from(painting.get(x, y)[3]) >= settings.threshold);
    if mask.inside_count() == 0 {
        return Err(AutoTraceError::Empty);
    }
    let mut info = AutoTraceInfo::default();
    let (small, kept): (Vec<Hole>, Vec<Hole>) = holes::enclosed_holes(&mask)
        .into_iter()
        .partition(|hole| hole.is_small(settings.max_hole_pixels, settings.max_hole_fraction));
    for hole in &small {
        hole.fill(&mut mask);
        info.filled_holes.push((hole.centre, hole.pixels));
    }
    let describe_loop = |error: AutoTraceError| match error {
        AutoTraceError::Cycle { at, .. } => {
            let nearest = kept
                .iter()
                .min_by(|a, b| a.distance_squared_to(at, width).total_cmp(&b.distance_squared_to(at, width)));
            AutoTraceError::Cycle {
                at,
                around: nearest.map(|hole| LoopHole {
                    centre: hole.centre,
                    pixels: hole.pixels,
                    extent: hole.extent,
                    branch_width: hole.branch_width,
                }),
            }
        }
        other => other,
    };
    let field = crate::sdf::exact::signed_field(&mask);
    let skeleton = zhang_suen(&mask);
    let mut graph = Graph::build(&skeleton, width, height, &field.values).map_err(describe_loop)?;
    graph.simplify(settings, &mut info).map_err(describe_loop)?;
    info.edges = graph.edges.iter().flatten().count();
    let (branches, specks, components) = graph.branches(painting, settings, &mut info).map_err(describe_loop)?;
    info.specks = specks;
    info.components = components;
    if branches.is_empty() {
        return Err(AutoTraceError::Empty);
    }
    Ok((Trace { source: TraceSource::Auto, branches }, info))
}
