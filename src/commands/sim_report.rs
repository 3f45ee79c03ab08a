//! `sprig sim-report -o DIR`: the simulation's error against cost. Silk runs a 20-link chain
//! released horizontally against the same model at a step 64 times finer than the finest setting,
//! sweeping iterations, substeps, both mixed, and the time step; terrain collision sweeps the
//! field resolution and the 8-bit encoding against the exact analytic surface. Writes
//! `report.json`, `silk.csv`, `terrain.csv`, log-log SVG plots and `summary.md`.

use std::fmt::Write as _;
use std::time::Instant;

use anyhow::{Context, Result};
use glam::{DVec2, Vec2};
use plotters::prelude::*;
use serde::Serialize;
use sprig_runtime::check::cases::silk::{ErrorAgainstReference, canonical_chain, error_against_reference, laid_out};
use sprig_runtime::format::sdf::encode_a8;
use sprig_runtime::sim::particles::sweep;
use sprig_runtime::sim::rng::SplitMix64;
use sprig_runtime::sim::silk::{LinkSolver, SolverSettings};
use sprig_runtime::sim::terrain::{DistanceField, Terrain};

use crate::cli::SimReportArgs;
use crate::fsio::StagedOutputs;

/// One silk configuration and what it cost and erred.
#[derive(Debug, Clone, Serialize)]
struct SilkRow {
    family: &'static str,
    substeps: u32,
    iterations: u32,
    frame_dt: f64,
    #[serde(flatten)]
    error: ErrorAgainstReference,
    /// Median wall time per simulated second, ms (3 runs).
    wall_ms_per_second: f64,
}

/// One terrain configuration.
#[derive(Debug, Clone, Serialize)]
struct TerrainRow {
    encoding: &'static str,
    texels_per_unit: f32,
    field_bytes: u64,
    /// Deepest residual penetration after the swept step, world units and field texels.
    max_penetration: f32,
    max_penetration_texels: f32,
    mean_penetration: f32,
    /// Largest angle between the 4-sample normal and the exact one, degrees.
    max_normal_error_deg: f32,
    samples_per_sweep: f64,
    wall_ns_per_sweep: f64,
}

#[derive(Debug, Serialize)]
struct Report {
    silk_reference_substeps: u32,
    silk: Vec<SilkRow>,
    terrain: Vec<TerrainRow>,
    shipped: SolverSummary,
}

#[derive(Debug, Serialize)]
struct SolverSummary {
    substeps: u32,
    iterations: u32,
    solver: &'static str,
}

fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}

