//! `sprig sdf`: one mask to one or more field files, each with its sidecar.

use std::path::Path;

use anyhow::{Context, Result};
use sprig_runtime::format::ContentHash;
use sprig_runtime::format::sdf::{self as format, SdfMethod, SdfPayload, SdfSidecar};

use crate::cli::SdfArgs;
use crate::error::input_error;
use crate::fsio::StagedOutputs;
use crate::sdf::{self, Field};
use crate::{image_io, pfm};

pub fn run(args: &SdfArgs) -> Result<u8> {
    if !(args.threshold >= 0.0 && args.threshold <= 1.0) {
        return Err(input_error(format!("--threshold {} is outside [0, 1]", args.threshold)));
    }
    if !(args.spread > 0.0 && args.spread.is_finite()) {
        return Err(input_error(format!("--spread {} must be a positive number of pixels", args.spread)));
    }
    let payloads =
        args.outputs.iter().map(|path| payload_for(path).map(|payload| (path, payload))).collect::<Result<Vec<_>>>()?;
    let bytes = std::fs::read(&args.input)
        .with_context(|| format!("{}: cannot read", args.input.display()))
        .map_err(|error| input_error(format!("{error:#}")))?;
    let image = image_io::decode(&bytes, &args.input, args.max_pixels)?;
    let channel = args.channel.unwrap_or_else(|| image_io::default_channel(&image));
    let mask = image_io::coverage(&image, channel, &args.input)?.threshold(args.threshold);
    let field = sdf::exact::signed_field(&mask);
    let source_hash = ContentHash::from_bytes(blake3::hash(&bytes).as_bytes());

    let mut staged = StagedOutputs::new();
    for (path, payload) in payloads {
        let encoded = encode(&field, payload, args.spread);
        staged.stage(path, &encoded)?;
        let sidecar = SdfSidecar {
            format: format::SDF_SIDECAR_FORMAT.into(),
            format_version: format::SDF_SIDECAR_VERSION,
            file: path.file_name().map(|name| name.to_string_lossy().into_owned()).unwrap_or_default(),
            payload,
            width: field.width as u32,
            height: field.height as u32,
            source_width: mask.width as u32,
            source_height: mask.height as u32,
            scale: [1.0, 1.0],
            spread: args.spread,
            encode: format::A8_ENCODE_FORMULA.into(),
            decode: format::A8_DECODE_FORMULA.into(),
            sign_convention: format::SIGN_CONVENTION.into(),
            method: SdfMethod::Exact,
            subpixel: false,
            empty_mask_value: sdf::empty_mask_value(field.width, field.height),
            source_hash: source_hash.clone(),
            mip_count: 1,
        };
        let mut json = serde_json::to_vec_pretty(&sidecar)?;
        json.push(b'\n');
        staged.stage(&sidecar_path(path), &json)?;
    }
    staged.commit()?;
    Ok(0)
}

/// The sidecar of `output` is `output` with `.json` appended (`field.tga` -> `field.tga.json`).
pub fn sidecar_path(output: &Path) -> std::path::PathBuf {
    let mut name = output.as_os_str().to_owned();
    name.push(".json");
    name.into()
}

fn payload_for(path: &Path) -> Result<SdfPayload> {
    match path.extension().and_then(|ext| ext.to_str()).map(str::to_ascii_lowercase).as_deref() {
        Some("pfm") => Ok(SdfPayload::PfmF32),
        Some("tga") => Ok(SdfPayload::TgaL8),
        other => Err(input_error(format!(
            "{}: unknown output extension {:?}; use .pfm, .tga or .dds",
            path.display(),
            other.unwrap_or("")
        ))),
    }
}

fn encode(field: &Field, payload: SdfPayload, spread: f32) -> Vec<u8> {
    match payload {
        SdfPayload::PfmF32 => pfm::encode(field.width, field.height, &field.values),
        _ => {
            let bytes: Vec<u8> = field.values.iter().map(|&d| format::encode_a8(d, spread)).collect();
            tga_l8(field.width, field.height, &bytes)
        }
    }
}

/// An uncompressed 8-bit grayscale TGA, top row first.
fn tga_l8(width: usize, height: usize, pixels: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(18 + pixels.len());
    out.extend_from_slice(&[0, 0, 3, 0, 0, 0, 0, 0, 0, 0, 0, 0]);
    out.extend_from_slice(&(width as u16).to_le_bytes());
    out.extend_from_slice(&(height as u16).to_le_bytes());
    out.extend_from_slice(&[8, 0x20]);
    out.extend_from_slice(pixels);
    out
}
