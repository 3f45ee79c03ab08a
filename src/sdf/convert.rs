//! The distance-field stage as one pure function: source bytes and settings in, encoded files
//! out. `sprig sdf` and the asset graph both call [`convert`]; neither duplicates any of it.

use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use sprig_runtime::format::ContentHash;
use sprig_runtime::format::sdf::{self as format, SdfChannel, SdfPayload, SdfSidecar};

use super::resample::{self, Fidelity};
use super::settings::{MAX_SIDE, SdfSettings};
use super::{Field, quantize};
use crate::dds::{self, A8Header};
use crate::error::input_error;
use crate::image_io::{self, Channel};
use crate::mask::{Coverage, Mask};
use crate::pfm;

/// Bumped whenever [`convert`] may produce different bytes from the same source and settings, so
/// the asset graph knows its outputs are stale.
pub const SDF_STAGE_VERSION: u32 = 2;

/// What one output file holds, chosen by its file name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum OutputKind {
    /// `.pfm`: the float field, lossless.
    Pfm,
    /// `.tga`: the 8-bit encoding as grayscale.
    Tga,
    /// `.dds`: the 8-bit encoding as A8, legacy header or DX10 (`dx10`), optional mips.
    Dds,
    /// `.r32f.dds`: the float field as DX10 R32_FLOAT, optional mips.
    DdsR32f,
}

impl OutputKind {
    /// The kind for a file name, by its (case-insensitive) extension.
    pub fn for_file_name(name: &str) -> Option<Self> {
        let name = name.to_ascii_lowercase();
        if name.ends_with(".r32f.dds") {
            Some(Self::DdsR32f)
        } else if name.ends_with(".dds") {
            Some(Self::Dds)
        } else if name.ends_with(".tga") {
            Some(Self::Tga)
        } else if name.ends_with(".pfm") {
            Some(Self::Pfm)
        } else {
            None
        }
    }

    fn payload(self, settings: &SdfSettings) -> SdfPayload {
        match self {
            Self::Pfm => SdfPayload::PfmF32,
            Self::Tga => SdfPayload::TgaL8,
            Self::Dds if settings.dx10 => SdfPayload::DdsA8Dx10,
            Self::Dds => SdfPayload::DdsA8,
            Self::DdsR32f => SdfPayload::DdsR32F,
        }
    }
}

/// One requested output: its kind and the file name the sidecar will point at.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OutputRequest {
    pub kind: OutputKind,
    /// File name of the payload (no folder); its sidecar is this name plus `.json`.
    pub file_name: String,
}

impl OutputRequest {
    /// The request for writing to `path`; an unknown extension is an input error naming it.
    pub fn for_path(path: &Path) -> Result<Self> {
        let file_name = path.file_name().map(|name| name.to_string_lossy().into_owned()).unwrap_or_default();
        let kind = OutputKind::for_file_name(&file_name).ok_or_else(|| {
            input_error(format!(
                "{}: unknown output extension; use .pfm (float), .tga (8-bit), .dds (A8) or .r32f.dds (float DDS)",
                path.display()
            ))
        })?;
        Ok(Self { kind, file_name })
    }
}

/// One encoded output and its sidecar.
#[derive(Debug, Clone)]
pub struct ConvertedFile {
    pub kind: OutputKind,
    pub file_name: String,
    /// Empty when the bytes went to a [`PartSink`] instead (`streamed`).
    pub payload: Vec<u8>,
    /// The payload was handed to [`convert_streaming`]'s sink as it was encoded.
    pub streamed: bool,
    /// `file_name` + `.json`.
    pub sidecar_file_name: String,
    /// The sidecar as pretty JSON with a final newline.
    pub sidecar_json: Vec<u8>,
    pub sidecar: SdfSidecar,
}

/// Everything [`convert`] produced: the files, in request order, and what it measured.
#[derive(Debug, Clone)]
pub struct Conversion {
    pub files: Vec<ConvertedFile>,
    pub summary: ConversionSummary,
}

