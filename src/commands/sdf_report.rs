//! `sprig sdf-report`: runs [`crate::sdf::report`] over the standard masks (or the given ones)
//! and writes its JSON, CSV, SVG plot, Markdown summary and the masks themselves (as TGA, so the
//! peer tools can be timed on the very same images).

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use crate::cli::SdfReportArgs;
use crate::error::input_error;
use crate::fsio::StagedOutputs;
use crate::sdf::report::{self, Subject};
use crate::sdf::{SdfSettings, convert};

pub fn run(args: &SdfReportArgs) -> Result<u8> {
    if !(args.spread.is_finite() && args.spread > 0.0) {
        return Err(input_error(format!("--spread {} is not allowed: a finite number of pixels > 0", args.spread)));
    }
    if let Some(size) = args.sizes.iter().find(|&&size| size == 0 || size > 8192) {
        return Err(input_error(format!("--sizes {size} is not allowed: sizes in 1..=8192")));
    }
    // Decode every given mask before measuring anything.
    let mut subjects: Vec<Subject> = Vec::new();
    for path in &args.masks {
        let bytes =
            std::fs::read(path).map_err(|error| input_error(format!("{}: cannot read: {error}", path.display())))?;
        let source = convert::decode_source(&bytes, path, &SdfSettings::default())?;
        let name = path.file_stem().map(|stem| stem.to_string_lossy().into_owned()).unwrap_or_default();
        subjects.push(Subject { name, mask: source.mask, antialiased: None });
    }
    let sizes: Vec<usize> = if args.masks.is_empty() { args.sizes.clone() } else { Vec::new() };
    let total = subjects.len() + sizes.len() * 5;
    let progress = ProgressBar::with_draw_target(Some(total as u64), ProgressDrawTarget::stderr());
    progress.set_style(ProgressStyle::with_template("{bar:30} {pos}/{len} {msg}").expect("static template"));
    if std::env::var_os("CI").is_some() {
        progress.set_draw_target(ProgressDrawTarget::hidden());
    }

    let mut measurements = Vec::new();
    let mut staged = StagedOutputs::new();
    let mut measure = |subject: &Subject, measurements: &mut Vec<report::Measurement>| -> Result<()> {
        progress.set_message(format!("{} {}x{}", subject.name, subject.mask.width, subject.mask.height));
        measurements.extend(report::measure(subject, args.runs, args.spread));
        let pixels: Vec<u8> = subject.mask.inside.iter().map(|&inside| if inside { 255 } else { 0 }).collect();
        let tga = crate::image_io::encode_tga_gray(subject.mask.width, subject.mask.height, &pixels)?;
        let name = format!("masks/{}-{}.tga", subject.name, subject.mask.width);
        staged.stage(&args.output.join(name), &tga)?;
        progress.inc(1);
        Ok(())
    };
    for subject in &subjects {
        measure(subject, &mut measurements)?;
    }
    for &size in &sizes {
        for subject in report::default_subjects(size) {
            measure(&subject, &mut measurements)?;
        }
    }
    progress.finish_and_clear();

    let json = serde_json::to_vec_pretty(&serde_json::json!({
        "format": "sprig-sdf-report",
        "spread": args.spread,
        "runs": args.runs,
        "threads": rayon::current_num_threads(),
        "measurements": measurements,
    }))?;
    staged.stage(&args.output.join("report.json"), &json)?;
    staged.stage(&args.output.join("report.csv"), report::csv(&measurements).as_bytes())?;
    staged.stage(&args.output.join("error-vs-time.svg"), report::plot_svg(&measurements)?.as_bytes())?;
    let summary = report::summary(&measurements);
    staged.stage(&args.output.join("summary.md"), summary.as_bytes())?;
    staged.commit().context("writing the report")?;
    print!("{summary}");
    Ok(0)
}
