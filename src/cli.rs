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
}

#[derive(Debug, Args)]
pub struct SdfArgs {
    /// Source mask, TGA or PNG.
    pub input: PathBuf,
    /// Output file; the extension picks the format (.pfm, .tga, .dds). May be repeated.
    #[arg(short = 'o', long = "output", required = true)]
    pub outputs: Vec<PathBuf>,
    /// Channel that holds the mask [default: alpha when the image has one, else luma].
    #[arg(long, value_enum)]
    pub channel: Option<Channel>,
    /// Pixels with coverage at least this are inside.
    #[arg(long, default_value_t = 0.5)]
    pub threshold: f32,
    /// Distance in output pixels mapped to the ends of the 8-bit range.
    #[arg(long, default_value_t = 8.0)]
    pub spread: f32,
    /// Refuse images with more pixels than this.
    #[arg(long, default_value_t = crate::image_io::DEFAULT_MAX_PIXELS)]
    pub max_pixels: u64,
}
