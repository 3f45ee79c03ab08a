//! `sprig sdf-report`: runs [`crate::report::sdf`] over the standard masks (or the given ones)
//! and writes its JSON, CSV, SVG plot, Markdown summary and the masks themselves, all or none.

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

use crate::cli::SdfReportArgs;
use crate::error::{cannot_read, input_error};
use crate::fsio::StagedOutputs;
use crate::report::sdf::{self, Subject};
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
        let bytes = std::fs::read(path).map_err(cannot_read(path))?;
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
    let mut measure = |subject: &Subject, measurements: &mut Vec<sdf::Measurement>| -> Result<()> {
        progress.set_message(format!("{} {}x{}", subject.name, subject.mask.width, subject.mask.height));
        measurements.extend(sdf::measure(subject, args.runs, args.spread));
        let (name, tga) = sdf::mask_file(subject)?;
        staged.stage(&args.output.join(name), &tga)?;
        progress.inc(1);
        Ok(())
    };
    for subject in &subjects {
        measure(subject, &mut measurements)?;
    }
    for &size in &sizes {
        for subject in sdf::default_subjects(size) {
            measure(&subject, &mut measurements)?;
        }
    }
    progress.finish_and_clear();

    let summary = sdf::summary(&measurements);
    staged.stage(&args.output.join("report.json"), &sdf::json(&measurements, args.spread, args.runs)?)?;
    staged.stage(&args.output.join("report.csv"), sdf::csv(&measurements).as_bytes())?;
    staged.stage(&args.output.join("error-vs-time.svg"), sdf::plot_svg(&measurements)?.as_bytes())?;
    staged.stage(&args.output.join("summary.md"), summary.as_bytes())?;
    staged.commit().context("writing the report")?;
    print!("{summary}");
    Ok(0)
}
