//! Plant tracing (docs/techniques.md §3.1-§3.5, §4.1): a painted branch part and its trace become
//! a segment list for the runtime, a straightened strip texture, the trace that was used, and a
//! report.
//!
//! [`trace_part`] is the stage: bytes and settings in, named output files out, no IO. The
//! `sprig trace` command and the asset graph both call it. This file holds the stage's input and
//! output types and its steps in order; each step lives in a file of its own:
//!
//! - read the painting and the trace (hand JSON, hand SVG, or automatic from alpha: [`auto`]);
//! - per branch, a spline spine ([`spline`]), thickness from coverage ([`thickness`]), the
//!   attachment and the segment cuts ([`segments`]), all in `geometry.rs`;
//! - warnings about the trace and the geometry (`warnings.rs`);
//! - the strip texture, straightened ([`straighten`]) and packed (`strip.rs`);
//! - the segment list (`segment_list.rs`) with growth times (`growth.rs`);
//! - the rest-pose re-skin check ([`reskin`]), the report and its gates (`report.rs`), the
//!   preview ([`preview`]) and the files' bytes (`encode.rs`).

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

mod encode;
mod geometry;
mod growth;
mod read;
mod report;
mod segment_list;
mod settings;
mod strip;
mod warnings;

pub use encode::encode_tga_rgba;
pub use report::{BranchReport, GateResult, REPORT_FORMAT, REPORT_VERSION, TraceReport, Warning};
pub use settings::{GrowthSettings, QualityGates, ThicknessFrom, TraceSettings};

use anyhow::Result;
use sprig_runtime::format::plant::SegmentList;

use crate::error::input_error;
use auto::AutoTraceInfo;
use document::Trace;
use encode::json_bytes;
use geometry::BuiltBranch;
use raster::Raster;
use strip::Strip;
use warnings::{auto_warnings, geometry_warnings, ignored_shapes_warning, image_mismatch_warning};

/// Version of what [`trace_part`] writes; bumped whenever its output bytes change for the same
/// input (the asset graph keys on it).
pub const TRACE_STAGE_VERSION: u32 = 3;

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
    pub auto: Option<AutoTraceInfo>,
    /// The files to write, in a fixed order: segment list, strip TGA, strip DDS, trace, report
    /// (, preview).
    pub files: Vec<OutputFile>,
}

/// Traces one part. Pure: no IO, deterministic bytes.
pub fn trace_part(input: &PartInput, settings: &TraceSettings) -> Result<TracedPart> {
    settings.validate().map_err(|problem| input_error(format!("trace settings: {problem}")))?;
    let (painting, notes) = read::painting(input.painting.name, input.painting.bytes, settings.max_pixels)?;
    let size = [painting.width as u32, painting.height as u32];
    let TraceUsed { trace, auto, mut warnings } = trace_used(input, &painting, settings)?;
    warnings.splice(0..0, notes.into_iter().map(|note| Warning::part("painting-read", note)));
    let trace_file = input.trace.map_or(input.painting.name, |source| source.name);
    let built = geometry::build_branches(&trace, &painting, trace_file, settings)?;
    warnings.extend(geometry_warnings(&trace, &built, &painting));
    let names: Vec<&str> = trace.branches.iter().map(|branch| branch.name.as_str()).collect();
    strip::check_size(&painting, &built, &names, settings, trace_file).map_err(input_error)?;
    let strip = strip::pack_strip(&painting, &built, settings);
    let depth = input
        .depth
        .map(|source| {
            growth::depth_map(source.name, source.bytes, size, settings.growth.depth_origin, settings.max_pixels)
        })
        .transpose()?;
    let mut branches = segment_list::branches(&trace, &built, &strip.rect_y, settings);
    growth::assign_growth(&mut branches, depth.as_ref(), &settings.growth);
    let segments = segment_list::segment_list(input.name, input.painting.bytes, size, &strip, settings, branches);
    let reskin = reskin_check(&painting, &segments, &strip, settings.premultiplied);
    let report = report::report(input.name, &trace, &built, &segments, warnings, reskin.psnr_db, &settings.gates);
    let preview = if input.preview {
        Some(preview_png(&painting, &built, &strip, &reskin, &segments, auto.as_ref(), &report)?)
    } else {
        None
    };
    let files = output_files(input, size, &trace, &segments, &strip, &report, preview)?;
    Ok(TracedPart { segments, report, auto, files })
}