/// Facts about one conversion, for people and for CI (`sprig sdf --json`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ConversionSummary {
    pub source_width: u32,
    pub source_height: u32,
    pub width: u32,
    pub height: u32,
    pub method: &'static str,
    pub subpixel: bool,
    pub channel: Channel,
    pub inside_pixels: u64,
    /// Levels written into DDS outputs (1 without `mips`).
    pub mip_count: u32,
    /// When the field was resampled: the source mask against the small field magnified back
    /// (bilinear, thresholded at 0), for the float field and for its 8-bit encoding.
    pub fidelity: Option<FidelityReport>,
    /// Wall time of the distance transform alone, in milliseconds.
    pub transform_ms: f64,
    /// How the source was read where it matters (a declared alpha bit that holds nothing, ...).
    pub notes: Vec<String>,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FidelityReport {
    pub float: Fidelity,
    pub a8: Fidelity,
}

/// The decoded source: its mask (thresholded coverage), the coverage itself when the transform
/// needs it (`subpixel`), and the channel.
#[derive(Debug, Clone)]
pub struct Source {
    pub coverage: Option<Coverage>,
    pub mask: Mask,
    /// How many pixels of `mask` are inside.
    pub inside_pixels: usize,
    pub channel: Channel,
    /// Notes from decoding the source ([`image_io::DecodedImage::notes`]).
    pub notes: Vec<String>,
}

/// Decodes `source` (TGA or PNG bytes; `source_name` names it in errors and gives the format when
/// the bytes do not) into coverage and mask, with every input check of [`convert`].
pub fn decode_source(source: &[u8], source_name: &Path, settings: &SdfSettings) -> Result<Source> {
    check_settings(settings)?;
    let gray = matches!(settings.channel, None | Some(Channel::Luma | Channel::Luma601));
    if !settings.subpixel
        && gray
        && let Some((mask, inside_pixels)) =
            image_io::raw_gray_tga_mask(source, source_name, settings.threshold, settings.max_pixels, MAX_SIDE)
    {
        // Gray pixels read as L under either luma weighting.
        let channel = settings.channel.unwrap_or(Channel::Luma);
        return Ok(Source { coverage: None, mask, inside_pixels, channel, notes: Vec::new() });
    }
    let image_io::DecodedImage { image, notes } =
        image_io::decode_with_notes(source, source_name, settings.max_pixels)?;
    if image.width() > MAX_SIDE || image.height() > MAX_SIDE {
        return Err(input_error(format!(
            "{}: the image is {}x{}; sides over {MAX_SIDE} pixels are not supported",
            source_name.display(),
            image.width(),
            image.height()
        )));
    }
    let channel = settings.channel.unwrap_or_else(|| image_io::default_channel(&image));
    let (coverage, mask) = if settings.subpixel {
        let coverage = image_io::coverage(&image, channel, source_name)?;
        let mask = coverage.threshold(settings.threshold);
        (Some(coverage), mask)
    } else {
        (None, image_io::mask(&image, channel, settings.threshold, source_name)?)
    };
    let inside_pixels = mask.inside_count();
    Ok(Source { coverage, mask, inside_pixels, channel, notes })
}

/// The field at source resolution, before any resampling: what the tests compare.
pub fn source_field(source: &[u8], source_name: &Path, settings: &SdfSettings) -> Result<Field> {
    let decoded = decode_source(source, source_name, settings)?;
    Ok(transform(&decoded, settings))
}

fn transform(source: &Source, settings: &SdfSettings) -> Field {
    if let Some(coverage) = source.coverage.as_ref().filter(|_| settings.subpixel) {
        super::subpixel::signed_field(coverage)
    } else {
        super::signed_field(&source.mask, settings.method)
    }
}

fn check_settings(settings: &SdfSettings) -> Result<()> {
    settings.validate().map_err(|error| input_error(format!("invalid sdf settings: {error}")))
}

/// Where [`convert_streaming`] hands a lone 8-bit output's bytes as they are encoded, in parts
/// (`sprig sdf` writes them to the output file while the rest is still being encoded).
pub trait PartSink: Sync {
    /// A buffer of `len` bytes to fill and hand back with [`Self::put`]; its contents do not matter.
    fn buffer(&self, len: usize) -> Vec<u8> {
        vec![0; len]
    }

    /// `part` holds the file's bytes from `offset` on. Called from any thread and in any order;
    /// the parts of one file cover it exactly once.
    fn put(&self, offset: u64, part: Vec<u8>) -> Result<()>;
}

/// [`convert_streaming`] with every payload in memory.
pub fn convert(
    source: &[u8],
    source_name: &Path,
    settings: &SdfSettings,
    outputs: &[OutputRequest],
) -> Result<Conversion> {
    convert_streaming(source, source_name, settings, outputs, None)
}