fn silk_rows(quick: bool, progress: &mut dyn FnMut(&str)) -> Result<(Vec<SilkRow>, u32)> {
    let mut chain = laid_out(&canonical_chain(20), DVec2::X);
    // The solver's own shape: no node-distance clamp (it would hide the stretch).
    chain.max_stretch = f64::INFINITY;
    let base = SolverSettings { solver: LinkSolver::GaussSeidel, ..SolverSettings::DEFAULT };
    let finest = if quick { 16 } else { 64 };
    let reference_substeps = finest * 64;
    let reference = SolverSettings { substeps: reference_substeps, iterations: 1, ..base };
    let counts: Vec<u32> = std::iter::successors(Some(1u32), |n| Some(n * 2)).take_while(|&n| n <= finest).collect();
    let mut configs: Vec<(&'static str, u32, u32, f64)> = Vec::new();
    configs.extend(counts.iter().map(|&k| ("iterations", 1, k, 1.0 / 60.0)));
    configs.extend(counts.iter().map(|&s| ("substeps", s, 1, 1.0 / 60.0)));
    for (s, k) in [(2, 2), (4, 4), (8, 2), (2, 8), (4, 16), (16, 4)] {
        if s * k <= finest {
            configs.push(("mixed", s, k, 1.0 / 60.0));
        }
    }
    for hz in [30.0, 60.0, 120.0, 240.0, 480.0, 960.0] {
        if hz <= 60.0 * f64::from(finest) {
            configs.push(("time step", 1, 1, 1.0 / hz));
        }
    }
    let seconds = 1.0;
    let mut rows = Vec::new();
    for (family, substeps, iterations, frame_dt) in configs {
        progress(&format!("silk {family}: {substeps} substeps x {iterations} iterations at {:.0} Hz", 1.0 / frame_dt));
        let settings = SolverSettings { frame_dt, substeps, iterations, ..base };
        // The reference steps 1/60 frames; a coarser frame compares at its own, rarer, times.
        let fine = SolverSettings {
            frame_dt,
            substeps: ((f64::from(reference_substeps) * frame_dt * 60.0).round() as u32).max(1),
            ..reference
        };
        let frames = (seconds / frame_dt).round() as usize;
        let error = error_against_reference(&chain, settings, fine, frames, DVec2::ZERO)
            .context("the sim-report chain is valid")?;
        let mut walls = Vec::new();
        for _ in 0..3 {
            let start = Instant::now();
            let anchors = [chain.positions[0]];
            let mut system =
                sprig_runtime::sim::silk::SilkSystem::new(settings, std::slice::from_ref(&chain), &anchors)
                    .context("the sim-report chain is valid")?;
            let frame = sprig_runtime::sim::silk::SilkFrame {
                gravity: DVec2::new(0.0, 9.81),
                wind: DVec2::ZERO,
                anchors: &anchors,
            };
            for _ in 0..frames {
                system.step(&frame);
            }
            walls.push(start.elapsed().as_secs_f64() * 1e3 / seconds);
        }
        rows.push(SilkRow { family, substeps, iterations, frame_dt, error, wall_ms_per_second: median(walls) });
    }
    Ok((rows, reference_substeps))
}

/// The exact terrain: a solid disc of radius 40 centred in a 128 x 128 world.
const WORLD: f32 = 128.0;
const CENTRE: Vec2 = Vec2::new(64.0, 64.0);
const DISC: f32 = 40.0;

fn exact_depth(point: Vec2) -> f32 {
    DISC - point.distance(CENTRE)
}

fn terrain_rows(quick: bool, progress: &mut dyn FnMut(&str)) -> Vec<TerrainRow> {
    let shots = if quick { 300 } else { 2000 };
    let mut rows = Vec::new();
    for texels_per_unit in [0.25f32, 0.5, 1.0, 2.0, 4.0] {
        let size = (WORLD * texels_per_unit) as u32;
        let texel = 1.0 / texels_per_unit;
        let distances: Vec<f32> = (0..size * size)
            .map(|index| {
                let centre = (Vec2::new((index % size) as f32, (index / size) as f32) + 0.5) * texel;
                exact_depth(centre) * texels_per_unit
            })
            .collect();
        let spread = 8.0;
        let bytes: Vec<u8> = distances.iter().map(|&d| encode_a8(d, spread)).collect();
        for encoding in ["f32", "a8"] {
            progress(&format!("terrain {encoding} at {texels_per_unit} texels per unit"));
            let field = match encoding {
                "f32" => DistanceField::from_distances(size, size, distances.clone()),
                _ => DistanceField::from_a8(size, size, &bytes, spread),
            };
            let Some(field) = field else { continue };
            let terrain = Terrain::new(field, texel, Vec2::ZERO);
            let mut rng = SplitMix64::new(42);
            let (mut worst, mut sum, mut normal_worst, mut samples) = (0.0f32, 0.0f32, 0.0f32, 0u64);
            let start = Instant::now();
            for _ in 0..shots {
                let angle = rng.next_f32() * std::f32::consts::TAU;
                let outward = Vec2::from_angle(angle);
                let radius = 0.5;
                let from = CENTRE + outward * (DISC + radius + 0.5 + rng.next_f32() * 2.0);
                let to = from - outward * 3.0 + outward.perp() * (rng.next_f32() - 0.5);
                let outcome = sweep(&terrain, from, to, radius);
                samples += u64::from(outcome.samples);
                let penetration = (radius + exact_depth(outcome.position)).max(0.0);
                worst = worst.max(penetration);
                sum += penetration;
                if let Some(normal) = outcome.contact {
                    let exact = (outcome.position - CENTRE).normalize();
                    normal_worst = normal_worst.max(normal.dot(exact).clamp(-1.0, 1.0).acos().to_degrees());
                }
            }
            let wall = start.elapsed().as_secs_f64() * 1e9 / f64::from(shots);
            rows.push(TerrainRow {
                encoding,
                texels_per_unit,
                field_bytes: u64::from(size) * u64::from(size) * if encoding == "f32" { 4 } else { 1 },
                max_penetration: worst,
                max_penetration_texels: worst * texels_per_unit,
                mean_penetration: sum / shots as f32,
                max_normal_error_deg: normal_worst,
                samples_per_sweep: samples as f64 / f64::from(shots),
                wall_ns_per_sweep: wall,
            });
        }
    }
    rows
}

/// A log-log chart with one curve per named series.
fn plot(title: &str, x_label: &str, y_label: &str, series: &[(String, Vec<(f64, f64)>)]) -> Result<String> {
    let points = series.iter().flat_map(|(_, values)| values).filter(|(x, y)| *x > 0.0 && *y > 0.0);
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, 0.0f64, f64::INFINITY, 0.0f64);
    for &(x, y) in points {
        (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
    }
    if !(x0.is_finite() && y0.is_finite()) {
        (x0, x1, y0, y1) = (1.0, 10.0, 1.0, 10.0);
    }
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (860, 540)).into_drawing_area();
        root.fill(&WHITE).map_err(|error| anyhow::anyhow!("plot: {error}"))?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 20))
            .margin(16)
            .x_label_area_size(44)
            .y_label_area_size(70)
            .build_cartesian_2d((x0 / 1.5..x1 * 1.5).log_scale(), (y0 / 1.5..y1 * 1.5).log_scale())
            .map_err(|error| anyhow::anyhow!("plot: {error}"))?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(y_label)
            .draw()
            .map_err(|error| anyhow::anyhow!("plot: {error}"))?;
        for (index, (name, values)) in series.iter().enumerate() {
            let colour = Palette99::pick(index).to_rgba();
            let values: Vec<(f64, f64)> = values.iter().copied().filter(|(x, y)| *x > 0.0 && *y > 0.0).collect();
            chart
                .draw_series(LineSeries::new(values.clone(), colour.stroke_width(2)))
                .map_err(|error| anyhow::anyhow!("plot: {error}"))?
                .label(name.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
            chart
                .draw_series(values.iter().map(|&point| Circle::new(point, 3, colour.filled())))
                .map_err(|error| anyhow::anyhow!("plot: {error}"))?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|error| anyhow::anyhow!("plot: {error}"))?;
        root.present().map_err(|error| anyhow::anyhow!("plot: {error}"))?;
    }
    Ok(svg)
}

