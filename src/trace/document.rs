//! The JSON trace: hand-written polylines in, and the trace sprig used out (the automatic trace
//! writes one the artist can correct and feed back).
//!
//! Schema (units are pixels of the painting, x right, y down, origin at the top-left corner,
//! pixel (i, j) centred at (i + 0.5, j + 0.5)):
//!
//! ```json
//! {"format": "sprig-trace", "format_version": 1,          (optional on input)
//!  "image": "fern-frond.tga", "size": [512, 512],          (optional; size is checked if given)
//!  "origin": "top-left", "pixel_center": 0.5, "units": "pixels",
//!  "branches": [
//!    {"name": "main", "points": [[256, 500], [250, 400, 9.5], ...]},
//!    {"name": "side", "parent": "main", "attach_s": 140.0, "points": [...],
//!     "preset": {"preset": "floppy", "stiffness_scale": 0.5}}]}
//! ```
//!
//! A point is `[x, y]` or `[x, y, radius]` (radius in pixels, a hint). `origin` may also be
//! `"bottom-left"` (y up; converted) and `pixel_center` may be `0.0` (pixel centres at integers;
//! converted). `attach_s` is the arc length along the parent where the branch's base sits; when
//! left out it is the point of the parent nearest to the branch's first point. Points run from the
//! base to the tip.

use serde::{Deserialize, Serialize};

use super::segments::PresetOverride;
use super::spline::Vec2;

pub const TRACE_FORMAT: &str = "sprig-trace";
pub const TRACE_VERSION: u32 = 1;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Origin {
    #[default]
    TopLeft,
    BottomLeft,
}

/// Where a trace came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TraceSource {
    /// A hand trace given as JSON polylines: the points are control points of the spline.
    Json,
    /// A hand trace given as SVG paths: the points are the flattened curves, densely.
    Svg,
    /// The automatic trace from the part's alpha.
    Auto,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TraceDocument {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub format: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub format_version: Option<u32>,
    /// How this trace was made (written by sprig; ignored on input).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source: Option<TraceSource>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub image: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub size: Option<[u32; 2]>,
    #[serde(default)]
    pub origin: Origin,
    #[serde(default = "default_pixel_center")]
    pub pixel_center: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub units: Option<String>,
    pub branches: Vec<TraceBranch>,
}

fn default_pixel_center() -> f64 {
    0.5
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TraceBranch {
    pub name: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub parent: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub attach_s: Option<f64>,
    pub points: Vec<Vec<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub preset: Option<PresetOverride>,
}

/// One branch of a validated trace, in sprig's conventions (top-left origin, centres at +0.5).
#[derive(Debug, Clone, PartialEq)]
pub struct BranchTrace {
    pub name: String,
    pub parent: Option<usize>,
    pub attach_s: Option<f64>,
    pub points: Vec<Vec2>,
    /// Radius hints per point, when every point had one.
    pub radii: Option<Vec<f64>>,
    pub preset: PresetOverride,
}

/// A validated trace: branches ordered so that every parent comes before its children.
#[derive(Debug, Clone, PartialEq)]
pub struct Trace {
    pub source: TraceSource,
    pub branches: Vec<BranchTrace>,
}

/// How far (pixels) a trace point may lie outside the image before it is an error: artists end
/// strokes a little past the edge of a branch that leaves the picture.
pub const OUTSIDE_TOLERANCE: f64 = 1.0;

/// How much work one trace may ask for, from the size of its painting. A trace's cost grows with
/// its arc length and point count, not with its file size (a zigzag of points inside a small
/// painting can be metres long), so both are bounded by what the painting can hold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TraceLimits {
    /// Arc length of all branches together, pixels.
    pub max_length: f64,
    /// Points of all branches together.
    pub max_points: usize,
    /// Bytes of the trace file (JSON or SVG), checked before it is parsed.
    pub max_file_bytes: usize,
}

/// Branches may wind back and forth across the painting this many times: total length at most
/// this many times width + height.
pub const LENGTH_PER_SIDE: f64 = 16.0;
/// The longest trace of any painting, pixels (four strips of the widest texture, 16384): bounds
/// the spine tables and the junction searches, which are quadratic in length at worst.
pub const MAX_TRACE_LENGTH: f64 = 65_536.0;
/// Points per pixel of the length limit (SVG traces carry one per pixel, JSON ones fewer).
pub const POINTS_PER_PIXEL: f64 = 2.0;

