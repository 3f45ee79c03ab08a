//! `sprig sdf`: one mask to one or more field files, each with its sidecar, through
//! [`crate::sdf::convert()`]. Every output is staged and renamed into place only when all succeeded;
//! a lone one is written while it is encoded ([`crate::sdf::convert_streaming`]).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use crate::cli::SdfArgs;
use crate::error::{cannot_read, input_error};
use crate::fsio::{PartWriter, StagedOutputs};
use crate::sdf::{OutputRequest, SdfSettings};

pub fn run(args: &SdfArgs) -> Result<u8> {
    let settings = settings_from(args);
    // Check everything that needs no file before reading one.
    settings.validate().map_err(|error| input_error(flag_message(&error)))?;
    let requests = args.outputs.iter().map(|path| OutputRequest::for_path(path)).collect::<Result<Vec<_>>>()?;
    for (index, path) in args.outputs.iter().enumerate() {
        if args.outputs[..index].contains(path) {
            return Err(input_error(format!("{}: given twice as an output", path.display())));
        }
    }
    let bytes = crate::fsio::map_whole(&args.input).map_err(cannot_read(&args.input))?;
    let mut staged = StagedOutputs::new();
    let conversion = if let [path] = args.outputs.as_slice() {
        // A lone output is written on a thread of its own while it is encoded.
        let writer = PartWriter::new(path)?;
        let converted = crate::sdf::convert_streaming(&bytes, &args.input, &settings, &requests, Some(&writer));
        // The source is unmapped while the last parts are written.
        drop(bytes);
        let mut conversion = match converted {
            Ok(conversion) => conversion,
            // A failed write is the cause of the conversion's error.
            Err(error) => return Err(writer.abandon().unwrap_or(error)),
        };
        let file = &mut conversion.files[0];
        if !file.streamed {
            writer.put(0, std::mem::take(&mut file.payload))?;
        }
        // The sidecar is written while the last parts are.
        let mut sidecar = StagedOutputs::new();
        sidecar.stage(&sidecar_path(path), &file.sidecar_json)?;
        staged.stage_written(writer.finish()?);
        staged.append(sidecar);
        conversion
    } else {
        let conversion = crate::sdf::convert(&bytes, &args.input, &settings, &requests)?;
        for (path, file) in args.outputs.iter().zip(&conversion.files) {
            staged.stage(path, &file.payload)?;
            staged.stage(&sidecar_path(path), &file.sidecar_json)?;
        }
        conversion
    };
    staged.commit_swapping().context("writing the outputs")?;
    for note in &conversion.summary.notes {
        eprintln!("sprig: note: {note}");
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&conversion.summary)?);
    } else if let Some(fidelity) = conversion.summary.fidelity {
        let summary = &conversion.summary;
        eprintln!(
            "sprig: {}: {}x{} -> {}x{}; magnified back, {} of {} source pixels differ ({:.4} %) from the float field, \
             {} ({:.4} %) from the 8-bit one",
            args.input.display(),
            summary.source_width,
            summary.source_height,
            summary.width,
            summary.height,
            fidelity.float.differing_pixels,
            fidelity.float.total_pixels,
            100.0 * fidelity.float.differing_fraction(),
            fidelity.a8.differing_pixels,
            100.0 * fidelity.a8.differing_fraction(),
        );
    }
    Ok(0)
}

/// The flags as stage settings (the same struct the asset graph reads from its manifest).
pub fn settings_from(args: &SdfArgs) -> SdfSettings {
    SdfSettings {
        method: args.method,
        channel: args.channel,
        threshold: args.threshold,
        spread: args.spread,
        subpixel: args.subpixel,
        size: args.size,
        downsample: args.downsample,
        mips: args.mips,
        dx10: args.dx10,
        max_pixels: args.max_pixels,
    }
}

/// A setting error phrased with the flag the user typed.
fn flag_message(error: &crate::sdf::SettingError) -> String {
    format!("--{} {} is not allowed: {}", error.setting, error.value, error.allowed)
}

/// The sidecar of `output` is `output` with `.json` appended (`field.tga` -> `field.tga.json`).
pub fn sidecar_path(output: &Path) -> PathBuf {
    let mut name = output.as_os_str().to_owned();
    name.push(".json");
    name.into()
}

impl crate::sdf::PartSink for PartWriter {
    fn buffer(&self, len: usize) -> Vec<u8> {
        PartWriter::buffer(self, len)
    }

    fn put(&self, offset: u64, part: Vec<u8>) -> Result<()> {
        PartWriter::put(self, offset, part)
    }
}