fn families(rows: &[SilkRow], y: impl Fn(&SilkRow) -> f64) -> Vec<(String, Vec<(f64, f64)>)> {
    ["iterations", "substeps", "mixed", "time step"]
        .iter()
        .map(|family| {
            let mut values: Vec<(f64, f64)> = rows
                .iter()
                .filter(|row| row.family == *family)
                .map(|row| (row.error.projections_per_second, y(row)))
                .collect();
            values.sort_by(|a, b| a.0.total_cmp(&b.0));
            (family.to_string(), values)
        })
        .collect()
}

fn summary(rows: &[SilkRow], terrain: &[TerrainRow], reference_substeps: u32) -> String {
    let find = |family: &str, s: u32, k: u32| {
        rows.iter().find(|row| row.family == family && row.substeps == s && row.iterations == k && row.frame_dt > 0.016)
    };
    let mut text = String::new();
    let _ = writeln!(text, "# sprig sim-report\n");
    let _ = writeln!(
        text,
        "Silk: 20 links, 1 m, released horizontally, 1 s at 60 Hz, Gauss-Seidel XPBD without the node-distance clamp, \
         against the same model at {reference_substeps} substeps per frame (64x finer than the finest setting).\n"
    );
    let _ = writeln!(
        text,
        "| family | S | K | Hz | projections/s | position error (m) | max stretch | max energy gain (MgL) | wall ms/s |"
    );
    let _ = writeln!(text, "|---|---|---|---|---|---|---|---|---|");
    for row in rows {
        let _ = writeln!(
            text,
            "| {} | {} | {} | {:.0} | {:.0} | {:.4} | {:.4} | {:.2e} | {:.3} |",
            row.family,
            row.substeps,
            row.iterations,
            1.0 / row.frame_dt,
            row.error.projections_per_second,
            row.error.position_error,
            row.error.max_strain,
            row.error.max_energy_gain,
            row.wall_ms_per_second
        );
    }
    let finest = rows.iter().filter(|row| row.family == "substeps").map(|row| row.substeps).max().unwrap_or(1);
    if let (Some(substeps), Some(iterations)) = (find("substeps", finest, 1), find("iterations", 1, finest)) {
        let _ = writeln!(
            text,
            "\nAt equal cost ({:.0} projections per second), {finest} substeps are {:.0}x more accurate in position and {:.0}x in \
             stretch than {finest} iterations; iterations plateau at {:.3} m of position error, because the large step's \
             time discretisation dominates (Macklin et al. 2019).",
            substeps.error.projections_per_second,
            iterations.error.position_error / substeps.error.position_error.max(1e-12),
            iterations.error.max_strain / substeps.error.max_strain.max(1e-12),
            iterations.error.position_error,
        );
    }
    if let Some(shipped) = find("substeps", 16, 1) {
        let _ = writeln!(
            text,
            "\nShipped default: 16 substeps x 1 iteration (position error {:.4} m, stretch {:.2}% without the clamp), the \
             cheapest substep count inside the 5 cm / 10% budget with margin (8 substeps sit at the edge), plus the 1% \
             node-distance clamp and the direct solve for chains longer than 32 links.",
            shipped.error.position_error,
            100.0 * shipped.error.max_strain
        );
    }
    let _ = writeln!(
        text,
        "\nTerrain collision (swept, radius 0.5) against the exact disc, field resolution and encoding (A8 spread 8):\n"
    );
    let _ = writeln!(
        text,
        "| encoding | texels/unit | bytes | max penetration (texels) | max normal error (deg) | samples/sweep | ns/sweep |"
    );
    let _ = writeln!(text, "|---|---|---|---|---|---|---|");
    for row in terrain {
        let _ = writeln!(
            text,
            "| {} | {} | {} | {:.4} | {:.2} | {:.1} | {:.0} |",
            row.encoding,
            row.texels_per_unit,
            row.field_bytes,
            row.max_penetration_texels,
            row.max_normal_error_deg,
            row.samples_per_sweep,
            row.wall_ns_per_sweep
        );
    }
    let _ = writeln!(text, "\nWall times are medians on a shared machine: compare rows of one run, not runs.");
    text
}

