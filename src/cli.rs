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
    /// Measure every distance-field method's error against its run time.
    SdfReport(SdfReportArgs),
    /// Build assets-src/ into build-out/: every scene's closure, or the scenes and assets named.
    Build(BuildArgs),
    /// Remove what sprig built: everything, or with --dead the files no asset builds any more.
    Clean(CleanArgs),
    /// Print the dependency graph as Graphviz DOT, JSON, or a build.ninja that runs sprig's nodes.
    Graph(GraphArgs),
    /// Build exactly one node, without state or lock (what the edges of a generated build.ninja run).
    BuildNode(BuildNodeArgs),
    /// Load built scenes, simulate them with their extreme cases, and report whether the assets
    /// hold up (exit 1 when a check fails, 2 when a scene cannot be loaded).
    Check(CheckArgs),
    /// Trace a painted branch part: segment list, straightened strip, trace and report.
    Trace(TraceArgs),
    /// Measure the simulation's error against a 64x finer reference while sweeping its cost knobs;
    /// write JSON, CSV, log-log SVG plots and a summary.
    SimReport(SimReportArgs),
    /// Draw plants and scenes as the game will show them (stills, animations, trace overlays, the
    /// check verdict) into a gallery page, rebuilding stale assets first; --watch keeps it fresh.
    Preview(PreviewArgs),
}

#[derive(Debug, Args)]
pub struct PreviewArgs {
    #[command(flatten)]
    pub project: ProjectArgs,
    /// Plants and scenes to preview (`plant:NAME` or `scene:NAME` when a name is both)
    /// [default: every plant and scene].
    #[arg(value_name = "PLANT|SCENE")]
    pub names: Vec<String>,
    /// The preview folder: index.html, the images, status.json.
    #[arg(short = 'o', long = "output", value_name = "DIR")]
    pub output: std::path::PathBuf,
    /// Keep watching assets-src/ and refresh what changed; the open page reloads itself.
    #[arg(long)]
    pub watch: bool,
    /// Do not build: fail naming what is stale instead.
    #[arg(long)]
    pub no_build: bool,
    /// Print how long each phase of the refresh took.
    #[arg(long)]
    pub timings: bool,
}

#[derive(Debug, Args)]
pub struct SimReportArgs {
    /// Folder the report is written to (created if missing).
    #[arg(short = 'o', long = "output", value_name = "DIR")]
    pub output: PathBuf,
    /// Fewer and shorter runs (for tests); the shape stays, the figures are noisier.
    #[arg(long)]
    pub quick: bool,
}

/// Where the project is.
#[derive(Debug, Args)]
pub struct ProjectArgs {
    /// The project folder, holding assets-src/ and build-out/.
    #[arg(short = 'C', long = "project", value_name = "DIR", default_value = ".")]
    pub project: PathBuf,
}

/// What a build, a dry run or a graph covers.
#[derive(Debug, Args)]
pub struct TargetArgs {
    /// Build only what this scene needs (repeatable); without --scene or --asset, what every scene needs.
    #[arg(long = "scene", value_name = "NAME")]
    pub scenes: Vec<String>,
    /// Build this asset and what it needs (repeatable).
    #[arg(long = "asset", value_name = "NAME")]
    pub assets: Vec<String>,
    /// Build every asset, including those no scene uses.
    #[arg(long, conflicts_with_all = ["scenes", "assets"])]
    pub all: bool,
}

#[derive(Debug, Args)]
pub struct BuildArgs {
    #[command(flatten)]
    pub project: ProjectArgs,
    #[command(flatten)]
    pub targets: TargetArgs,
    /// Jobs to run at once [default: one per core; under make -jN, make's jobserver also limits].
    #[arg(short = 'j', long = "jobs", value_name = "N")]
    pub jobs: Option<usize>,
    /// Most memory-heavy stages (distance fields, tracing) at once [default: -j]; they also start
    /// only while their estimated memory (from their images' sizes) fits 3/4 of free memory.
    #[arg(long, value_name = "N")]
    pub heavy_jobs: Option<usize>,
    /// Plan and say why each node would run; run and write nothing. Exit code 1 when work is pending.
    #[arg(short = 'n', long, conflicts_with = "check")]
    pub dry_run: bool,
    /// For every node that runs, print the first thing that changed since its last build.
    #[arg(long)]
    pub explain: bool,
    /// For CI: list stale, missing and hand-edited outputs and exit 1 if there are any; write nothing.
    #[arg(long)]
    pub check: bool,
    /// Fail at once when another sprig run holds build-out/, instead of waiting for it.
    #[arg(long)]
    pub no_wait: bool,
    /// `json`: one JSON object per event on stdout, for CI.
    #[arg(long, value_enum, default_value_t)]
    pub message_format: crate::graph::report::MessageFormat,
    /// A Bazel HTTP remote cache (bazel-remote, nginx WebDAV) to download converted outputs from
    /// [default: $SPRIG_REMOTE_CACHE, else `url` of `[remote-cache]` in assets-src/sprig.toml].
    /// Credentials: $SPRIG_REMOTE_TOKEN, or $SPRIG_REMOTE_USER and $SPRIG_REMOTE_PASSWORD.
    #[arg(long, value_name = "URL")]
    pub remote_cache: Option<String>,
    /// Also upload what this build converts (for CI; also SPRIG_REMOTE_UPLOAD=1).
    #[arg(long)]
    pub remote_upload: bool,
    /// Requests to the remote cache in flight at once, beside the -j local jobs [default:
    /// $SPRIG_REMOTE_JOBS, else `jobs` of `[remote-cache]`, else 16].
    #[arg(long, value_name = "N")]
    pub remote_jobs: Option<usize>,
}