impl TraceLimits {
    /// The limits of a trace drawn on a `size` painting.
    pub fn for_painting(size: [u32; 2]) -> Self {
        let max_length = (LENGTH_PER_SIDE * (f64::from(size[0]) + f64::from(size[1]))).min(MAX_TRACE_LENGTH);
        let max_points = (POINTS_PER_PIXEL * max_length) as usize;
        // Room for every point written out long-hand, plus an embedded painting and metadata.
        let max_file_bytes = (1 << 20) + 128 * max_points + 8 * size[0] as usize * size[1] as usize;
        Self { max_length, max_points, max_file_bytes }
    }

    /// `Err` naming `file` when a trace file of `bytes` bytes is over the limit.
    pub fn check_file_size(&self, file: &str, bytes: usize, size: [u32; 2]) -> Result<(), String> {
        if bytes > self.max_file_bytes {
            return Err(format!(
                "{file}: the trace is {bytes} bytes; a trace for a {}x{} painting is at most {} bytes",
                size[0], size[1], self.max_file_bytes
            ));
        }
        Ok(())
    }

    /// `Err` naming `file` and `branch` when the branches so far (`length` px and `points` points
    /// in all) are over the limits.
    pub fn check(&self, file: &str, branch: &str, length: f64, points: usize, size: [u32; 2]) -> Result<(), String> {
        if points > self.max_points {
            return Err(format!(
                "{file}: branch {branch:?} brings the trace to {points} points; a trace on a {}x{} painting has at \
                 most {} ({POINTS_PER_PIXEL} per pixel of its length limit)",
                size[0], size[1], self.max_points
            ));
        }
        if length > self.max_length {
            return Err(format!(
                "{file}: branch {branch:?} brings the trace to {length:.0} px of length; the branches of a {}x{} \
                 painting are at most {:.0} px long in all ({LENGTH_PER_SIDE} x (width + height), at most \
                 {MAX_TRACE_LENGTH})",
                size[0], size[1], self.max_length
            ));
        }
        Ok(())
    }
}