/// The trace a part is traced with, what the automatic trace found when it ran, and the
/// warnings about either.
struct TraceUsed {
    trace: Trace,
    auto: Option<AutoTraceInfo>,
    warnings: Vec<Warning>,
}

/// The hand trace when one is given, else the automatic trace of the painting's alpha.
fn trace_used(input: &PartInput, painting: &Raster, settings: &TraceSettings) -> Result<TraceUsed> {
    let size = [painting.width as u32, painting.height as u32];
    match input.trace {
        Some(source) => {
            let svg_options = svg::SvgOptions { ignore_closed: settings.ignore_closed };
            let read::HandTrace { trace, image, ignored } =
                read::hand_trace(source.name, source.bytes, size, svg_options)?;
            let mut warnings: Vec<Warning> = image
                .and_then(|image| image_mismatch_warning(source.name, &image, input.painting.name))
                .into_iter()
                .collect();
            warnings.extend(ignored_shapes_warning(source.name, &ignored));
            Ok(TraceUsed { trace, auto: None, warnings })
        }
        None => {
            let settings = &settings.auto;
            let (trace, info) = auto::auto_trace(painting, settings)
                .map_err(|error| read::auto_trace_error(input.painting.name, settings.threshold, error))?;
            let warnings = auto_warnings(input.name, &trace, &info);
            Ok(TraceUsed { trace, auto: Some(info), warnings })
        }
    }
}

/// The check: the strip skinned back onto the part in rest pose, and how far that is from the
/// painting (PSNR, and the error of every pixel).
struct Reskin {
    skinned: Raster,
    psnr_db: f64,
    errors: Vec<f32>,
}

fn reskin_check(painting: &Raster, segments: &SegmentList, strip: &Strip, premultiplied: bool) -> Reskin {
    let skinned = reskin::rest_pose(segments, strip.texels(premultiplied));
    let (psnr_db, errors) = reskin::compare(painting, &skinned);
    Reskin { skinned, psnr_db, errors }
}

fn preview_png(
    painting: &Raster,
    built: &[BuiltBranch],
    strip: &Strip,
    reskin: &Reskin,
    segments: &SegmentList,
    auto: Option<&AutoTraceInfo>,
    report: &TraceReport,
) -> Result<Vec<u8>> {
    let branches: Vec<preview::PreviewBranch> = built
        .iter()
        .map(|branch| preview::PreviewBranch { spine: &branch.spine, profile: &branch.profile, cuts: &branch.cuts })
        .collect();
    preview::render(&preview::PreviewInput {
        painting,
        reskin: &reskin.skinned,
        errors: &reskin.errors,
        strip_rgba: &strip.rgba,
        segments,
        branches: &branches,
        auto,
        warnings: &report.warnings,
        reskin_psnr_db: reskin.psnr_db,
    })
}

/// The stage's files in their fixed order: segment list, strip TGA, strip DDS, trace, report
/// (, preview).
fn output_files(
    input: &PartInput,
    size: [u32; 2],
    trace: &Trace,
    segments: &SegmentList,
    strip: &Strip,
    report: &TraceReport,
    preview: Option<Vec<u8>>,
) -> Result<Vec<OutputFile>> {
    let trace_document = trace.to_document(Some(input.painting.name), size);
    let mut files = vec![
        OutputFile { name: format!("{}.segments.json", input.name), bytes: json_bytes(segments)? },
        OutputFile {
            name: format!("{}.strip.tga", input.name),
            bytes: encode_tga_rgba(strip.width, strip.height, &strip.rgba)?,
        },
        OutputFile {
            name: segments.strip.file.clone(),
            bytes: crate::dds::encode_rgba8(strip.width as u32, strip.height as u32, &[&strip.rgba])?,
        },
        OutputFile { name: format!("{}.trace.json", input.name), bytes: json_bytes(&trace_document)? },
        OutputFile { name: format!("{}.report.json", input.name), bytes: json_bytes(report)? },
    ];
    if let Some(bytes) = preview {
        files.push(OutputFile { name: format!("{}.preview.png", input.name), bytes });
    }
    Ok(files)
}
