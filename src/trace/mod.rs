//! Plant tracing (digest §3.1-§3.5, §4.1): a painted branch part and its trace become a segment
//! list for the runtime, a straightened strip texture, the trace that was used, and a report.
//!
//! [`trace_part`] is the stage: bytes and settings in, named output files out, no IO. The
//! `sprig trace` command and the asset graph both call it.
//!
//! Pipeline: trace (hand JSON, hand SVG, or automatic from alpha) -> spline spine per branch
//! ([`spline`]) -> thickness from coverage ([`thickness`]) -> segments and presets
//! ([`segments`]) -> straightened strip ([`straighten`]) -> rest-pose re-skin check ([`reskin`]).

// Numeric kernels loop over colour channels and axes by index: clearer than zipped iterators.
#![allow(clippy::needless_range_loop)]

pub mod auto;
pub mod document;
pub mod plant;
pub mod preview;
pub mod raster;
pub mod reskin;
pub mod segments;
pub mod spline;
pub mod straighten;
pub mod svg;
pub mod synthetic;
pub mod thickness;

use std::io::Cursor;

use anyhow::Result;
use serde::{Deserialize, Serialize};
use sprig_runtime::format::ContentHash;
use sprig_runtime::format::plant::{self as format, Branch, Segment, SegmentList, StripRef};

use crate::error::input_error;
use crate::image_io;
use document::{Trace, TraceDocument, TraceSource};
use raster::Raster;
use segments::PhysicsSettings;
use spline::{Spine, SplineKind, wrap_angle};
use straighten::Sampler;
use thickness::ThicknessProfile;

/// Version of what [`trace_part`] writes; bumped whenever its output bytes change for the same
/// input (the asset graph keys on it).
pub const TRACE_STAGE_VERSION: u32 = 2;

/// Every setting of the trace stage. Embeddable in a TOML manifest; unknown keys are errors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TraceSettings {
    /// The spline that smooths a trace.
    pub spline: SplineKind,
    /// The filter that samples the painting when straightening.
    pub sampler: Sampler,
    /// Longest segment, pixels.
    pub max_segment_length: f64,
    /// Largest bend within one segment, degrees.
    pub max_segment_bend_degrees: f64,
    /// Transparent margin kept around the branch in its strip rectangle, on each side, pixels.
    pub strip_margin: f64,
    /// Texels of colour bleed around every rectangle of the strip texture (2 to 4 recommended).
    pub bleed: u32,
    /// Store premultiplied colour in the strip instead of straight colour with edge extension.
    pub premultiplied: bool,
    /// Widest branch that is measured, pixels (the coverage walk stops there).
    pub max_thickness: f64,
    /// Thickness from the painting's coverage, or from the radii of the trace's points.
    pub thickness_from: ThicknessFrom,
    /// Refuse paintings with more pixels than this.
    pub max_pixels: u64,
    pub physics: PhysicsSettings,
    pub growth: GrowthSettings,
    pub gates: QualityGates,
    /// The automatic trace, used when no hand trace is given.
    pub auto: auto::AutoTraceSettings,
}