/// Converts one mask into the requested outputs, each with its sidecar. Does no IO.
///
/// `source` holds the bytes of a TGA or PNG file and `source_name` its name (for messages, and for
/// the format of TGA files, which have no magic number). The settings are validated first; every
/// problem with them or with the source is an [`crate::error::InputError`] (exit code 2) naming the setting or
/// the file. The field is computed at source resolution with `settings.method` (or the
/// coverage-aware transform with `subpixel`), resampled to `size` / `downsample` when set
/// (Green 2007), and encoded per request: PFM and R32F hold distances, TGA and A8 DDS the 8-bit
/// encoding with `spread`. DDS outputs carry the full mip chain with `mips`. Deterministic: the
/// same bytes for the same input and settings, whatever the thread count.
///
/// With a `sink`, a lone A8 DDS (no mips) or TGA at source size goes to it part by part as its
/// rows are encoded, and its [`ConvertedFile::payload`] is left empty (`streamed`); the sink's
/// errors end the conversion. Every other payload is in memory as without one.
pub fn convert_streaming(
    source: &[u8],
    source_name: &Path,
    settings: &SdfSettings,
    outputs: &[OutputRequest],
    sink: Option<&dyn PartSink>,
) -> Result<Conversion> {
    check_settings(settings)?;
    for (index, request) in outputs.iter().enumerate() {
        if outputs[..index].iter().any(|earlier| earlier.file_name == request.file_name) {
            return Err(input_error(format!("output {} is requested twice", request.file_name)));
        }
    }
    // The source hash needs only the bytes: on another thread while the mask is decoded, which
    // is serial, rather than beside the transform, whose bands want every thread.
    let (decoded, source_hash) = rayon::join(
        || decode_source(source, source_name, settings),
        || ContentHash::from_bytes(blake3::hash(source).as_bytes()),
    );
    let decoded = decoded?;
    let (source_width, source_height) = (decoded.mask.width as u32, decoded.mask.height as u32);
    let (width, height) = settings
        .output_size(source_width, source_height)
        .map_err(|error| input_error(format!("{}: {error}", source_name.display())))?;

    let resized = (width, height) != (source_width, source_height);
    // A lone 8-bit output at source size is quantised straight into its file's buffer.
    let one_pass = match outputs {
        [request] if !resized && !settings.subpixel => match request.kind {
            OutputKind::Dds if !settings.mips => Some(OnePass::A8Dds(a8_header(settings))),
            OutputKind::Tga => Some(OnePass::Tga),
            _ => None,
        },
        _ => None,
    };
    let milliseconds_since = |started: Instant| started.elapsed().as_secs_f64() * 1e3;
    let started = Instant::now();
    let (encoded, transform_ms) = if let Some(one_pass) = one_pass {
        let payload = match sink {
            Some(sink) => {
                let (method, spread) = (settings.method, settings.spread);
                streamed_in_one_pass(&decoded.mask, method, spread, one_pass, sink, PART_BYTES)
                    .map(|()| Encoded::Streamed)
            }
            None => {
                quantised_in_one_pass(&decoded.mask, settings.method, settings.spread, one_pass).map(Encoded::Quantised)
            }
        };
        (payload, milliseconds_since(started))
    } else {
        let field = transform(&decoded, settings);
        let transform_ms = milliseconds_since(started);
        (Ok(Encoded::Fields(Box::new(levels(field, &decoded.mask, width, height, settings, outputs)))), transform_ms)
    };
    let mut encoded = encoded?;
    let scale =
        resample::distance_scale(source_width as usize, source_height as usize, width as usize, height as usize);
    let wants_dds = outputs.iter().any(|request| matches!(request.kind, OutputKind::Dds | OutputKind::DdsR32f));
    let mip_count = if settings.mips { format::full_mip_count(width, height) } else { 1 };
    let fidelity = match &encoded {
        Encoded::Fields(levels) => levels.fidelity,
        Encoded::Quantised(_) | Encoded::Streamed => None,
    };

    let empty_mask_value = super::empty_mask_value(source_width as usize, source_height as usize) * scale;
    let mut files = Vec::with_capacity(outputs.len());
    for request in outputs {
        let payload_kind = request.kind.payload(settings);
        let streamed = matches!(encoded, Encoded::Streamed);
        let (payload, file_mip_count) = match &mut encoded {
            Encoded::Quantised(payload) => (std::mem::take(payload), 1),
            Encoded::Streamed => (Vec::new(), 1),
            Encoded::Fields(levels) => levels.payload(request.kind, width, height, settings)?,
        };
        let sidecar = SdfSidecar {
            format: format::SDF_SIDECAR_FORMAT.into(),
            format_version: format::SDF_SIDECAR_VERSION,
            file: request.file_name.clone(),
            payload: payload_kind,
            width,
            height,
            source_width,
            source_height,
            scale: [f64::from(width) / f64::from(source_width), f64::from(height) / f64::from(source_height)],
            spread: settings.spread,
            encode: format::A8_ENCODE_FORMULA.into(),
            decode: format::A8_DECODE_FORMULA.into(),
            sign_convention: format::SIGN_CONVENTION.into(),
            method: settings.method.sidecar_method(),
            subpixel: settings.subpixel,
            channel: sidecar_channel(decoded.channel),
            coverage: decoded.channel.coverage_formula().into(),
            threshold: settings.threshold,
            empty_mask_value,
            source_hash: source_hash.clone(),
            mip_count: file_mip_count as u32,
            level_spreads: (0..file_mip_count as u32)
                .map(|level| format::level_spread(settings.spread, level))
                .collect(),
            level_spread_rule: format::LEVEL_SPREAD_RULE.into(),
        };
        let mut sidecar_json = serde_json::to_vec_pretty(&sidecar)?;
        sidecar_json.push(b'\n');
        files.push(ConvertedFile {
            kind: request.kind,
            file_name: request.file_name.clone(),
            payload,
            streamed,
            sidecar_file_name: format!("{}.json", request.file_name),
            sidecar_json,
            sidecar,
        });
    }
    let summary = ConversionSummary {
        source_width,
        source_height,
        width,
        height,
        method: settings.method.name(),
        subpixel: settings.subpixel,
        channel: decoded.channel,
        inside_pixels: decoded.inside_pixels as u64,
        mip_count: if wants_dds { mip_count } else { 1 },
        fidelity,
        transform_ms,
        notes: decoded.notes.clone(),
    };
    Ok(Conversion { files, summary })
}

