//! `sprig trace`: one painted part (and its trace and depth map) to the trace stage's outputs in
//! a folder, with a summary or a JSON report; exit 1 when a gate the user set fails.

use std::path::Path;

use anyhow::{Context, Result};

use crate::cli::{MessageFormat, TraceArgs};
use crate::error::{EXIT_FAILED, as_input_error, input_error};
use crate::fsio::StagedOutputs;
use crate::trace::{self, PartInput, Source, TraceSettings};

pub fn run(args: &TraceArgs) -> Result<u8> {
    let mut settings = match &args.settings {
        Some(path) => {
            let text = read_input(path)?;
            let text =
                String::from_utf8(text).map_err(|_| input_error(format!("{}: not UTF-8 text", path.display())))?;
            toml::from_str::<TraceSettings>(&text)
                .map_err(|error| input_error(format!("{}: {error}", path.display())))?
        }
        None => TraceSettings::default(),
    };
    if let Some(psnr) = args.min_reskin_psnr {
        settings.gates.min_reskin_psnr_db = Some(psnr);
    }
    if let Some(count) = args.max_warnings {
        settings.gates.max_warnings = Some(count);
    }
    settings.ignore_closed |= args.ignore_closed;
    settings.validate().map_err(|problem| input_error(format!("settings: {problem}")))?;
    let name = match &args.name {
        Some(name) => name.clone(),
        None => args.part.file_stem().map(|stem| stem.to_string_lossy().into_owned()).unwrap_or_else(|| "part".into()),
    };
    if name.is_empty() || name.contains(['/', '\\']) || name.starts_with('.') {
        return Err(input_error(format!("--name {name:?} must be a plain file name")));
    }
    let painting = read_input(&args.part)?;
    let trace_bytes = args.trace.as_deref().map(read_input).transpose()?;
    let depth_bytes = args.depth.as_deref().map(read_input).transpose()?;
    let part_name = args.part.display().to_string();
    let trace_name = args.trace.as_ref().map(|path| path.display().to_string());
    let depth_name = args.depth.as_ref().map(|path| path.display().to_string());
    let input = PartInput {
        name: &name,
        painting: Source { name: &part_name, bytes: &painting },
        trace: trace_bytes.as_deref().zip(trace_name.as_deref()).map(|(bytes, name)| Source { name, bytes }),
        depth: depth_bytes.as_deref().zip(depth_name.as_deref()).map(|(bytes, name)| Source { name, bytes }),
        preview: args.preview,
    };
    let traced = trace::trace_part(&input, &settings)?;

    let mut staged = StagedOutputs::new();
    for file in &traced.files {
        staged.stage(&args.output.join(&file.name), &file.bytes)?;
    }
    staged.commit()?;

    let report = &traced.report;
    match args.message_format {
        MessageFormat::Json => println!("{}", serde_json::to_string(report)?),
        MessageFormat::Human => {
            for branch in &report.branches {
                eprintln!(
                    "{}: {:.1} px, {} segments, thickness {:.1}..{:.1} px{}",
                    branch.name,
                    branch.length,
                    branch.segments,
                    branch.thickness_min,
                    branch.thickness_max,
                    if branch.clipped_tip { ", tip clipped by the border" } else { "" }
                );
            }
            for warning in &report.warnings {
                eprintln!("warning: {}: {}", warning.code, warning.message);
            }
            for gate in report.gates.iter().filter(|gate| !gate.passed) {
                eprintln!("gate failed: {} (limit {}, measured {:.2})", gate.gate, gate.limit, gate.measured);
            }
            eprintln!(
                "{}: {} branches, re-skin {:.1} dB, {} warnings -> {}",
                name,
                report.branches.len(),
                report.reskin_psnr_db,
                report.warnings.len(),
                args.output.display()
            );
        }
    }
    Ok(if report.passed { 0 } else { EXIT_FAILED })
}

fn read_input(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).with_context(|| format!("{}: cannot read", path.display())).map_err(as_input_error)
}
