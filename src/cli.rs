//! Command-line types only: what the user typed. Each command's module turns these into what sprig
//! will do.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

use crate::image_io::Channel;

#[derive(Debug, Parser)]
#[command(name = "sprig", version, about = "Offline asset build pipeline for 2D games full of plants")]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Convert a mask (TGA or PNG) into a signed distance field.
    Sdf(SdfArgs),
    /// Load built scenes, simulate them with their extreme cases, and report whether the assets
    /// hold up (exit 1 when a check fails, 2 when a scene cannot be loaded).
    Check(CheckArgs),
    /// Trace a painted branch part: segment list, straightened strip, trace and report.
    Trace(TraceArgs),
}

#[derive(Debug, Args)]
pub struct CheckArgs {
    /// Built scene files to check, besides the --scene names.
    pub files: Vec<PathBuf>,
    /// Check the scene of this name (BUILD_OUT/scenes/NAME.scene.json); may be repeated. With no
    /// --scene and no file, every scene in BUILD_OUT/scenes/ is checked.
    #[arg(long = "scene", value_name = "NAME")]
    pub scenes: Vec<String>,
    /// Simulated seconds per scene and per timed extreme case.
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// `human` prints a table per scene; `json` prints one JSON object per scene per line.
    #[arg(long, value_enum, default_value_t = MessageFormat::Human)]
    pub message_format: MessageFormat,
    /// The build folder: scenes are looked up in it and may not reference anything outside it.
    #[arg(long, default_value = "build-out")]
    pub build_out: PathBuf,
}

#[derive(Debug, Args)]
pub struct TraceArgs {
    /// The painted part, TGA or PNG with alpha.
    pub part: PathBuf,
    /// A hand trace, .svg or .json [default: trace automatically from alpha, with warnings].
    #[arg(long)]
    pub trace: Option<PathBuf>,
    /// A grayscale depth map for the growth order (bright grows first).
    #[arg(long)]
    pub depth: Option<PathBuf>,
    /// Output folder.
    #[arg(short = 'o', long = "output")]
    pub output: PathBuf,
    /// Also write NAME.preview.png: the trace over the painting, the strip and the re-skin.
    #[arg(long)]
    pub preview: bool,
    /// Trace settings as TOML (the keys of the manifest's trace settings).
    #[arg(long)]
    pub settings: Option<PathBuf>,
    /// Part name, the prefix of every output [default: the painting's file stem].
    #[arg(long)]
    pub name: Option<String>,
    /// Fail (exit 1) when the rest-pose re-skin is below this PSNR, dB.
    #[arg(long)]
    pub min_reskin_psnr: Option<f64>,
    /// Fail (exit 1) when there are more warnings than this.
    #[arg(long)]
    pub max_warnings: Option<usize>,
    /// Print the report as JSON on stdout instead of a summary.
    #[arg(long, value_enum, default_value = "human")]
    pub message_format: MessageFormat,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum MessageFormat {
    Human,
    Json,
}

#[derive(Debug, Args)]
pub struct SdfArgs {
    /// Source mask, TGA or PNG.
    pub input: PathBuf,
    /// Output file; the name picks the format: .pfm (float), .tga (8-bit), .dds (A8), .r32f.dds
    /// (float DDS). Every output gets a sidecar beside it (NAME.json). May be repeated.
    #[arg(short = 'o', long = "output", required = true)]
    pub outputs: Vec<PathBuf>,
    /// Distance transform.
    #[arg(long, value_enum, default_value_t = crate::sdf::Method::DeadReckoning)]
    pub method: crate::sdf::Method,
    /// Channel that holds the mask [default: alpha when the image has one, else luma].
    #[arg(long, value_enum)]
    pub channel: Option<Channel>,
    /// Pixels with coverage at least this are inside.
    #[arg(long, default_value_t = 0.5, allow_negative_numbers = true)]
    pub threshold: f32,
    /// Distance in output pixels mapped to the ends of the 8-bit range.
    #[arg(long, default_value_t = 8.0, allow_negative_numbers = true)]
    pub spread: f32,
    /// Place the edge inside partially covered pixels from their coverage (antialiased masks).
    #[arg(long)]
    pub subpixel: bool,
    /// Output size WxH: the field is computed at source resolution, then resampled.
    #[arg(long, value_parser = parse_size, conflicts_with = "downsample")]
    pub size: Option<[u32; 2]>,
    /// Output size as the source size divided by N.
    #[arg(long, value_name = "N")]
    pub downsample: Option<u32>,
    /// Write the full mip chain into DDS outputs.
    #[arg(long)]
    pub mips: bool,
    /// Use the DX10 header (DXGI_FORMAT_A8_UNORM) for A8 DDS outputs.
    #[arg(long)]
    pub dx10: bool,
    /// Refuse images with more pixels than this.
    #[arg(long, default_value_t = crate::image_io::DEFAULT_MAX_PIXELS)]
    pub max_pixels: u64,
    /// Print a JSON summary (sizes, fidelity, timing) on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Parses `WxH`.
fn parse_size(text: &str) -> Result<[u32; 2], String> {
    let (width, height) = text.split_once(['x', 'X']).ok_or_else(|| format!("{text:?} is not WxH, e.g. 64x64"))?;
    let side = |side: &str| side.trim().parse::<u32>().map_err(|_| format!("{text:?} is not WxH, e.g. 64x64"));
    Ok([side(width)?, side(height)?])
}