/// What the outputs are encoded from.
enum Encoded {
    /// The one output, an A8 DDS without mips or a TGA at source size, encoded during the
    /// transform ([`quantised_in_one_pass`]).
    Quantised(Vec<u8>),
    /// That output, handed to the sink instead ([`streamed_in_one_pass`]).
    Streamed,
    /// The field and what is derived from it.
    Fields(Box<Levels>),
}

/// The float field at output size, its mip levels and their 8-bit encodings.
struct Levels {
    level0: Field,
    level0_bytes: Vec<u8>,
    lower_levels: Vec<Field>,
    lower_level_bytes: Vec<Vec<u8>>,
    fidelity: Option<FidelityReport>,
}

/// Resamples `field` (at source size) to the output size and derives what `outputs` need.
fn levels(
    field: Field,
    mask: &Mask,
    width: u32,
    height: u32,
    settings: &SdfSettings,
    outputs: &[OutputRequest],
) -> Levels {
    let resized = (width as usize, height as usize) != (field.width, field.height);
    let scale = resample::distance_scale(field.width, field.height, width as usize, height as usize);
    let wants_dds = outputs.iter().any(|request| matches!(request.kind, OutputKind::Dds | OutputKind::DdsR32f));
    let mip_count = if settings.mips { format::full_mip_count(width, height) } else { 1 };
    let lower_levels = if settings.mips && wants_dds {
        resample::mip_levels(&field, width as usize, height as usize, mip_count as usize)
    } else {
        Vec::new()
    };
    let level0 = if resized { resample::resample(&field, width as usize, height as usize, scale) } else { field };
    let level0_bytes = quantize::encode_field(&level0, settings.spread);
    let fidelity = resized.then(|| FidelityReport {
        float: resample::magnification_fidelity(mask, &level0),
        a8: resample::magnification_fidelity(
            mask,
            &quantize::decode_field(level0.width, level0.height, &level0_bytes, settings.spread),
        ),
    });
    let lower_level_bytes: Vec<Vec<u8>> = if outputs.iter().any(|request| request.kind == OutputKind::Dds) {
        lower_levels
            .iter()
            .enumerate()
            .map(|(index, level)| {
                quantize::encode_field(level, format::level_spread(settings.spread, index as u32 + 1))
            })
            .collect()
    } else {
        Vec::new()
    };
    Levels { level0, level0_bytes, lower_levels, lower_level_bytes, fidelity }
}