impl Default for TraceSettings {
    fn default() -> Self {
        Self {
            spline: SplineKind::default(),
            sampler: Sampler::default(),
            max_segment_length: 16.0,
            max_segment_bend_degrees: 10.0,
            strip_margin: 2.0,
            bleed: 3,
            premultiplied: false,
            max_thickness: 128.0,
            thickness_from: ThicknessFrom::default(),
            max_pixels: image_io::DEFAULT_MAX_PIXELS,
            physics: PhysicsSettings::default(),
            growth: GrowthSettings::default(),
            gates: QualityGates::default(),
            auto: auto::AutoTraceSettings::default(),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ThicknessFrom {
    /// The integral of alpha across the branch (accurate to about 0.1 px).
    #[default]
    Coverage,
    /// Twice the radius given with every trace point (falls back to coverage without radii).
    TraceRadius,
}

/// Growth timing (digest §3.4, §3.5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GrowthSettings {
    /// Seconds from the first segment's start to the last one's.
    pub duration: f64,
    /// Time constant of each segment's exponential chase, seconds.
    pub tau: f64,
    /// Top-left corner of the part inside the depth map, pixels, when the depth map covers the
    /// whole plant rather than just this part.
    pub depth_origin: [u32; 2],
}

impl Default for GrowthSettings {
    fn default() -> Self {
        Self { duration: 2.0, tau: 0.25, depth_origin: [0, 0] }
    }
}

/// Gates the user may set; a failed gate makes `sprig trace` exit with 1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct QualityGates {
    /// Lowest acceptable PSNR of the rest-pose re-skin against the painting, dB.
    pub min_reskin_psnr_db: Option<f64>,
    /// Most warnings accepted.
    pub max_warnings: Option<usize>,
}

impl TraceSettings {
    /// Every problem with the settings, as one message naming the setting and its allowed range.
    pub fn validate(&self) -> Result<(), String> {
        let mut problems = Vec::new();
        let mut range = |name: &str, value: f64, low: f64, high: f64| {
            if !(value.is_finite() && value >= low && value <= high) {
                problems.push(format!("{name} = {value} is outside [{low}, {high}]"));
            }
        };
        range("max_segment_length", self.max_segment_length, 1.0, 4096.0);
        range("max_segment_bend_degrees", self.max_segment_bend_degrees, 0.5, 90.0);
        range("strip_margin", self.strip_margin, 0.0, 64.0);
        range("bleed", f64::from(self.bleed), 0.0, 16.0);
        range("max_thickness", self.max_thickness, 1.0, 4096.0);
        range("growth.duration", self.growth.duration, 0.0, 1e6);
        range("growth.tau", self.growth.tau, 1e-4, 1e6);
        if let Some(psnr) = self.gates.min_reskin_psnr_db {
            range("gates.min_reskin_psnr_db", psnr, 0.0, 200.0);
        }
        if self.max_pixels == 0 {
            problems.push("max_pixels must be at least 1".into());
        }
        if let Err(problem) = self.physics.validate() {
            problems.push(problem);
        }
        if let Err(problem) = self.auto.validate() {
            problems.push(problem);
        }
        if problems.is_empty() { Ok(()) } else { Err(problems.join("; ")) }
    }
}

/// One input file: its name (for messages and to pick the format) and its bytes.
#[derive(Debug, Clone, Copy)]
pub struct Source<'a> {
    pub name: &'a str,
    pub bytes: &'a [u8],
}

/// Everything one part is traced from.
#[derive(Debug, Clone, Copy)]
pub struct PartInput<'a> {
    /// The part's name: the segment list's name and the prefix of every output file.
    pub name: &'a str,
    /// The painting (TGA or PNG with alpha).
    pub painting: Source<'a>,
    /// A hand trace (`.svg` or `.json`); without one the part is traced automatically.
    pub trace: Option<Source<'a>>,
    /// A grayscale depth map for the growth order.
    pub depth: Option<Source<'a>>,
    /// Also render the preview PNG.
    pub preview: bool,
}

/// One output file of the stage, named relative to the output folder.
#[derive(Debug, Clone, PartialEq)]
pub struct OutputFile {
    pub name: String,
    pub bytes: Vec<u8>,
}

/// What [`trace_part`] produced.
#[derive(Debug, Clone)]
pub struct TracedPart {
    pub segments: SegmentList,
    pub report: TraceReport,
    /// What the automatic trace found, when it ran.
    pub auto: Option<auto::AutoTraceInfo>,
    /// The files to write, in a fixed order: segment list, strip TGA, strip DDS, trace, report
    /// (, preview).
    pub files: Vec<OutputFile>,
}

pub const REPORT_FORMAT: &str = "sprig-trace-report";
pub const REPORT_VERSION: u32 = 1;