fn silk_csv(rows: &[SilkRow]) -> String {
    let mut text = String::from(
        "family,substeps,iterations,frame_dt,projections_per_second,position_error_m,max_strain,max_energy_gain_mgl,final_energy_drift_mgl,wall_ms_per_second\n",
    );
    for row in rows {
        let e = &row.error;
        let _ = writeln!(
            text,
            "{},{},{},{},{},{},{},{},{},{}",
            row.family,
            row.substeps,
            row.iterations,
            row.frame_dt,
            e.projections_per_second,
            e.position_error,
            e.max_strain,
            e.max_energy_gain,
            e.final_energy_drift,
            row.wall_ms_per_second
        );
    }
    text
}

fn terrain_csv(rows: &[TerrainRow]) -> String {
    let mut text = String::from(
        "encoding,texels_per_unit,field_bytes,max_penetration,max_penetration_texels,mean_penetration,max_normal_error_deg,samples_per_sweep,wall_ns_per_sweep\n",
    );
    for row in rows {
        let _ = writeln!(
            text,
            "{},{},{},{},{},{},{},{},{}",
            row.encoding,
            row.texels_per_unit,
            row.field_bytes,
            row.max_penetration,
            row.max_penetration_texels,
            row.mean_penetration,
            row.max_normal_error_deg,
            row.samples_per_sweep,
            row.wall_ns_per_sweep
        );
    }
    text
}

pub fn run(args: &SimReportArgs) -> Result<u8> {
    let quiet = std::env::var_os("CI").is_some();
    let mut progress = |message: &str| {
        if !quiet {
            eprintln!("sim-report: {message}");
        }
    };
    let (silk, reference_substeps) = silk_rows(args.quick, &mut progress)?;
    let terrain = terrain_rows(args.quick, &mut progress);
    let position = plot(
        "Silk: position error against cost (20 links, 1 s)",
        "constraint projections per simulated second",
        "time-averaged RMS position error (m)",
        &families(&silk, |row| row.error.position_error),
    )?;
    let stretch = plot(
        "Silk: maximum stretch against cost",
        "constraint projections per simulated second",
        "max |len - L| / L",
        &families(&silk, |row| row.error.max_strain),
    )?;
    let mut terrain_series = Vec::new();
    for encoding in ["f32", "a8"] {
        let values = terrain
            .iter()
            .filter(|row| row.encoding == encoding)
            .map(|row| (row.field_bytes as f64, f64::from(row.max_penetration).max(1e-7)))
            .collect();
        terrain_series.push((encoding.to_string(), values));
    }
    let penetration = plot(
        "Terrain: penetration against field size",
        "field bytes",
        "max penetration (world units, radius 0.5)",
        &terrain_series,
    )?;
    let report = Report {
        silk_reference_substeps: reference_substeps,
        shipped: SolverSummary { substeps: 16, iterations: 1, solver: "auto" },
        silk,
        terrain,
    };
    let mut json = serde_json::to_vec_pretty(&report)?;
    json.push(b'\n');
    let mut staged = StagedOutputs::new();
    let out = &args.output;
    staged.stage(&out.join("report.json"), &json)?;
    staged.stage(&out.join("silk.csv"), silk_csv(&report.silk).as_bytes())?;
    staged.stage(&out.join("terrain.csv"), terrain_csv(&report.terrain).as_bytes())?;
    staged.stage(&out.join("silk_position_error.svg"), position.as_bytes())?;
    staged.stage(&out.join("silk_stretch.svg"), stretch.as_bytes())?;
    staged.stage(&out.join("terrain_penetration.svg"), penetration.as_bytes())?;
    let text = summary(&report.silk, &report.terrain, reference_substeps);
    staged.stage(&out.join("summary.md"), text.as_bytes())?;
    staged.commit()?;
    print!("{text}");
    Ok(0)
}