impl Levels {
    /// The payload of an output of `kind` and its number of levels.
    fn payload(&self, kind: OutputKind, width: u32, height: u32, settings: &SdfSettings) -> Result<(Vec<u8>, usize)> {
        let level0 = &self.level0;
        Ok(match kind {
            OutputKind::Pfm => (pfm::encode(level0.width, level0.height, &level0.values), 1),
            OutputKind::Tga => (image_io::encode_tga_gray(level0.width, level0.height, &self.level0_bytes)?, 1),
            OutputKind::Dds => {
                let mut levels = vec![self.level0_bytes.as_slice()];
                levels.extend(self.lower_level_bytes.iter().map(Vec::as_slice));
                let header = a8_header(settings);
                (dds::encode_a8(width, height, &levels, header).context("encoding the A8 DDS")?, levels.len())
            }
            OutputKind::DdsR32f => {
                let mut levels = vec![level0.values.as_slice()];
                levels.extend(self.lower_levels.iter().map(|level| level.values.as_slice()));
                (dds::encode_r32f(width, height, &levels).context("encoding the R32F DDS")?, levels.len())
            }
        })
    }
}

/// A lone 8-bit output that [`quantised_in_one_pass`] writes.
#[derive(Debug, Clone, Copy)]
enum OnePass {
    A8Dds(A8Header),
    Tga,
}

/// The file (A8 DDS or gray TGA) of `mask`'s field by `method` with `spread`, quantised
/// straight into the file's buffer: no separate texel buffer and no copy. Dead reckoning on one
/// thread encodes each row as the backward pass finishes it, so there is no float field either
/// (the forward offsets go to huge pages, the largest buffer of the run: [`crate::huge_pages`]).
/// Otherwise the field's rows are encoded in parallel, which on two threads is faster than one
/// band with no field.
fn quantised_in_one_pass(mask: &Mask, method: super::Method, spread: f32, file: OnePass) -> Result<Vec<u8>> {
    let row_len = mask.width;
    let fill = |texels: &mut [u8]| {
        if method == super::Method::DeadReckoning && rayon::current_num_threads() < 2 {
            let mut offsets = crate::huge_pages::zeroed::<i32>(texels.len());
            super::dead_reckoning::for_each_field_row(mask, &mut offsets, |y, row| {
                quantize::encode_into(&mut texels[y * row_len..][..row_len], row, spread);
            });
        } else {
            use rayon::prelude::*;
            let field = super::signed_field(mask, method);
            texels.par_chunks_mut(row_len).zip(field.values.par_chunks(row_len)).for_each(|(bytes, row)| {
                quantize::encode_into(bytes, row, spread);
            });
        }
    };
    match file {
        OnePass::A8Dds(header) => {
            dds::encode_a8_in_place(mask.width as u32, mask.height as u32, header, fill).context("encoding the A8 DDS")
        }
        OnePass::Tga => image_io::encode_tga_gray_in_place(mask.width, mask.height, fill),
    }
}

/// Bytes of a file a streamed part holds at most: small enough that a part is still in cache when
/// it is written and the writer starts on the first rows while the last are encoded, large enough
/// that a write costs little beyond its copy.
const PART_BYTES: usize = 256 << 10;

