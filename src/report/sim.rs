//! The simulation's error against cost (`sprig sim-report`). Silk runs a 20-link chain released
//! horizontally against the same model at a step 64 times finer than the finest setting,
//! sweeping iterations, substeps, both mixed, and the time step; terrain collision sweeps the
//! field resolution and the 8-bit encoding against the exact analytic surface. Written as
//! `report.json`, `silk.csv`, `terrain.csv`, log-log SVG plots and `summary.md`.

use std::fmt::Write as _;
use std::time::Instant;

use anyhow::{Context, Result};
use glam::{DVec2, Vec2};
use serde::Serialize;
use sprig_runtime::check::cases::silk::{ErrorAgainstReference, canonical_chain, error_against_reference, laid_out};
use sprig_runtime::format::sdf::encode_a8;
use sprig_runtime::sim::particles::sweep;
use sprig_runtime::sim::rng::SplitMix64;
use sprig_runtime::sim::silk::{LinkSolver, SilkFrame, SilkSystem, SolverSettings};
use sprig_runtime::sim::terrain::{DistanceField, Terrain};

use super::plot;
use super::table::{self, Column};
use super::timing::median;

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

/// Every measurement of a run, as `report.json` holds it.
#[derive(Debug, Serialize)]
pub struct Report {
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

/// Runs every measurement; `quick` runs fewer and shorter ones (for tests). `progress` hears
/// which configuration runs next.
pub fn measure(quick: bool, progress: &mut dyn FnMut(&str)) -> Result<Report> {
    let (silk, reference_substeps) = silk_rows(quick, progress)?;
    let terrain = terrain_rows(quick, progress);
    Ok(Report {
        silk_reference_substeps: reference_substeps,
        shipped: SolverSummary { substeps: 16, iterations: 1, solver: "auto" },
        silk,
        terrain,
    })
}

const CHAIN_IS_VALID: &str = "the sim-report chain is valid";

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
        let error = error_against_reference(&chain, settings, fine, frames, DVec2::ZERO).context(CHAIN_IS_VALID)?;
        let mut walls = Vec::new();
        for _ in 0..3 {
            let start = Instant::now();
            let anchors = [chain.positions[0]];
            let mut system =
                SilkSystem::new(settings, std::slice::from_ref(&chain), &anchors).context(CHAIN_IS_VALID)?;
            let frame = SilkFrame { gravity: DVec2::new(0.0, 9.81), wind: DVec2::ZERO, anchors: &anchors };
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

/// The report's files, by name: the JSON, the CSV tables, the plots and the summary.
pub fn files(report: &Report) -> Result<Vec<(&'static str, Vec<u8>)>> {
    const COST: &str = "constraint projections per simulated second";
    let position = plot::curves(
        "Silk: position error against cost (20 links, 1 s)",
        COST,
        "time-averaged RMS position error (m)",
        &families(&report.silk, |row| row.error.position_error),
    )?;
    let stretch = plot::curves(
        "Silk: maximum stretch against cost",
        COST,
        "max |len - L| / L",
        &families(&report.silk, |row| row.error.max_strain),
    )?;
    let terrain_series: Vec<(String, Vec<(f64, f64)>)> = ["f32", "a8"]
        .iter()
        .map(|encoding| {
            let values = report
                .terrain
                .iter()
                .filter(|row| row.encoding == *encoding)
                .map(|row| (row.field_bytes as f64, f64::from(row.max_penetration).max(1e-7)))
                .collect();
            (encoding.to_string(), values)
        })
        .collect();
    let penetration = plot::curves(
        "Terrain: penetration against field size",
        "field bytes",
        "max penetration (world units, radius 0.5)",
        &terrain_series,
    )?;
    let mut json = serde_json::to_vec_pretty(report)?;
    json.push(b'\n');
    Ok(vec![
        ("report.json", json),
        ("silk.csv", table::csv(&SILK_CSV, &report.silk).into_bytes()),
        ("terrain.csv", table::csv(&TERRAIN_CSV, &report.terrain).into_bytes()),
        ("silk_position_error.svg", position.into_bytes()),
        ("silk_stretch.svg", stretch.into_bytes()),
        ("terrain_penetration.svg", penetration.into_bytes()),
        ("summary.md", summary(report).into_bytes()),
    ])
}

/// One curve per silk family of `y` against the cost, by increasing cost.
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

const SILK_CSV: [Column<SilkRow>; 10] = [
    Column::new("family", |row| row.family.to_string()),
    Column::new("substeps", |row| row.substeps.to_string()),
    Column::new("iterations", |row| row.iterations.to_string()),
    Column::new("frame_dt", |row| row.frame_dt.to_string()),
    Column::new("projections_per_second", |row| row.error.projections_per_second.to_string()),
    Column::new("position_error_m", |row| row.error.position_error.to_string()),
    Column::new("max_strain", |row| row.error.max_strain.to_string()),
    Column::new("max_energy_gain_mgl", |row| row.error.max_energy_gain.to_string()),
    Column::new("final_energy_drift_mgl", |row| row.error.final_energy_drift.to_string()),
    Column::new("wall_ms_per_second", |row| row.wall_ms_per_second.to_string()),
];

const TERRAIN_CSV: [Column<TerrainRow>; 9] = [
    Column::new("encoding", |row| row.encoding.to_string()),
    Column::new("texels_per_unit", |row| row.texels_per_unit.to_string()),
    Column::new("field_bytes", |row| row.field_bytes.to_string()),
    Column::new("max_penetration", |row| row.max_penetration.to_string()),
    Column::new("max_penetration_texels", |row| row.max_penetration_texels.to_string()),
    Column::new("mean_penetration", |row| row.mean_penetration.to_string()),
    Column::new("max_normal_error_deg", |row| row.max_normal_error_deg.to_string()),
    Column::new("samples_per_sweep", |row| row.samples_per_sweep.to_string()),
    Column::new("wall_ns_per_sweep", |row| row.wall_ns_per_sweep.to_string()),
];

const SILK_TABLE: [Column<SilkRow>; 9] = [
    Column::new("family", |row| row.family.to_string()),
    Column::new("S", |row| row.substeps.to_string()),
    Column::new("K", |row| row.iterations.to_string()),
    Column::new("Hz", |row| format!("{:.0}", 1.0 / row.frame_dt)),
    Column::new("projections/s", |row| format!("{:.0}", row.error.projections_per_second)),
    Column::new("position error (m)", |row| format!("{:.4}", row.error.position_error)),
    Column::new("max stretch", |row| format!("{:.4}", row.error.max_strain)),
    Column::new("max energy gain (MgL)", |row| format!("{:.2e}", row.error.max_energy_gain)),
    Column::new("wall ms/s", |row| format!("{:.3}", row.wall_ms_per_second)),
];

const TERRAIN_TABLE: [Column<TerrainRow>; 7] = [
    Column::new("encoding", |row| row.encoding.to_string()),
    Column::new("texels/unit", |row| row.texels_per_unit.to_string()),
    Column::new("bytes", |row| row.field_bytes.to_string()),
    Column::new("max penetration (texels)", |row| format!("{:.4}", row.max_penetration_texels)),
    Column::new("max normal error (deg)", |row| format!("{:.2}", row.max_normal_error_deg)),
    Column::new("samples/sweep", |row| format!("{:.1}", row.samples_per_sweep)),
    Column::new("ns/sweep", |row| format!("{:.0}", row.wall_ns_per_sweep)),
];

/// The Markdown summary: both tables and what they show.
pub fn summary(report: &Report) -> String {
    let (rows, reference_substeps) = (&report.silk, report.silk_reference_substeps);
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
    text.push_str(&table::markdown(&SILK_TABLE, rows));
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
    text.push_str(&table::markdown(&TERRAIN_TABLE, &report.terrain));
    let _ = writeln!(text, "\nWall times are medians on a shared machine: compare rows of one run, not runs.");
    text
}