/// The machine-readable report of one traced part.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TraceReport {
    pub format: String,
    pub format_version: u32,
    pub part: String,
    pub trace_source: TraceSource,
    pub branches: Vec<BranchReport>,
    pub warnings: Vec<Warning>,
    /// PSNR of the rest-pose re-skin against the painting (premultiplied RGBA), dB.
    pub reskin_psnr_db: f64,
    pub gates: Vec<GateResult>,
    /// False when any gate failed.
    pub passed: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BranchReport {
    pub name: String,
    pub length: f64,
    pub segments: usize,
    pub thickness_min: f64,
    pub thickness_max: f64,
    /// Largest curvature times half the strip height: 1 means the inner edge folds over.
    pub max_bend: f64,
    pub clipped_tip: bool,
}

/// Something the artist should look at; never fatal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Warning {
    /// Stable kebab-case identifier, e.g. `fold-over`.
    pub code: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub branch: Option<String>,
    /// Where, in part pixels.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub at: Option<[f32; 2]>,
    pub message: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GateResult {
    pub gate: String,
    pub limit: f64,
    pub measured: f64,
    pub passed: bool,
}

/// A branch after the geometric steps, before it is written.
struct BuiltBranch {
    spine: Spine,
    profile: ThicknessProfile,
    cuts: Vec<f64>,
    attach_s: f64,
    parent_segment: Option<u32>,
    rows: usize,
    columns: usize,
}