/// [`quantised_in_one_pass`] handing the file to `sink` in parts of whole rows (at most
/// `part_bytes`, at least one row) as they are encoded, so there is no file-sized buffer and
/// writing overlaps encoding. On one thread the rows come from the backward pass (bottom first);
/// otherwise the field's parts are encoded in parallel.
fn streamed_in_one_pass(
    mask: &Mask,
    method: super::Method,
    spread: f32,
    file: OnePass,
    sink: &dyn PartSink,
    part_bytes: usize,
) -> Result<()> {
    let (width, height) = (mask.width, mask.height);
    let head = match file {
        OnePass::A8Dds(header) => dds::a8_head(width as u32, height as u32, header).context("encoding the A8 DDS")?,
        OnePass::Tga => image_io::tga_gray_head(width, height)?.to_vec(),
    };
    let head_len = head.len();
    sink.put(0, head)?;
    let rows_per_part = (part_bytes / width.max(1)).max(1);
    let offset_of_row = |y: usize| (head_len + y * width) as u64;
    if method == super::Method::DeadReckoning && rayon::current_num_threads() < 2 {
        let mut offsets = crate::huge_pages::zeroed::<i32>(width * height);
        // The part being filled holds rows `low..end`; rows arrive from `end - 1` down.
        let (mut part, mut end, mut sent) = (Vec::new(), height, Ok(()));
        super::dead_reckoning::for_each_field_row(mask, &mut offsets, |y, row| {
            if part.is_empty() {
                part = sink.buffer((end - end.saturating_sub(rows_per_part)) * width);
            }
            let low = end - part.len() / width;
            quantize::encode_into(&mut part[(y - low) * width..][..width], row, spread);
            if y == low {
                if sent.is_ok() {
                    sent = sink.put(offset_of_row(low), std::mem::take(&mut part));
                }
                part.clear();
                end = low;
            }
        });
        sent
    } else {
        use rayon::prelude::*;
        let field = super::signed_field(mask, method);
        field.values.par_chunks(rows_per_part * width).enumerate().try_for_each(|(index, values)| {
            let mut part = sink.buffer(values.len());
            quantize::encode_into(&mut part, values, spread);
            sink.put(offset_of_row(index * rows_per_part), part)
        })
    }
}

/// The DDS header `--dx10` asks for.
fn a8_header(settings: &SdfSettings) -> A8Header {
    if settings.dx10 { A8Header::Dx10 } else { A8Header::Legacy }
}

