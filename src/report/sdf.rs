//! Error against run time (`sprig sdf-report`): every method on every mask and size, scored
//! against the exact transform (and, where the true edge is known, against it), timed as the
//! median of several runs, and written as JSON, CSV, an SVG plot and a Markdown summary.

use anyhow::Result;
use plotters::prelude::*;
use serde::Serialize;
use sprig_runtime::format::sdf::encode_a8;

use super::plot::{self, Frame};
use super::table::{self, Column};
use super::timing::{Timings, time};
use crate::mask::{Coverage, Mask};
use crate::sdf::shapes::{self, Shape};
use crate::sdf::{Field, Method, exact, signed_field, subpixel};

/// One measured point: a method on a mask at a size.
#[derive(Debug, Clone, Serialize)]
pub struct Measurement {
    pub mask: String,
    pub width: usize,
    pub height: usize,
    pub method: String,
    /// What the errors are measured against: `exact` (the exact transform of the same binary
    /// mask) or `true-edge` (the analytic or supersampled edge of an antialiased shape).
    pub reference: &'static str,
    pub max_error_px: f64,
    pub mean_error_px: f64,
    pub rms_error_px: f64,
    pub p99_error_px: f64,
    /// Pixels with |reference| <= spread, and among them those whose 8-bit code differs.
    pub band_pixels: u64,
    pub band_codes_differing: u64,
    pub band_max_error_px: f64,
    pub median_ms: f64,
    pub min_ms: f64,
    pub max_ms: f64,
    pub ns_per_pixel: f64,
    pub runs: usize,
}

/// Error statistics of `field` against `reference` (both in pixels), band of `spread`.
pub fn score(field: &[f32], reference: &[f32], spread: f32) -> ErrorStats {
    let mut errors: Vec<f32> = field.iter().zip(reference).map(|(&a, &b)| (a - b).abs()).collect();
    let (mut band_pixels, mut band_codes, mut band_max) = (0u64, 0u64, 0.0f32);
    for ((&a, &b), &error) in field.iter().zip(reference).zip(&errors) {
        if b.abs() <= spread {
            band_pixels += 1;
            band_max = band_max.max(error);
            band_codes += u64::from(encode_a8(a, spread) != encode_a8(b, spread));
        }
    }
    let count = errors.len().max(1) as f64;
    let mean = errors.iter().map(|&e| f64::from(e)).sum::<f64>() / count;
    let rms = (errors.iter().map(|&e| f64::from(e) * f64::from(e)).sum::<f64>() / count).sqrt();
    let p99_index = ((errors.len() as f64 * 0.99) as usize).min(errors.len().saturating_sub(1));
    let (_, &mut p99, _) = errors.select_nth_unstable_by(p99_index, f32::total_cmp);
    let max = errors.iter().copied().fold(0.0f32, f32::max);
    ErrorStats {
        max: f64::from(max),
        mean,
        rms,
        p99: f64::from(p99),
        band_pixels,
        band_codes,
        band_max: f64::from(band_max),
    }
}

/// What [`score`] finds: error statistics over all pixels and over the 8-bit band.
#[derive(Debug, Clone, Copy)]
pub struct ErrorStats {
    pub max: f64,
    pub mean: f64,
    pub rms: f64,
    pub p99: f64,
    pub band_pixels: u64,
    pub band_codes: u64,
    pub band_max: f64,
}

/// A mask to measure and, when known, its true edge as an antialiased shape.
#[derive(Debug, Clone)]
pub struct Subject {
    pub name: String,
    pub mask: Mask,
    /// Coverage and true distance, for the coverage-aware method and the true-edge scores.
    pub antialiased: Option<shapes::Antialiased>,
}

/// The default subjects at `size`: the five standard shapes; the circle and the silhouette carry
/// their antialiased versions (the silhouette's only up to 1024, its reference is costly).
pub fn default_subjects(size: usize) -> Vec<Subject> {
    Shape::ALL
        .into_iter()
        .map(|shape| {
            let antialiased = match shape {
                Shape::Circle => Some(shapes::antialiased_circle(size)),
                Shape::Silhouette if size <= 1024 => Some(shapes::antialiased_silhouette(size, 8, 8)),
                _ => None,
            };
            Subject { name: shape.name().to_string(), mask: shape.mask(size), antialiased }
        })
        .collect()
}

