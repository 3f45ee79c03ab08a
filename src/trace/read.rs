//! Reading a part's inputs: the painting (which must carry the branch's coverage in alpha), a hand
//! trace (SVG or JSON), and the automatic trace's refusals as input errors.

use std::path::Path;

use anyhow::Result;

use super::auto::AutoTraceError;
use super::document::{Trace, TraceDocument, TraceLimits, TraceSource};
use super::raster::Raster;
use super::svg;
use crate::error::input_error;
use crate::image_io;

/// Decodes the painting `name`; refuses one without alpha. Also returns the decoder's notes.
pub(super) fn painting(name: &str, bytes: &[u8], max_pixels: u64) -> Result<(Raster, Vec<String>)> {
    let image_io::DecodedImage { image, notes } = image_io::decode_with_notes(bytes, Path::new(name), max_pixels)?;
    if !image.color().has_alpha() {
        return Err(input_error(format!(
            "{name}: the painting has no alpha channel; tracing needs the branch's coverage in alpha"
        )));
    }
    Ok((Raster::from_image(&image), notes))
}

/// A hand trace read: the trace, the painting a JSON trace says it was drawn on, and the SVG
/// elements skipped with `ignore_closed`.
pub(super) struct HandTrace {
    pub(super) trace: Trace,
    pub(super) image: Option<String>,
    pub(super) ignored: Vec<String>,
}

/// Parses a hand trace by its extension (`.svg` or `.json`), or by its first byte.
pub(super) fn hand_trace(name: &str, bytes: &[u8], size: [u32; 2], svg_options: svg::SvgOptions) -> Result<HandTrace> {
    TraceLimits::for_painting(size).check_file_size(name, bytes.len(), size).map_err(input_error)?;
    let lower = name.to_ascii_lowercase();
    let looks_json = bytes.iter().find(|b| !b.is_ascii_whitespace()) == Some(&b'{');
    if lower.ends_with(".json") || (!lower.ends_with(".svg") && looks_json) {
        let document: TraceDocument = serde_json::from_slice(bytes)
            .map_err(|error| input_error(format!("{name}: not a valid trace: {error}")))?;
        let trace = Trace::validate(&document, TraceSource::Json, name, size).map_err(input_error)?;
        Ok(HandTrace { trace, image: document.image, ignored: Vec::new() })
    } else {
        let read = svg::read_svg_with(bytes, name, size, svg_options).map_err(input_error)?;
        let trace = Trace::validate(&read.document, TraceSource::Svg, name, size).map_err(input_error)?;
        Ok(HandTrace { trace, image: None, ignored: read.ignored })
    }
}

/// Why the painting `painting` cannot be traced automatically, as bad input.
pub(super) fn auto_trace_error(painting: &str, threshold: f64, error: AutoTraceError) -> anyhow::Error {
    match error {
        AutoTraceError::Empty => {
            input_error(format!("{painting}: no pixel has alpha >= {threshold}; there is no branch to trace"))
        }
        AutoTraceError::Cycle { at, around: Some(hole) } if hole.is_hole_in_the_paint() => input_error(format!(
            "{painting}: cannot trace automatically: the skeleton loops near ({:.0}, {:.0}) around a hole in the \
             paint ({} transparent px, {} px across, centred at ({:.1}, {:.1}), inside a branch {:.0} px wide), \
             larger than the holes filled automatically (auto.max_hole_pixels, auto.max_hole_fraction x the \
             branch width); paint the hole over, raise those settings, or give a hand trace with --trace FILE.svg or FILE.json",
            at[0], at[1], hole.pixels, hole.extent, hole.centre[0], hole.centre[1], hole.branch_width
        )),
        AutoTraceError::Cycle { at, around } => input_error(format!(
            "{painting}: cannot trace automatically: the branch touches itself near ({:.0}, {:.0}){} (a real \
             self-touching curl or a closed ring, not a hole in the paint), which alpha alone cannot disambiguate; \
             give a hand trace with --trace FILE.svg or FILE.json",
            at[0],
            at[1],
            around.map_or(String::new(), |hole| format!(
                ", enclosing a transparent area of {} px centred at ({:.1}, {:.1}), {} px across in a branch {:.0} px wide",
                hole.pixels, hole.centre[0], hole.centre[1], hole.extent, hole.branch_width
            ))
        )),
    }
}