fn sidecar_channel(channel: Channel) -> SdfChannel {
    match channel {
        Channel::Alpha => SdfChannel::Alpha,
        Channel::Luma => SdfChannel::Luma,
        Channel::Luma601 => SdfChannel::Luma601,
        Channel::Red => SdfChannel::Red,
        Channel::Green => SdfChannel::Green,
        Channel::Blue => SdfChannel::Blue,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sdf::{Method, dead_reckoning};
    use sprig_runtime::sim::rng::SplitMix64;

    /// Noise at `density` %, or (density over 100) a few random discs.
    fn random_mask(width: usize, height: usize, density: u64, random: &mut SplitMix64) -> Mask {
        if density <= 100 {
            return Mask::from_fn(width, height, |_, _| random.next_u64() % 100 < density);
        }
        let discs: Vec<(f64, f64, f64)> = (0..3)
            .map(|_| {
                let mut draw = |below: usize| (random.next_u64() % below as u64) as f64;
                (draw(width + 1), draw(height + 1), draw(20) + 0.5)
            })
            .collect();
        Mask::from_fn(width, height, |x, y| {
            discs.iter().any(|&(cx, cy, r)| (x as f64 - cx).powi(2) + (y as f64 - cy).powi(2) <= r * r)
        })
    }

    const SIZES: [(usize, usize); 9] =
        [(1, 1), (1, 7), (7, 1), (13, 9), (33, 17), (64, 64), (129, 3), (3, 129), (250, 131)];

    #[test]
    fn the_rows_handed_on_are_the_bits_of_the_field() {
        let mut random = SplitMix64::new(0x5eed_f00d);
        for (width, height) in SIZES {
            for density in [0, 3, 50, 97, 100, 101] {
                let mask = random_mask(width, height, density, &mut random);
                let want = dead_reckoning::signed_field_in_bands(&mask, 1);
                // Offsets left over from another mask must not matter.
                let mut offsets: Vec<i32> = (0..width * height).map(|_| random.next_u64() as i32).collect();
                let mut got = vec![f32::NAN; width * height];
                let mut order = Vec::new();
                dead_reckoning::for_each_field_row(&mask, &mut offsets, |y, row| {
                    got[y * width..][..width].copy_from_slice(row);
                    order.push(y);
                });
                assert!((0..height).rev().eq(order), "every row once, bottom first");
                let bits = |values: &[f32]| values.iter().map(|value| value.to_bits()).collect::<Vec<_>>();
                assert!(bits(&got) == bits(&want.values), "{width}x{height} at {density}");
            }
        }
    }

    /// Rayon pools of one thread (the route without a float field) and of three (the banded one).
    fn pools() -> [rayon::ThreadPool; 2] {
        [1, 3].map(|threads| rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("pool"))
    }

    #[test]
    fn the_one_pass_a8_dds_and_tga_are_the_quantised_field_byte_for_byte() {
        let mut random = SplitMix64::new(0x5eed_0a8d);
        let pools = pools();
        for (width, height) in SIZES {
            for density in [0, 3, 50, 100, 101] {
                let mask = random_mask(width, height, density, &mut random);
                for (method, spread, header) in [
                    (Method::DeadReckoning, 8.0, A8Header::Legacy),
                    (Method::DeadReckoning, 2.5, A8Header::Dx10),
                    (Method::DeadReckoning, 0.25, A8Header::Legacy),
                    (Method::Exact, 2.5, A8Header::Legacy),
                ] {
                    let field = crate::sdf::signed_field(&mask, method);
                    let want =
                        dds::encode_a8(width as u32, height as u32, &[quantize::encode_field(&field, spread)], header)
                            .expect("encode");
                    let want_tga =
                        image_io::encode_tga_gray(width, height, &quantize::encode_field(&field, spread)).expect("tga");
                    for pool in &pools {
                        let threads = pool.current_num_threads();
                        let case =
                            format!("{width}x{height} at {density}, {method:?}, spread {spread}, {threads} threads");
                        let one_pass = |file| {
                            pool.install(|| quantised_in_one_pass(&mask, method, spread, file)).expect("one pass")
                        };
                        assert!(one_pass(OnePass::A8Dds(header)) == want, "{case}, {header:?}");
                        assert!(one_pass(OnePass::Tga) == want_tga, "{case}, TGA");
                        // Streamed in parts of one row, of a few rows, and in one part.
                        for rows in [1, 3, height] {
                            for (file, want) in [(OnePass::A8Dds(header), &want), (OnePass::Tga, &want_tga)] {
                                let parts = Parts::default();
                                pool.install(|| {
                                    streamed_in_one_pass(&mask, method, spread, file, &parts, rows * width)
                                })
                                .expect("streamed");
                                let (got, count) = parts.file();
                                assert!(got == *want, "{case}, {file:?} streamed in parts of {rows} rows");
                                assert_eq!(count, 1 + height.div_ceil(rows), "{case}: the head and each part");
                            }
                        }
                    }
                }
            }
        }
    }

    /// A sink that keeps every part; it refuses parts after `accepted` of them, when set.
    #[derive(Default)]
    struct Parts {
        parts: std::sync::Mutex<Vec<(u64, Vec<u8>)>>,
        accepted: Option<usize>,
    }

    impl PartSink for Parts {
        fn put(&self, offset: u64, part: Vec<u8>) -> Result<()> {
            let mut parts = self.parts.lock().expect("parts");
            anyhow::ensure!(self.accepted.is_none_or(|accepted| parts.len() < accepted), "refused");
            parts.push((offset, part));
            Ok(())
        }
    }

    impl Parts {
        /// The file the parts make, checked to cover it from 0 without gap or overlap, and how
        /// many parts there were.
        fn file(self) -> (Vec<u8>, usize) {
            let mut parts = self.parts.into_inner().expect("parts");
            parts.sort_by_key(|&(offset, _)| offset);
            let mut file = Vec::new();
            for (offset, part) in &parts {
                assert_eq!(*offset, file.len() as u64, "parts meet end to end");
                file.extend_from_slice(part);
            }
            (file, parts.len())
        }
    }

    #[test]
    fn a_refused_part_ends_the_streamed_conversion_with_the_sinks_error() {
        let mask = Mask::from_fn(40, 30, |x, y| (x + y) % 7 == 0);
        for pool in pools() {
            for method in [Method::DeadReckoning, Method::Exact] {
                for accepted in [0, 1, 5] {
                    let parts = Parts { accepted: Some(accepted), ..Parts::default() };
                    let streamed =
                        pool.install(|| streamed_in_one_pass(&mask, method, 2.0, OnePass::Tga, &parts, 40 * 2));
                    let error = streamed.expect_err("a refused part is an error");
                    assert_eq!(error.to_string(), "refused", "{method:?}, {accepted} accepted");
                }
            }
        }
    }

    /// `convert` of `mask` as an 8-bit gray file named `name` to `outputs`.
    fn convert_mask(mask: &Mask, name: &str, settings: &SdfSettings, outputs: &[&str]) -> Conversion {
        convert_mask_with(mask, name, settings, outputs, None)
    }

    /// [`convert_mask`] streaming to `sink`.
    fn convert_mask_streaming(
        mask: &Mask,
        name: &str,
        settings: &SdfSettings,
        outputs: &[&str],
        sink: &dyn PartSink,
    ) -> Conversion {
        convert_mask_with(mask, name, settings, outputs, Some(sink))
    }

    fn convert_mask_with(
        mask: &Mask,
        name: &str,
        settings: &SdfSettings,
        outputs: &[&str],
        sink: Option<&dyn PartSink>,
    ) -> Conversion {
        let pixels: Vec<u8> = mask.inside.iter().map(|&inside| if inside { 255 } else { 0 }).collect();
        let source = if name.ends_with(".tga") {
            image_io::encode_tga_gray(mask.width, mask.height, &pixels).expect("tga")
        } else {
            let mut png = Vec::new();
            image::GrayImage::from_raw(mask.width as u32, mask.height as u32, pixels)
                .expect("gray")
                .write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
                .expect("png");
            png
        };
        let requests: Vec<OutputRequest> =
            outputs.iter().map(|output| OutputRequest::for_path(Path::new(output)).expect("request")).collect();
        convert_streaming(&source, Path::new(name), settings, &requests, sink).expect("convert")
    }

    #[test]
    fn a_lone_dds_or_tga_output_gets_the_bytes_and_summary_of_the_field_route() {
        let mut random = SplitMix64::new(0x5eed_d05e);
        let pools = pools();
        for (width, height) in [(1, 1), (31, 17), (200, 3)] {
            for density in [0, 40, 100, 101] {
                let mask = random_mask(width, height, density, &mut random);
                let brute = mask.inside.iter().filter(|&&inside| inside).count() as u64;
                for name in ["m.tga", "m.png"] {
                    for (dx10, method) in
                        [(false, Method::DeadReckoning), (true, Method::DeadReckoning), (false, Method::Exact)]
                    {
                        let settings = SdfSettings { dx10, method, ..SdfSettings::default() };
                        for output in ["f.dds", "f.tga"] {
                            // Alone (the one-pass route, on one thread and on three), and beside a PFM
                            // (the field route).
                            let beside = convert_mask(&mask, name, &settings, &[output, "f.pfm"]);
                            let unused = Parts::default();
                            let kept = convert_mask_streaming(&mask, name, &settings, &[output, "f.pfm"], &unused);
                            assert!(kept.files.iter().all(|file| !file.streamed), "two outputs stay in memory");
                            assert!(kept.files[0].payload == beside.files[0].payload && unused.file().1 == 0);
                            assert_eq!(beside.summary.inside_pixels, brute, "inside count");
                            for pool in &pools {
                                let alone = pool.install(|| convert_mask(&mask, name, &settings, &[output]));
                                let (alone_file, beside_file) = (&alone.files[0], &beside.files[0]);
                                let case = format!(
                                    "{width}x{height} {density} {name} {dx10} {method:?} {output}, {} threads",
                                    pool.current_num_threads()
                                );
                                assert!(alone_file.payload == beside_file.payload, "{case}");
                                assert_eq!(alone_file.sidecar_json, beside_file.sidecar_json, "{case}");
                                assert!(!alone_file.streamed && !beside_file.streamed, "{case}");
                                let parts = Parts::default();
                                let streamed =
                                    pool.install(|| convert_mask_streaming(&mask, name, &settings, &[output], &parts));
                                assert!(streamed.files[0].streamed && streamed.files[0].payload.is_empty(), "{case}");
                                assert!(parts.file().0 == beside_file.payload, "streamed, {case}");
                                assert_eq!(streamed.files[0].sidecar_json, beside_file.sidecar_json, "{case}");
                                assert_eq!(alone.summary.inside_pixels, brute, "inside count, {case}");
                                assert_eq!(
                                    ConversionSummary { transform_ms: 0.0, ..alone.summary.clone() },
                                    ConversionSummary { transform_ms: 0.0, ..beside.summary.clone() },
                                    "{case}"
                                );
                            }
                        }
                    }
                }
            }
        }
    }
}