/// Traces one part. Pure: no IO, deterministic bytes.
pub fn trace_part(input: &PartInput, settings: &TraceSettings) -> Result<TracedPart> {
    settings.validate().map_err(|problem| input_error(format!("trace settings: {problem}")))?;
    let painting_name = input.painting.name;
    let image = image_io::decode(input.painting.bytes, std::path::Path::new(painting_name), settings.max_pixels)?;
    if !image.color().has_alpha() {
        return Err(input_error(format!(
            "{painting_name}: the painting has no alpha channel; tracing needs the branch's coverage in alpha"
        )));
    }
    let painting = Raster::from_image(&image);
    let size = [painting.width as u32, painting.height as u32];
    let mut warnings = Vec::new();

    let mut auto_info: Option<auto::AutoTraceInfo> = None;
    let trace = match input.trace {
        Some(source) => {
            let (trace, image) = read_trace(source, size)?;
            if let Some(warning) = image.and_then(|image| image_mismatch_warning(source.name, &image, painting_name)) {
                warnings.push(warning);
            }
            trace
        }
        None => {
            let (trace, info) = auto::auto_trace(&painting, &settings.auto).map_err(|error| match error {
                auto::AutoTraceError::Empty => input_error(format!(
                    "{painting_name}: no pixel has alpha >= {}; there is no branch to trace",
                    settings.auto.threshold
                )),
                auto::AutoTraceError::Cycle { at } => input_error(format!(
                    "{painting_name}: cannot trace automatically: the branch touches itself near ({:.0}, {:.0}) (a \
                     self-touching curl or a closed loop), which alpha alone cannot disambiguate; give a hand trace \
                     with --trace FILE.svg or FILE.json",
                    at[0], at[1]
                )),
            })?;
            warnings.extend(auto_warnings(input.name, &trace, &info));
            auto_info = Some(info);
            trace
        }
    };
    let trace_file = input.trace.map_or(painting_name, |source| source.name);

    let max_bend = settings.max_segment_bend_degrees.to_radians();
    let mut built: Vec<BuiltBranch> = Vec::with_capacity(trace.branches.len());
    for branch in &trace.branches {
        let spine = Spine::through(&branch.points, settings.spline)
            .map_err(|problem| input_error(format!("{trace_file}: branch {:?} {problem}", branch.name)))?;
        if spine.length() < 1.0 {
            return Err(input_error(format!(
                "{trace_file}: branch {:?} is {:.2} px long; a branch must be at least 1 px long",
                branch.name,
                spine.length()
            )));
        }
        let profile = match (&branch.radii, settings.thickness_from) {
            (Some(radii), ThicknessFrom::TraceRadius) => ThicknessProfile::from_radii(&spine, radii),
            _ => ThicknessProfile::measure(&painting, &spine, settings.max_thickness / 2.0),
        };
        let (attach_s, parent_segment) = match branch.parent {
            None => (0.0, None),
            Some(parent) => {
                let parent_built = &built[parent];
                let parent_length = parent_built.spine.length();
                let attach_s = match branch.attach_s {
                    Some(attach_s) if attach_s > parent_length + 1.0 => {
                        return Err(input_error(format!(
                            "{trace_file}: branch {:?} attaches at s = {attach_s} but its parent {:?} is only {parent_length:.1} px long",
                            branch.name, trace.branches[parent].name
                        )));
                    }
                    Some(attach_s) => attach_s.min(parent_length),
                    None => parent_built.spine.nearest_arc_length(branch.points[0]),
                };
                let segment = parent_built
                    .cuts
                    .windows(2)
                    .position(|pair| attach_s < pair[1])
                    .unwrap_or(parent_built.cuts.len() - 2);
                (attach_s, Some(segment as u32))
            }
        };
        let cuts = segments::cut_points(&spine, settings.max_segment_length, max_bend);
        built.push(BuiltBranch { spine, profile, cuts, attach_s, parent_segment, rows: 0, columns: 0 });
    }
    correct_thickness_at_junctions(&trace, &mut built);
    for branch in &mut built {
        let thickest = branch.profile.max().max(1.0);
        branch.rows = 2 * ((thickest / 2.0 + settings.strip_margin).ceil() as usize).max(1);
        branch.columns = (branch.spine.length().ceil() as usize).max(1);
    }

    // Warnings about the geometry.
    for (branch, built_branch) in trace.branches.iter().zip(&built) {
        if let Some(warning) = fold_over_warning(&branch.name, built_branch) {
            warnings.push(warning);
        }
        if trace.source == TraceSource::Json {
            warnings.extend(coarse_trace_warnings(&branch.name, &branch.points, &built_branch.spine));
        }
    }
    let clipped: Vec<bool> = built.iter().map(|branch| tip_is_clipped(&painting, &branch.spine)).collect();
    for ((branch, built_branch), &is_clipped) in trace.branches.iter().zip(&built).zip(&clipped) {
        if is_clipped {
            let tip = built_branch.spine.at(built_branch.spine.length());
            warnings.push(Warning {
                code: "clipped-tip".into(),
                branch: Some(branch.name.clone()),
                at: Some([tip.position[0] as f32, tip.position[1] as f32]),
                message: format!(
                    "the tip of {:?} touches the image border: the painting may be cut off there",
                    branch.name
                ),
            });
        }
    }

    // Strip layout: one rectangle per branch, stacked, each with a bleed ring.
    let bleed = settings.bleed as usize;
    let strip_width = round_up4(built.iter().map(|b| b.columns + 2 * bleed).max().unwrap_or(1));
    let mut rect_y = Vec::with_capacity(built.len());
    let mut cursor = 0;
    for branch in &built {
        rect_y.push(cursor + bleed);
        cursor += branch.rows + 2 * bleed;
    }
    let strip_height = round_up4(cursor.max(1));
    let mut strip = Raster::new(strip_width, strip_height);
    // One edge extension of the painting serves every branch.
    let mut extended = Raster::new(painting.width, painting.height);
    extended.pixels = straighten::edge_extend(&painting, straighten::EXTEND_MIN_ALPHA);
    for (branch, &y) in built.iter().zip(&rect_y) {
        let straight = straighten::straighten_extended(
            &extended,
            &branch.spine,
            0.0,
            branch.columns,
            branch.rows,
            settings.sampler,
        );
        // Copy with clamp-to-edge into the bleed ring.
        let (x0, y0) = (bleed as i64, y as i64);
        for ty in (y0 - bleed as i64)..(y0 + branch.rows as i64 + bleed as i64) {
            for tx in (x0 - bleed as i64)..(x0 + branch.columns as i64 + bleed as i64) {
                let sx = (tx - x0).clamp(0, branch.columns as i64 - 1) as usize;
                let sy = (ty - y0).clamp(0, branch.rows as i64 - 1) as usize;
                strip.set(tx as usize, ty as usize, straight.get(sx, sy));
            }
        }
    }
    let strip_rgba: Vec<u8> = if settings.premultiplied {
        strip.pixels.iter().flat_map(|texel| texel.map(|value| (value.clamp(0.0, 1.0) * 255.0).round() as u8)).collect()
    } else {
        straighten::edge_extend(&strip, 0.5 / 255.0)
            .iter()
            .flat_map(|texel| texel.map(|value| (value.clamp(0.0, 1.0) * 255.0).round() as u8))
            .collect()
    };

    // Growth order.
    let depth = match input.depth {
        Some(source) => Some(depth_map(source, size, settings.growth.depth_origin, settings.max_pixels)?),
        None => None,
    };

    let strip_file = format!("{}.strip.dds", input.name);
    let strip_tga_file = format!("{}.strip.tga", input.name);
    let mut branches_out: Vec<Branch> = Vec::with_capacity(built.len());
    for (index, (branch, built_branch)) in trace.branches.iter().zip(&built).enumerate() {
        let parent_angle = branch.parent.and_then(|parent| {
            built_branch.parent_segment.map(|segment| f64::from(branches_out[parent].segments[segment as usize].angle))
        });
        let mut previous_angle = parent_angle.unwrap_or(0.0);
        let mut segments_out = Vec::with_capacity(built_branch.cuts.len() - 1);
        let u0 = bleed as f64;
        for pair in built_branch.cuts.windows(2) {
            let (s0, s1) = (pair[0], pair[1]);
            let (a, b) = (built_branch.spine.at(s0).position, built_branch.spine.at(s1).position);
            let chord = spline::sub(b, a);
            let length = spline::norm(chord);
            let angle = chord[1].atan2(chord[0]);
            let turning = wrap_angle(built_branch.spine.angle_at(s1) - built_branch.spine.angle_at(s0));
            let (thickness_start, thickness_end) = (built_branch.profile.at(s0), built_branch.profile.at(s1));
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
        branches_out.push(Branch {
            name: branch.name.clone(),
            parent: branch.parent.map(|parent| parent as u32),
            parent_segment: built_branch.parent_segment,
            attach_s: built_branch.attach_s as f32,
            length: built_branch.spine.length() as f32,
            clipped_tip: clipped[index],
            strip_rect: [bleed as u32, rect_y[index] as u32, built_branch.columns as u32, built_branch.rows as u32],
            segments: segments_out,
        });
    }
    assign_growth(&mut branches_out, depth.as_ref(), &settings.growth);

    let segment_list = SegmentList {
        format: format::SEGMENT_LIST_FORMAT.into(),
        format_version: format::SEGMENT_LIST_VERSION,
        name: input.name.into(),
        source_hash: ContentHash::from_bytes(blake3::hash(input.painting.bytes).as_bytes()),
        image_size: size,
        strip: StripRef {
            file: strip_file.clone(),
            width: strip_width as u32,
            height: strip_height as u32,
            bleed: settings.bleed,
            premultiplied: settings.premultiplied,
        },
        branches: branches_out,
    };

    // The check: skin the strip back in rest pose.
    let texels = reskin::StripTexels {
        width: strip_width,
        height: strip_height,
        rgba: &strip_rgba,
        premultiplied: settings.premultiplied,
    };
    let skinned = reskin::rest_pose(&segment_list, texels);
    let (reskin_psnr_db, errors) = reskin::compare(&painting, &skinned);

    let mut gates = Vec::new();
    if let Some(limit) = settings.gates.min_reskin_psnr_db {
        gates.push(GateResult {
            gate: "min_reskin_psnr_db".into(),
            limit,
            measured: reskin_psnr_db,
            passed: reskin_psnr_db >= limit,
        });
    }
    if let Some(limit) = settings.gates.max_warnings {
        gates.push(GateResult {
            gate: "max_warnings".into(),
            limit: limit as f64,
            measured: warnings.len() as f64,
            passed: warnings.len() <= limit,
        });
    }
    let report = TraceReport {
        format: REPORT_FORMAT.into(),
        format_version: REPORT_VERSION,
        part: input.name.into(),
        trace_source: trace.source,
        branches: trace
            .branches
            .iter()
            .zip(&built)
            .zip(&segment_list.branches)
            .map(|((branch, built_branch), out)| BranchReport {
                name: branch.name.clone(),
                length: built_branch.spine.length(),
                segments: out.segments.len(),
                thickness_min: built_branch.profile.values.iter().copied().fold(f64::INFINITY, f64::min),
                thickness_max: built_branch.profile.max(),
                max_bend: built_branch.spine.max_curvature(0.0, built_branch.spine.length()) * built_branch.rows as f64
                    / 2.0,
                clipped_tip: out.clipped_tip,
            })
            .collect(),
        passed: gates.iter().all(|gate| gate.passed),
        warnings,
        reskin_psnr_db,
        gates,
    };

    let preview_png = if input.preview {
        let branches: Vec<preview::PreviewBranch> = built
            .iter()
            .map(|branch| preview::PreviewBranch { spine: &branch.spine, profile: &branch.profile, cuts: &branch.cuts })
            .collect();
        Some(preview::render(&preview::PreviewInput {
            painting: &painting,
            reskin: &skinned,
            errors: &errors,
            strip_rgba: &strip_rgba,
            segments: &segment_list,
            branches: &branches,
            auto: auto_info.as_ref(),
            warnings: &report.warnings,
            reskin_psnr_db,
        })?)
    } else {
        None
    };
    let trace_document: TraceDocument = trace.to_document(Some(painting_name), size);
    let files = vec![
        OutputFile { name: format!("{}.segments.json", input.name), bytes: json_bytes(&segment_list)? },
        OutputFile { name: strip_tga_file, bytes: encode_tga_rgba(strip_width, strip_height, &strip_rgba)? },
        OutputFile {
            name: strip_file,
            bytes: crate::dds::encode_rgba8(strip_width as u32, strip_height as u32, &[&strip_rgba])?,
        },
        OutputFile { name: format!("{}.trace.json", input.name), bytes: json_bytes(&trace_document)? },
        OutputFile { name: format!("{}.report.json", input.name), bytes: json_bytes(&report)? },
    ];
    let mut files = files;
    if let Some(bytes) = preview_png {
        files.push(OutputFile { name: format!("{}.preview.png", input.name), bytes });
    }
    Ok(TracedPart { segments: segment_list, report, auto: auto_info, files })
}

fn auto_warnings(part: &str, trace: &Trace, info: &auto::AutoTraceInfo) -> Vec<Warning> {
    let mut warnings = vec![Warning {
        code: "auto-trace".into(),
        branch: None,
        at: None,
        message: format!(
            "no hand trace: traced automatically from alpha ({} branches, {} junctions); check the preview and \
             correct {part}.trace.json, then pass it back with --trace",
            trace.branches.len(),
            info.junctions.len()
        ),
    }];
    if !info.pruned_spurs.is_empty() {
        warnings.push(Warning {
            code: "pruned-spurs".into(),
            branch: None,
            at: info.pruned_spurs[0].last().map(|p| [p[0] as f32, p[1] as f32]),
            message: format!(
                "{} short skeleton spurs were pruned as corner or edge noise; a real branch that short is lost",
                info.pruned_spurs.len()
            ),
        });
    }
    if info.specks > 0 {
        warnings.push(Warning {
            code: "specks".into(),
            branch: None,
            at: None,
            message: format!("{} tiny separate pieces of the painting were ignored", info.specks),
        });
    }
    if info.components > 1 {
        warnings.push(Warning {
            code: "several-pieces".into(),
            branch: None,
            at: None,
            message: format!("the painting has {} separate pieces; each became a root branch", info.components),
        });
    }
    warnings
}

fn json_bytes<T: Serialize>(value: &T) -> Result<Vec<u8>> {
    let mut bytes = serde_json::to_vec_pretty(value)?;
    bytes.push(b'\n');
    Ok(bytes)
}

fn round_up4(value: usize) -> usize {
    value.div_ceil(4) * 4
}

/// An uncompressed 32-bit TGA, top row first.
pub fn encode_tga_rgba(width: usize, height: usize, rgba: &[u8]) -> Result<Vec<u8>> {
    let mut bytes = Vec::new();
    image::codecs::tga::TgaEncoder::new(Cursor::new(&mut bytes)).disable_rle().encode(
        rgba,
        width as u32,
        height as u32,
        image::ExtendedColorType::Rgba8,
    )?;
    Ok(bytes)
}

/// Parses a hand trace by its extension (`.svg` or `.json`), or by its first byte; also returns
/// the painting a JSON trace says it was drawn on.
fn read_trace(source: Source, size: [u32; 2]) -> Result<(Trace, Option<String>)> {
    let lower = source.name.to_ascii_lowercase();
    let looks_json = source.bytes.iter().find(|b| !b.is_ascii_whitespace()) == Some(&b'{');
    if lower.ends_with(".json") || (!lower.ends_with(".svg") && looks_json) {
        let document: TraceDocument = serde_json::from_slice(source.bytes)
            .map_err(|error| input_error(format!("{}: not a valid trace: {error}", source.name)))?;
        let trace = Trace::validate(&document, TraceSource::Json, source.name, size).map_err(input_error)?;
        Ok((trace, document.image))
    } else {
        let document = svg::read_svg(source.bytes, source.name, size).map_err(input_error)?;
        Ok((Trace::validate(&document, TraceSource::Svg, source.name, size).map_err(input_error)?, None))
    }
}

/// A trace whose `"image"` names another painting (by file name) was probably passed with the
/// wrong part; its points may still fit inside this one, so it is a warning, not an error.
fn image_mismatch_warning(trace_file: &str, image: &str, painting: &str) -> Option<Warning> {
    let file_name = |path: &str| path.rsplit(['/', '\\']).next().unwrap_or(path).to_string();
    (file_name(image) != file_name(painting)).then(|| Warning {
        code: "trace-image-mismatch".into(),
        branch: None,
        at: None,
        message: format!(
            "{trace_file} says it traces {image:?}, but it was given with {:?}; check that it is this part's trace",
            file_name(painting)
        ),
    })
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
        let at = branch.spine.at(s).position;
        Warning {
            code: "fold-over".into(),
            branch: Some(name.into()),
            at: Some([at[0] as f32, at[1] as f32]),
            message: format!(
                "{name:?} bends so tightly at s = {s:.0} px (curvature x half width = {bend:.2}) that its inner edge \
                 folds over; no sampler can recover the texture there"
            ),
        }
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
    vec![Warning {
        code: "coarse-trace".into(),
        branch: Some(name.into()),
        at: Some([at[0] as f32, at[1] as f32]),
        message: format!(
            "{name:?}: trace points are {ratio:.1}x farther apart than half the local bend radius near ({:.0}, {:.0}); \
             add points there (spacing <= R/2 keeps the straightened strip above 40 dB)",
            at[0], at[1]
        ),
    }]
}

/// The tip touches the border when the spine ends within 1.5 px of it and the painting is still
/// covered there.
fn tip_is_clipped(painting: &Raster, spine: &Spine) -> bool {
    let tip = spine.at(spine.length()).position;
    let (width, height) = (painting.width as f64, painting.height as f64);
    let near = tip[0] < 1.5 || tip[1] < 1.5 || tip[0] > width - 1.5 || tip[1] > height - 1.5;
    near && painting.alpha_bilinear(tip[0].clamp(0.5, width - 0.5), tip[1].clamp(0.5, height - 0.5)) > 0.25
}

/// A depth map as brightness in [0, 1] over the part's pixels.
struct DepthMap {
    width: usize,
    height: usize,
    values: Vec<f32>,
}

impl DepthMap {
    /// Bilinear brightness at a part point, clamped to the map.
    fn at(&self, point: [f32; 2]) -> f64 {
        let x = (f64::from(point[0]) - 0.5).clamp(0.0, self.width as f64 - 1.0);
        let y = (f64::from(point[1]) - 0.5).clamp(0.0, self.height as f64 - 1.0);
        let (ix, iy) = (x.floor() as usize, y.floor() as usize);
        let (jx, jy) = ((ix + 1).min(self.width - 1), (iy + 1).min(self.height - 1));
        let (tx, ty) = (x - ix as f64, y - iy as f64);
        let value = |x: usize, y: usize| f64::from(self.values[y * self.width + x]);
        let top = value(ix, iy) * (1.0 - tx) + value(jx, iy) * tx;
        let bottom = value(ix, jy) * (1.0 - tx) + value(jx, jy) * tx;
        top * (1.0 - ty) + bottom * ty
    }
}

fn depth_map(source: Source, part_size: [u32; 2], origin: [u32; 2], max_pixels: u64) -> Result<DepthMap> {
    let image = image_io::decode(source.bytes, std::path::Path::new(source.name), max_pixels)?;
    let coverage = image_io::coverage(&image, image_io::Channel::Luma, std::path::Path::new(source.name))?;
    let (width, height) = (coverage.width as u32, coverage.height as u32);
    if origin[0] + part_size[0] > width || origin[1] + part_size[1] > height {
        return Err(input_error(format!(
            "{}: the depth map is {width}x{height}, too small for the {}x{} part at ({}, {}); give a depth map of the \
             part's size, or of the whole plant with growth.depth_origin set",
            source.name, part_size[0], part_size[1], origin[0], origin[1]
        )));
    }
    let mut values = Vec::with_capacity((part_size[0] * part_size[1]) as usize);
    for y in 0..part_size[1] {
        for x in 0..part_size[0] {
            values.push(coverage.at((x + origin[0]) as usize, (y + origin[1]) as usize));
        }
    }
    Ok(DepthMap { width: part_size[0] as usize, height: part_size[1] as usize, values })
}

/// Growth start times (digest §3.5): from a depth map, bright first, t = duration * (1 - b) at the
/// segment's start; without one, by distance from the part's root along the branches. Either way
/// a segment never starts before the one it grows from.
fn assign_growth(branches: &mut [Branch], depth: Option<&DepthMap>, growth: &GrowthSettings) {
    // Path distance of each branch's base from the part's root.
    let mut base_distance = vec![0.0f64; branches.len()];
    for index in 0..branches.len() {
        if let Some(parent) = branches[index].parent {
            base_distance[index] = base_distance[parent as usize] + f64::from(branches[index].attach_s);
        }
    }
    let farthest = branches
        .iter()
        .zip(&base_distance)
        .map(|(branch, base)| base + f64::from(branch.length))
        .fold(0.0, f64::max)
        .max(1e-9);
    for index in 0..branches.len() {
        let inherited = match (branches[index].parent, branches[index].parent_segment) {
            (Some(parent), Some(segment)) => branches[parent as usize].segments[segment as usize].growth_start,
            _ => 0.0,
        };
        let mut previous = inherited;
        for segment in &mut branches[index].segments {
            let time = match depth {
                Some(depth) => growth.duration * (1.0 - depth.at(segment.start)).clamp(0.0, 1.0),
                None => growth.duration * (base_distance[index] + f64::from(segment.s_range[0])) / farthest,
            } as f32;
            segment.growth_start = time.max(previous);
            previous = segment.growth_start;
        }
    }
}
