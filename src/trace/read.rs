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

/// Decodes the painting `name`; refuses one without alpha.
pub(super) fn painting(name: &str, bytes: &[u8], max_pixels: u64) -> Result<Raster> {
    let image = image_io::decode(bytes, Path::new(name), max_pixels)?;
    if !image.color().has_alpha() {
        return Err(input_error(format!(
            "{name}: the painting has no alpha channel; tracing needs the branch's coverage in alpha"
        )));
    }
    Ok(Raster::from_image(&image))
}

/// Parses a hand trace by its extension (`.svg` or `.json`), or by its first byte; also returns
/// the painting a JSON trace says it was drawn on.
pub(super) fn hand_trace(name: &str, bytes: &[u8], size: [u32; 2]) -> Result<(Trace, Option<String>)> {
    TraceLimits::for_painting(size).check_file_size(name, bytes.len(), size).map_err(input_error)?;
    let lower = name.to_ascii_lowercase();
    let looks_json = bytes.iter().find(|b| !b.is_ascii_whitespace()) == Some(&b'{');
    if lower.ends_with(".json") || (!lower.ends_with(".svg") && looks_json) {
        let document: TraceDocument = serde_json::from_slice(bytes)
            .map_err(|error| input_error(format!("{name}: not a valid trace: {error}")))?;
        let trace = Trace::validate(&document, TraceSource::Json, name, size).map_err(input_error)?;
        Ok((trace, document.image))
    } else {
        let document = svg::read_svg(bytes, name, size).map_err(input_error)?;
        Ok((Trace::validate(&document, TraceSource::Svg, name, size).map_err(input_error)?, None))
    }
}

/// Why the painting `painting` cannot be traced automatically, as bad input.
pub(super) fn auto_trace_error(painting: &str, threshold: f64, error: AutoTraceError) -> anyhow::Error {
    match error {
        AutoTraceError::Empty => {
            input_error(format!("{painting}: no pixel has alpha >= {threshold}; there is no branch to trace"))
        }
        AutoTraceError::Cycle { at } => input_error(format!(
            "{painting}: cannot trace automatically: the branch touches itself near ({:.0}, {:.0}) (a self-touching \
             curl or a closed loop), which alpha alone cannot disambiguate; give a hand trace with --trace FILE.svg \
             or FILE.json",
            at[0], at[1]
        )),
    }
}