#[derive(Debug, Args)]
pub struct CleanArgs {
    #[command(flatten)]
    pub project: ProjectArgs,
    /// Remove only files that no asset of the manifest builds any more (and leftover temporary files).
    #[arg(long)]
    pub dead: bool,
    /// List what would be removed; remove nothing.
    #[arg(short = 'n', long)]
    pub dry_run: bool,
    /// Fail at once when another sprig run holds build-out/.
    #[arg(long)]
    pub no_wait: bool,
}

/// Output formats of `sprig graph`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum GraphFormat {
    Dot,
    Json,
    Ninja,
}

#[derive(Debug, Args)]
pub struct GraphArgs {
    #[command(flatten)]
    pub project: ProjectArgs,
    #[command(flatten)]
    pub targets: TargetArgs,
    #[arg(long, value_enum, default_value = "dot")]
    pub format: GraphFormat,
    /// Write to this file instead of stdout.
    #[arg(short = 'o', long = "output", value_name = "FILE")]
    pub output: Option<PathBuf>,
    /// With --format ninja: the command edges run [default: this sprig's own path].
    #[arg(long, value_name = "COMMAND")]
    pub sprig: Option<String>,
}

#[derive(Debug, Args)]
pub struct BuildNodeArgs {
    #[command(flatten)]
    pub project: ProjectArgs,
    /// The node, as KIND:NAME (`sprig graph --format json` lists them).
    pub node: String,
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
    /// Wall seconds one scene's check may take (`inf`: no limit). A case still running when it
    /// runs out is cut and the rest skipped; each fails by name (exit 1).
    #[arg(long, value_name = "SECONDS", default_value_t = sprig_runtime::check::DEFAULT_TIME_BUDGET)]
    pub time_budget: f64,
    /// `human` prints one line per scene (verdict, run time, the metric with the least margin) and
    /// the full table of a failing scene; `json` prints one JSON object per scene per line.
    #[arg(long, value_enum, default_value_t = MessageFormat::Human)]
    pub message_format: MessageFormat,
    /// Print the full table of every scene, passing or not (human format).
    #[arg(short, long)]
    pub verbose: bool,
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
    /// Skip closed paths, shapes and text in an SVG trace, with a warning listing them.
    #[arg(long)]
    pub ignore_closed: bool,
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
    let not_a_size = || format!("{text:?} is not WxH, e.g. 64x64");
    let (width, height) = text.split_once(['x', 'X']).ok_or_else(not_a_size)?;
    let side = |side: &str| side.trim().parse::<u32>().map_err(|_| not_a_size());
    Ok([side(width)?, side(height)?])
}

#[derive(Debug, Args)]
pub struct SdfReportArgs {
    /// Masks to measure (TGA or PNG) at their own size; default: the standard masks (circle,
    /// blobs, points, line, silhouette) at every --sizes.
    pub masks: Vec<PathBuf>,
    /// Folder for report.json, report.csv, error-vs-time.svg, summary.md and the masks as TGA.
    #[arg(short = 'o', long = "output", required = true)]
    pub output: PathBuf,
    /// Sizes of the standard masks (comma-separated); add 8192 on request.
    #[arg(long, value_delimiter = ',', default_values_t = [256usize, 1024, 4096])]
    pub sizes: Vec<usize>,
    /// Timed runs per method (after one warm-up); the median is reported.
    #[arg(long, default_value_t = 5)]
    pub runs: usize,
    /// The 8-bit band whose codes are compared, in pixels.
    #[arg(long, default_value_t = 8.0)]
    pub spread: f32,
}