impl Trace {
    /// Checks names, parents, cycles, point shapes and bounds; `file` names the trace in messages.
    /// Errors are complete sentences naming the file and the branch.
    pub fn validate(
        document: &TraceDocument,
        source: TraceSource,
        file: &str,
        image_size: [u32; 2],
    ) -> Result<Self, String> {
        if let Some(format) = &document.format
            && format != TRACE_FORMAT
        {
            return Err(format!("{file}: \"format\" is {format:?}, expected {TRACE_FORMAT:?}"));
        }
        if let Some(version) = document.format_version
            && version != TRACE_VERSION
        {
            return Err(format!("{file}: \"format_version\" {version} is not supported (sprig reads {TRACE_VERSION})"));
        }
        if let Some(units) = &document.units
            && units != "pixels"
        {
            return Err(format!("{file}: \"units\" is {units:?}; traces are in \"pixels\" of the painting"));
        }
        if let Some(size) = document.size
            && size != image_size
        {
            return Err(format!(
                "{file}: \"size\" is {}x{} but the painting is {}x{}",
                size[0], size[1], image_size[0], image_size[1]
            ));
        }
        let centre_shift = if document.pixel_center == 0.5 {
            0.0
        } else if document.pixel_center == 0.0 {
            0.5
        } else {
            return Err(format!(
                "{file}: \"pixel_center\" is {}; use 0.5 (pixel centres at integer + 0.5) or 0.0 (centres at integers)",
                document.pixel_center
            ));
        };
        if document.branches.is_empty() {
            return Err(format!("{file}: the trace has no branches"));
        }
        let mut names = std::collections::BTreeMap::new();
        for (index, branch) in document.branches.iter().enumerate() {
            if branch.name.trim().is_empty() {
                return Err(format!("{file}: branch #{} has an empty name", index + 1));
            }
            if names.insert(branch.name.as_str(), index).is_some() {
                return Err(format!("{file}: two branches are named {:?}", branch.name));
            }
        }
        let (width, height) = (f64::from(image_size[0]), f64::from(image_size[1]));
        let limits = TraceLimits::for_painting(image_size);
        let (mut total_length, mut total_points) = (0.0, 0);
        let mut parsed = Vec::with_capacity(document.branches.len());
        for branch in &document.branches {
            let name = &branch.name;
            let parent = match &branch.parent {
                None => None,
                Some(parent) if parent == name => {
                    return Err(format!("{file}: branch {name:?} names itself as its parent"));
                }
                Some(parent) => Some(*names.get(parent.as_str()).ok_or_else(|| {
                    format!("{file}: branch {name:?} has parent {parent:?}, which is not a branch of this trace")
                })?),
            };
            if branch.points.is_empty() {
                return Err(format!("{file}: branch {name:?} has no points"));
            }
            // Refuse an over-long trace before anything is allocated for it.
            total_points += branch.points.len();
            limits.check(file, name, total_length, total_points, image_size)?;
            let mut points = Vec::with_capacity(branch.points.len());
            let mut radii = Vec::with_capacity(branch.points.len());
            for (index, point) in branch.points.iter().enumerate() {
                if !(point.len() == 2 || point.len() == 3) {
                    return Err(format!(
                        "{file}: branch {name:?}, point #{}: expected [x, y] or [x, y, radius], found {} numbers",
                        index + 1,
                        point.len()
                    ));
                }
                if point.iter().any(|value| !value.is_finite()) {
                    return Err(format!("{file}: branch {name:?}, point #{} is not finite", index + 1));
                }
                let x = point[0] + centre_shift;
                let y = match document.origin {
                    Origin::TopLeft => point[1] + centre_shift,
                    Origin::BottomLeft => height - (point[1] + centre_shift),
                };
                if x < -OUTSIDE_TOLERANCE
                    || y < -OUTSIDE_TOLERANCE
                    || x > width + OUTSIDE_TOLERANCE
                    || y > height + OUTSIDE_TOLERANCE
                {
                    return Err(format!(
                        "{file}: branch {name:?}, point #{} ({}, {}) is outside the {}x{} image",
                        index + 1,
                        point[0],
                        point[1],
                        image_size[0],
                        image_size[1]
                    ));
                }
                if let Some(&radius) = point.get(2) {
                    if radius <= 0.0 {
                        return Err(format!(
                            "{file}: branch {name:?}, point #{}: radius {radius} must be positive",
                            index + 1
                        ));
                    }
                    radii.push(radius);
                }
                points.push([x, y]);
            }
            let distinct = points
                .windows(2)
                .filter(|pair| super::spline::distance(pair[0], pair[1]) > super::spline::DUPLICATE_DISTANCE)
                .count();
            if distinct == 0 {
                return Err(format!(
                    "{file}: branch {name:?} has {} point(s) but no length: points closer than {} px merge into one, \
                     and a branch needs two distinct points, base to tip",
                    points.len(),
                    super::spline::DUPLICATE_DISTANCE
                ));
            }
            // The spline through the points is at least as long as the polyline.
            total_length += points.windows(2).map(|pair| super::spline::distance(pair[0], pair[1])).sum::<f64>();
            limits.check(file, name, total_length, total_points, image_size)?;
            if let Some(attach_s) = branch.attach_s {
                if parent.is_none() {
                    return Err(format!("{file}: branch {name:?} has \"attach_s\" but no parent"));
                }
                if !(attach_s.is_finite() && attach_s >= 0.0) {
                    return Err(format!("{file}: branch {name:?}: \"attach_s\" {attach_s} must be a length >= 0"));
                }
            }
            if let Some(preset) = &branch.preset {
                preset.validate().map_err(|problem| format!("{file}: branch {name:?}: {problem}"))?;
            }
            let radii = (radii.len() == points.len()).then_some(radii);
            parsed.push(BranchTrace {
                name: name.clone(),
                parent,
                attach_s: branch.attach_s,
                points,
                radii,
                preset: branch.preset.clone().unwrap_or_default(),
            });
        }
        let order = topological_order(&parsed).map_err(|cycle| {
            let names: Vec<&str> = cycle.iter().map(|&index| parsed[index].name.as_str()).collect();
            format!("{file}: the branches {} form a cycle of parents", names.join(" -> "))
        })?;
        // Renumber parents into the new order.
        let mut new_index = vec![0; parsed.len()];
        for (position, &old) in order.iter().enumerate() {
            new_index[old] = position;
        }
        let branches = order
            .iter()
            .map(|&old| {
                let mut branch = parsed[old].clone();
                branch.parent = branch.parent.map(|parent| new_index[parent]);
                branch
            })
            .collect();
        Ok(Self { source, branches })
    }