/// Every method on `subject`: dead reckoning and exact against the exact field; where the true
/// edge is known, both binary methods and the coverage-aware one against it too.
pub fn measure(subject: &Subject, runs: usize, spread: f32) -> Vec<Measurement> {
    let mask = &subject.mask;
    let (width, height) = (mask.width, mask.height);
    let pixels = (width * height) as f64;
    let mut out = Vec::new();
    let (reference, exact_timings) = time(runs, || exact::signed_field(mask));
    let mut push = |method: &str, reference_name: &'static str, field: &Field, truth: &[f32], timing: Timings| {
        let stats = score(&field.values, truth, spread);
        out.push(Measurement {
            mask: subject.name.clone(),
            width,
            height,
            method: method.to_string(),
            reference: reference_name,
            max_error_px: stats.max,
            mean_error_px: stats.mean,
            rms_error_px: stats.rms,
            p99_error_px: stats.p99,
            band_pixels: stats.band_pixels,
            band_codes_differing: stats.band_codes,
            band_max_error_px: stats.band_max,
            median_ms: timing.median,
            min_ms: timing.min,
            max_ms: timing.max,
            ns_per_pixel: timing.median * 1e6 / pixels,
            runs,
        });
    };
    let (dead_reckoning, dr_timings) = time(runs, || signed_field(mask, Method::DeadReckoning));
    push("dead-reckoning", "exact", &dead_reckoning, &reference.values, dr_timings);
    push("exact", "exact", &reference, &reference.values, exact_timings);
    if let Some(antialiased) = &subject.antialiased {
        let coverage: &Coverage = &antialiased.coverage;
        let binary = coverage.threshold(0.5);
        let truth = &antialiased.true_distance;
        let (binary_dr, _) = time(0, || signed_field(&binary, Method::DeadReckoning));
        push("dead-reckoning (binary of antialiased)", "true-edge", &binary_dr, truth, dr_timings);
        let (binary_exact, _) = time(0, || signed_field(&binary, Method::Exact));
        push("exact (binary of antialiased)", "true-edge", &binary_exact, truth, exact_timings);
        let (coverage_aware, timings) = time(runs, || subpixel::signed_field(coverage));
        push("subpixel (coverage)", "true-edge", &coverage_aware, truth, timings);
    }
    out
}

/// The mask of `subject` as a file of the report: `masks/NAME-WIDTH.tga`, 8-bit gray (so the
/// peer tools can be timed on the very same images).
pub fn mask_file(subject: &Subject) -> Result<(String, Vec<u8>)> {
    let mask = &subject.mask;
    let pixels: Vec<u8> = mask.inside.iter().map(|&inside| if inside { 255 } else { 0 }).collect();
    let tga = crate::image_io::encode_tga_gray(mask.width, mask.height, &pixels)?;
    Ok((format!("masks/{}-{}.tga", subject.name, mask.width), tga))
}

/// The JSON report: the settings, the thread count and every measurement.
pub fn json(measurements: &[Measurement], spread: f32, runs: usize) -> Result<Vec<u8>> {
    Ok(serde_json::to_vec_pretty(&serde_json::json!({
        "format": "sprig-sdf-report",
        "spread": spread,
        "runs": runs,
        "threads": rayon::current_num_threads(),
        "measurements": measurements,
    }))?)
}

/// The SVG plot: error against run time, one point per method, mask and size; time on a log
/// axis, max error (against the method's reference) on a log axis whose floor stands for exact.
pub fn plot_svg(measurements: &[Measurement]) -> Result<String> {
    let max_ms = measurements.iter().map(|m| m.median_ms).fold(1.0, f64::max) * 2.0;
    let min_ms = measurements.iter().map(|m| m.median_ms).fold(f64::INFINITY, f64::min).max(1e-3) / 2.0;
    // Exact results (error 0) sit on the floor of the log axis.
    let floor = 1e-4;
    let max_error = measurements.iter().map(|m| m.max_error_px).fold(1.0, f64::max) * 2.0;
    let frame = Frame {
        size: (960, 600),
        title: "sprig sdf-report: max error against run time",
        title_size: 22,
        label_areas: (48, 64),
        x_label: "median wall time, ms (log)",
        y_label: "max error, px (log; 1e-4 = exact)",
        x_range: min_ms..max_ms,
        y_range: floor..max_error,
    };
    let methods = [
        "dead-reckoning",
        "exact",
        "dead-reckoning (binary of antialiased)",
        "exact (binary of antialiased)",
        "subpixel (coverage)",
    ];
    let colours = [RED, BLUE, MAGENTA, CYAN, GREEN];
    plot::svg(&frame, |chart| {
        for (method, colour) in methods.iter().zip(colours) {
            let points: Vec<(f64, f64, String)> = measurements
                .iter()
                .filter(|m| m.method == *method)
                .map(|m| (m.median_ms.max(min_ms), m.max_error_px.max(floor), format!("{} {}", m.mask, m.width)))
                .collect();
            if points.is_empty() {
                continue;
            }
            chart
                .draw_series(points.iter().map(|(x, y, _)| Circle::new((*x, *y), 4, colour.filled())))?
                .label(*method)
                .legend(move |(x, y)| Circle::new((x, y), 4, colour.filled()));
            chart.draw_series(
                points.iter().map(|(x, y, label)| Text::new(label.clone(), (*x, *y), ("sans-serif", 10).into_font())),
            )?;
        }
        Ok(())
    })
}