    /// The document form of this trace (what sprig writes as the trace it used).
    pub fn to_document(&self, image: Option<&str>, size: [u32; 2]) -> TraceDocument {
        let round = |value: f64| (value * 1000.0).round() / 1000.0;
        TraceDocument {
            format: Some(TRACE_FORMAT.into()),
            format_version: Some(TRACE_VERSION),
            source: Some(self.source),
            image: image.map(str::to_owned),
            size: Some(size),
            origin: Origin::TopLeft,
            pixel_center: 0.5,
            units: Some("pixels".into()),
            branches: self
                .branches
                .iter()
                .map(|branch| TraceBranch {
                    name: branch.name.clone(),
                    parent: branch.parent.map(|parent| self.branches[parent].name.clone()),
                    attach_s: branch.attach_s.map(round),
                    points: branch
                        .points
                        .iter()
                        .enumerate()
                        .map(|(index, point)| {
                            let mut values = vec![round(point[0]), round(point[1])];
                            if let Some(radii) = &branch.radii {
                                values.push(round(radii[index]));
                            }
                            values
                        })
                        .collect(),
                    preset: (branch.preset != PresetOverride::default()).then(|| branch.preset.clone()),
                })
                .collect(),
        }
    }
}

/// Parents first, otherwise in input order; a cycle is returned as the list of its members.
fn topological_order(branches: &[BranchTrace]) -> Result<Vec<usize>, Vec<usize>> {
    let mut depth = vec![None; branches.len()];
    // Marks the chain being walked: a deep chain costs its length once, not its square.
    let mut on_chain = vec![false; branches.len()];
    for start in 0..branches.len() {
        let mut chain = Vec::new();
        let mut current = start;
        loop {
            if depth[current].is_some() {
                break;
            }
            if on_chain[current] {
                let position = chain.iter().position(|&member| member == current).unwrap_or(0);
                return Err(chain[position..].to_vec());
            }
            on_chain[current] = true;
            chain.push(current);
            match branches[current].parent {
                Some(parent) => current = parent,
                None => break,
            }
        }
        for &member in chain.iter().rev() {
            on_chain[member] = false;
            let parent_depth = branches[member].parent.and_then(|parent| depth[parent]).map_or(0, |d: usize| d + 1);
            depth[member] = Some(parent_depth);
        }
    }
    let mut order: Vec<usize> = (0..branches.len()).collect();
    order.sort_by_key(|&index| (depth[index].unwrap_or(0), index));
    Ok(order)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn document(json: &str) -> TraceDocument {
        serde_json::from_str(json).expect("valid json")
    }

    fn validate(json: &str) -> Result<Trace, String> {
        Trace::validate(&document(json), TraceSource::Json, "t.json", [100, 100])
    }

    #[test]
    fn parents_come_before_children_whatever_the_input_order() {
        let trace = validate(
            r#"{"branches": [
                {"name": "leaf", "parent": "side", "points": [[5, 5], [6, 9]]},
                {"name": "side", "parent": "main", "points": [[5, 5], [9, 9]]},
                {"name": "main", "points": [[1, 1], [2, 2]]}]}"#,
        )
        .expect("valid");
        let names: Vec<&str> = trace.branches.iter().map(|b| b.name.as_str()).collect();
        assert_eq!(names, ["main", "side", "leaf"]);
        assert_eq!(trace.branches[1].parent, Some(0));
        assert_eq!(trace.branches[2].parent, Some(1));
    }

    #[test]
    fn a_cycle_of_parents_is_refused_naming_every_member() {
        let error = validate(
            r#"{"branches": [
                {"name": "a", "parent": "b", "points": [[1, 1], [2, 2]]},
                {"name": "b", "parent": "a", "points": [[1, 1], [2, 2]]}]}"#,
        )
        .expect_err("cycle");
        assert!(error.contains("a -> b") || error.contains("b -> a"), "{error}");
        assert!(error.starts_with("t.json: "), "{error}");
    }

    #[test]
    fn bad_branches_are_refused_with_the_branch_named() {
        for (json, expected) in [
            (
                r#"{"branches": [{"name": "a", "points": [[1, 1]]}]}"#,
                "\"a\" has 1 point(s) but no length: points closer than 0.001 px",
            ),
            (r#"{"branches": [{"name": "a", "points": []}]}"#, "\"a\" has no points"),
            (r#"{"branches": [{"name": "a", "points": [[1, 1], [300, 2]]}]}"#, "outside the 100x100 image"),
            (r#"{"branches": [{"name": "a", "parent": "zz", "points": [[1, 1], [3, 2]]}]}"#, "not a branch"),
            (r#"{"branches": [{"name": "a", "points": [[1, 1, 0], [3, 2, 1]]}]}"#, "radius 0 must be positive"),
            (r#"{"branches": [{"name": "a", "points": [[1], [3, 2]]}]}"#, "found 1 numbers"),
            (r#"{"pixel_center": 0.25, "branches": [{"name": "a", "points": [[1, 1], [3, 2]]}]}"#, "pixel_center"),
            (r#"{"branches": []}"#, "no branches"),
        ] {
            let error = validate(json).expect_err(json);
            assert!(error.contains(expected), "{json}: {error}");
        }
    }

    #[test]
    fn the_limits_follow_the_painting_and_stop_at_the_caps() {
        let small = TraceLimits::for_painting([230, 200]);
        assert_eq!(small.max_length, 16.0 * 430.0);
        assert_eq!(small.max_points, 2 * 6880);
        assert_eq!(small.max_file_bytes, (1 << 20) + 128 * 13_760 + 8 * 46_000);
        assert_eq!(TraceLimits::for_painting([16384, 16384]).max_length, MAX_TRACE_LENGTH);
    }

    #[test]
    fn a_trace_longer_than_the_painting_holds_is_refused_naming_the_branch_at_the_limit() {
        // 100x100: at most 3200 px in all. Two straight branches of 1600 px reach it exactly.
        let zigzag = |name: &str, passes: usize| {
            let points: Vec<String> =
                (0..=passes).map(|pass| format!("[{}, {}]", if pass % 2 == 0 { 10 } else { 90 }, 50)).collect();
            format!(r#"{{"name": "{name}", "points": [{}]}}"#, points.join(", "))
        };
        let at_limit = format!(r#"{{"branches": [{}, {}]}}"#, zigzag("a", 20), zigzag("b", 20));
        assert!(validate(&at_limit).is_ok());
        let over = format!(r#"{{"branches": [{}, {}]}}"#, zigzag("a", 20), zigzag("b", 21));
        let error = validate(&over).expect_err("over the length limit");
        assert!(error.starts_with("t.json: branch \"b\" brings the trace to 3280 px"), "{error}");
        assert!(error.contains("at most 3200 px long in all"), "{error}");
    }

    #[test]
    fn too_many_points_are_refused_before_their_length_is_measured() {
        // 100x100: at most 6400 points, here all on one spot.
        let points = vec!["[5, 5]"; 6401].join(", ");
        let error =
            validate(&format!(r#"{{"branches": [{{"name": "a", "points": [{points}]}}]}}"#)).expect_err("points");
        assert!(error.contains("branch \"a\" brings the trace to 6401 points"), "{error}");
    }

    #[test]
    fn a_deep_chain_of_parents_is_ordered_in_linear_time() {
        let branches: Vec<String> = (0..2000)
            .map(|index| {
                let parent = if index == 0 { String::new() } else { format!(r#""parent": "b{}", "#, index - 1) };
                format!(r#"{{"name": "b{index}", {parent}"points": [[1, 1], [2, 1]]}}"#)
            })
            .rev()
            .collect();
        let trace = validate(&format!(r#"{{"branches": [{}]}}"#, branches.join(", "))).expect("valid");
        let names: Vec<String> = trace.branches.iter().map(|branch| branch.name.clone()).collect();
        assert_eq!(names, (0..2000).map(|index| format!("b{index}")).collect::<Vec<_>>());
    }

    #[test]
    fn unknown_keys_are_refused() {
        let result: Result<TraceDocument, _> =
            serde_json::from_str(r#"{"branches": [{"name": "a", "points": [[1, 1], [3, 2]], "colour": 3}]}"#);
        assert!(result.expect_err("unknown key").to_string().contains("colour"));
    }

    #[test]
    fn bottom_left_origin_and_integer_centres_are_converted() {
        let trace = validate(r#"{"origin": "bottom-left", "pixel_center": 0.0, "branches": [{"name": "a", "points": [[1, 1], [3, 2]]}]}"#)
            .expect("valid");
        assert_eq!(trace.branches[0].points, vec![[1.5, 98.5], [3.5, 97.5]]);
    }

    #[test]
    fn the_written_document_reads_back_as_the_same_trace() {
        let trace = validate(r#"{"branches": [{"name": "a", "points": [[1.25, 1, 2], [3, 2, 2.5]]}, {"name": "b", "parent": "a", "attach_s": 1.5, "points": [[2, 1.5], [5, 5]]}]}"#)
            .expect("valid");
        let written = serde_json::to_string(&trace.to_document(Some("p.tga"), [100, 100])).expect("json");
        let again = Trace::validate(&document(&written), TraceSource::Json, "t.json", [100, 100]).expect("valid");
        assert_eq!(again.branches, trace.branches);
    }
}