/// The columns of the CSV table.
const CSV: [Column<Measurement>; 17] = [
    Column::new("mask", |m| m.mask.clone()),
    Column::new("width", |m| m.width.to_string()),
    Column::new("height", |m| m.height.to_string()),
    Column::new("method", |m| format!("\"{}\"", m.method)),
    Column::new("reference", |m| m.reference.to_string()),
    Column::new("max_error_px", |m| format!("{:.6}", m.max_error_px)),
    Column::new("mean_error_px", |m| format!("{:.8}", m.mean_error_px)),
    Column::new("rms_error_px", |m| format!("{:.8}", m.rms_error_px)),
    Column::new("p99_error_px", |m| format!("{:.6}", m.p99_error_px)),
    Column::new("band_pixels", |m| m.band_pixels.to_string()),
    Column::new("band_codes_differing", |m| m.band_codes_differing.to_string()),
    Column::new("band_max_error_px", |m| format!("{:.6}", m.band_max_error_px)),
    Column::new("median_ms", |m| format!("{:.3}", m.median_ms)),
    Column::new("min_ms", |m| format!("{:.3}", m.min_ms)),
    Column::new("max_ms", |m| format!("{:.3}", m.max_ms)),
    Column::new("ns_per_pixel", |m| format!("{:.3}", m.ns_per_pixel)),
    Column::new("runs", |m| m.runs.to_string()),
];

/// The columns of the summary's table.
const SUMMARY: [Column<Measurement>; 11] = [
    Column::new("mask", |m| m.mask.clone()),
    Column::new("size", |m| format!("{}x{}", m.width, m.height)),
    Column::new("method", |m| m.method.clone()),
    Column::new("reference", |m| m.reference.to_string()),
    Column::right("max px", |m| format!("{:.4}", m.max_error_px)),
    Column::right("mean px", |m| format!("{:.5}", m.mean_error_px)),
    Column::right("RMS px", |m| format!("{:.5}", m.rms_error_px)),
    Column::right("p99 px", |m| format!("{:.4}", m.p99_error_px)),
    Column::right("band codes differing", |m| format!("{} of {}", m.band_codes_differing, m.band_pixels)),
    Column::right("median ms", |m| format!("{:.1}", m.median_ms)),
    Column::right("ns/px", |m| format!("{:.1}", m.ns_per_pixel)),
];

/// The CSV table, one row per measurement.
pub fn csv(measurements: &[Measurement]) -> String {
    table::csv(&CSV, measurements)
}

/// A short human summary: the table as Markdown plus the worst figures per method.
pub fn summary(measurements: &[Measurement]) -> String {
    let mut out = table::markdown(&SUMMARY, measurements);
    let mut methods: Vec<&str> = measurements.iter().map(|m| m.method.as_str()).collect();
    methods.dedup();
    methods.sort();
    methods.dedup();
    out.push('\n');
    for method in methods {
        let of_method: Vec<&Measurement> = measurements.iter().filter(|m| m.method == method).collect();
        let worst_max = of_method.iter().map(|m| m.max_error_px).fold(0.0, f64::max);
        let worst_mean = of_method.iter().map(|m| m.mean_error_px).fold(0.0, f64::max);
        let codes: u64 = of_method.iter().map(|m| m.band_codes_differing).sum();
        out.push_str(&format!(
            "- {method}: worst max error {worst_max:.4} px, worst mean {worst_mean:.5} px, {codes} band codes differing in all\n"
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scores_count_band_codes_and_percentiles() {
        let reference = [0.0f32, 1.0, 2.0, 20.0];
        let field = [0.0f32, 1.0, 2.5, 21.0];
        let stats = score(&field, &reference, 8.0);
        assert_eq!((stats.max, stats.band_pixels, stats.band_codes), (1.0, 3, 1));
        assert!((stats.mean - 0.375).abs() < 1e-9);
    }
}
