//! `sprig check`: load each built scene, run the runtime's check on it, print one verdict line per
//! scene (with its table when it fails or with --verbose) or one JSON object per scene, and exit 1
//! when any check fails, 2 when a scene cannot load.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use serde::Serialize;
use sprig_runtime::check::{CheckSettings, SceneReport, check_scene};
use sprig_runtime::format::scene::scene_file;
use sprig_runtime::load::{self, LoadOptions};

use crate::cli::{CheckArgs, MessageFormat};
use crate::error::{EXIT_BAD_INPUT, EXIT_FAILED, as_input_error, input_error};

/// What one scene came to.
enum Outcome {
    /// With the wall seconds loading and checking took.
    Checked(Box<SceneReport>, f64),
    Unloadable {
        scene: String,
        path: PathBuf,
        error: String,
    },
}

/// The JSON line of a checked scene: the runtime's report as it is, plus the run time.
#[derive(Serialize)]
struct CheckedLine<'a> {
    #[serde(flatten)]
    report: &'a SceneReport,
    check_seconds: f64,
}

/// The JSON line of a scene that could not be loaded.
#[derive(Serialize)]
struct LoadFailure<'a> {
    scene: &'a str,
    path: String,
    passed: bool,
    error: &'a str,
}

pub fn run(args: &CheckArgs) -> Result<u8> {
    if !(args.seconds > 0.0 && args.seconds <= 1e5) {
        return Err(input_error(format!("--seconds {} must be more than 0 and at most 100000", args.seconds)));
    }
    if args.time_budget.is_nan() || args.time_budget <= 0.0 {
        return Err(input_error(format!("--time-budget {} must be more than 0 seconds (or inf)", args.time_budget)));
    }
    let scenes = scene_paths(args)?;
    let time_budget = Some(args.time_budget).filter(|budget| budget.is_finite());
    let settings = CheckSettings { seconds: args.seconds, time_budget, ..CheckSettings::default() };
    let progress =
        indicatif::ProgressBar::with_draw_target(Some(scenes.len() as u64), indicatif::ProgressDrawTarget::stderr());
    progress.set_style(
        indicatif::ProgressStyle::with_template("{spinner} [{pos}/{len}] {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_spinner()),
    );
    let mut outcomes = Vec::with_capacity(scenes.len());
    for (name, path) in &scenes {
        progress.set_message(format!("{name}: loading"));
        let root = root_for(path, &args.build_out);
        let start = Instant::now();
        let outcome = match load::load_scene(path, Some(&root), LoadOptions::ALL) {
            Err(error) => Outcome::Unloadable { scene: name.clone(), path: path.clone(), error: error.to_string() },
            Ok(loaded) => {
                let report =
                    check_scene(&loaded, &settings, &mut |phase| progress.set_message(format!("{name}: {phase}")));
                Outcome::Checked(Box::new(report), start.elapsed().as_secs_f64())
            }
        };
        progress.inc(1);
        progress.suspend(|| print_outcome(&outcome, args.message_format, args.verbose));
        outcomes.push(outcome);
    }
    progress.finish_and_clear();
    let unloadable = outcomes.iter().filter(|o| matches!(o, Outcome::Unloadable { .. })).count();
    let failed = outcomes.iter().filter(|o| matches!(o, Outcome::Checked(r, _) if !r.passed)).count();
    if args.message_format == MessageFormat::Human {
        let passed = outcomes.len() - unloadable - failed;
        let mut summary = format!("checked {} scene(s): {passed} passed, {failed} failed", outcomes.len());
        if unloadable > 0 {
            summary.push_str(&format!(", {unloadable} could not be loaded"));
        }
        println!("{summary}");
    }
    Ok(if unloadable > 0 {
        EXIT_BAD_INPUT
    } else if failed > 0 {
        EXIT_FAILED
    } else {
        0
    })
}

/// The scenes to check, as (name, path), in the order asked for (or by name).
fn scene_paths(args: &CheckArgs) -> Result<Vec<(String, PathBuf)>> {
    let mut scenes = Vec::new();
    for name in &args.scenes {
        let path = args.build_out.join(scene_file(name));
        if !path.is_file() {
            return Err(input_error(format!("scene {name:?}: {} does not exist (run `make assets`?)", path.display())));
        }
        scenes.push((name.clone(), path));
    }
    for file in &args.files {
        if !file.is_file() {
            return Err(input_error(format!("{}: no such scene file", file.display())));
        }
        let name = file
            .file_name()
            .map(|n| n.to_string_lossy().trim_end_matches(".scene.json").to_string())
            .unwrap_or_default();
        scenes.push((name, file.clone()));
    }
    if args.scenes.is_empty() && args.files.is_empty() {
        let folder = args.build_out.join("scenes");
        let entries = std::fs::read_dir(&folder)
            .with_context(|| format!("{}: cannot list the built scenes (run `make assets`?)", folder.display()))
            .map_err(as_input_error)?;
        let mut found: Vec<(String, PathBuf)> = entries
            .filter_map(|entry| entry.ok().map(|e| e.path()))
            .filter_map(|path| {
                let name = path.file_name()?.to_str()?.strip_suffix(".scene.json")?.to_string();
                Some((name, path))
            })
            .collect();
        found.sort();
        if found.is_empty() {
            return Err(input_error(format!("{}: no *.scene.json to check", folder.display())));
        }
        scenes = found;
    }
    Ok(scenes)
}

/// A scene inside the build folder may reference anything in it; one elsewhere only what lies
/// beside or below it.
fn root_for(scene: &Path, build_out: &Path) -> PathBuf {
    let absolute = |p: &Path| std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
    let (scene_abs, root_abs) = (absolute(scene), absolute(build_out));
    if scene_abs.starts_with(&root_abs) {
        root_abs
    } else {
        scene_abs.parent().map(Path::to_path_buf).unwrap_or(root_abs)
    }
}

fn print_outcome(outcome: &Outcome, format: MessageFormat, verbose: bool) {
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    let written = match (outcome, format) {
        (Outcome::Checked(report, check_seconds), MessageFormat::Json) => {
            let line = CheckedLine { report, check_seconds: *check_seconds };
            serde_json::to_string(&line).map_err(std::io::Error::other).and_then(|line| writeln!(out, "{line}"))
        }
        (Outcome::Unloadable { scene, path, error }, MessageFormat::Json) => {
            let failure = LoadFailure { scene, path: path.display().to_string(), passed: false, error };
            serde_json::to_string(&failure).map_err(std::io::Error::other).and_then(|line| writeln!(out, "{line}"))
        }
        (Outcome::Checked(report, check_seconds), MessageFormat::Human) => {
            write_verdict(&mut out, report, *check_seconds)
                .and_then(|()| if verbose || !report.passed { write_table(&mut out, report) } else { Ok(()) })
        }
        (Outcome::Unloadable { scene, error, .. }, MessageFormat::Human) => {
            writeln!(out, "{scene}  CANNOT LOAD\n  {error}\n")
        }
    };
    // A closed stdout (a pipe into `head`) is not worth a panic.
    drop(written);
}

/// One line per scene, so that a run over many scenes ends readable: the verdict first, then how
/// long it took and how close the scene came to failing.
fn write_verdict(out: &mut impl Write, report: &SceneReport, check_seconds: f64) -> std::io::Result<()> {
    let verdict = if report.passed { "pass" } else { "FAIL" };
    write!(out, "{verdict}  {}  {check_seconds:.2} s", report.scene)?;
    let failed = report.metrics.iter().filter(|metric| !metric.passed).count();
    if failed > 0 {
        write!(out, "  {failed} of {} metric(s) failed", report.metrics.len())?;
    }
    // A cut case is the loudest failure: name the first and why, whatever the margins say.
    let mut cuts = report.timings.iter().filter_map(|timing| Some((&timing.name, timing.cut.as_ref()?)));
    if let Some((name, why)) = cuts.next() {
        let more = cuts.count();
        let more = if more > 0 { format!(" (and {more} more case(s) cut)") } else { String::new() };
        return writeln!(out, "  CUT {name}: {why}{more}");
    }
    if let Some(metric) = report.tightest_metric() {
        let unit = if metric.unit.is_empty() { String::new() } else { format!(" {}", metric.unit) };
        let limit = metric.limit.map_or(String::new(), number);
        write!(out, "  least margin: {} = {}{unit} (limit {limit})", metric.name, number(metric.value))?;
    }
    writeln!(out)
}

fn write_table(out: &mut impl Write, report: &SceneReport) -> std::io::Result<()> {
    writeln!(
        out,
        "  {:.1} s simulated, {} steps, {} plant(s), {} segment(s), state {}",
        report.seconds, report.steps, report.plants, report.segments, report.state_hash
    )?;
    writeln!(out, "  {:<52} {:>12} {:>12}", "metric", "value", "limit")?;
    for metric in &report.metrics {
        let limit = metric.limit.map_or(String::new(), |limit| format!("<= {}", number(limit)));
        let verdict = if metric.limit.is_none() {
            ""
        } else if metric.passed {
            "ok"
        } else {
            "FAILED"
        };
        writeln!(
            out,
            "  {:<52} {:>12} {:>12} {:<6} {}",
            metric.name,
            number(metric.value),
            limit,
            verdict,
            metric.unit
        )?;
    }
    if let Some(terrain) = &report.terrain {
        writeln!(
            out,
            "  terrain {}x{}, spread {}, A8 step {:.4} texel",
            terrain.width, terrain.height, terrain.spread, terrain.a8_step
        )?;
        for (label, stats) in
            [("A8 vs float", &terrain.a8_against_float), ("float vs float", &terrain.float_against_float)]
        {
            if let Some(stats) = stats {
                writeln!(
                    out,
                    "    {label:<15} one projection: residual max {:.4} p99 {:.4} texel, normal max {:.2} p99 {:.2} deg ({} probes)",
                    stats.residual_max, stats.residual_p99, stats.normal_max_deg, stats.normal_p99_deg, stats.probes
                )?;
            }
        }
        let smooth = &terrain.smooth;
        writeln!(
            out,
            "    smooth disc     float: residual {:.4} texel, normal {:.3} deg; A8: residual {:.4} texel, normal {:.2} deg",
            smooth.float.residual_max, smooth.float.normal_max_deg, smooth.a8.residual_max, smooth.a8.normal_max_deg
        )?;
        writeln!(out, "    resolution against accuracy (surface and normal against the full-resolution field):")?;
        writeln!(
            out,
            "      {:>6} {:>10} {:>9} {:>12} {:>9} {:>11} {:>9}",
            "factor", "size", "A8 bytes", "surface max", "p99", "normal max", "p99"
        )?;
        for row in &terrain.resolution {
            writeln!(
                out,
                "      {:>6} {:>10} {:>9} {:>12.4} {:>9.4} {:>11.2} {:>9.2}{}",
                row.factor,
                format!("{}x{}", row.width, row.height),
                row.bytes,
                row.surface_max,
                row.surface_p99,
                row.normal_max_deg,
                row.normal_p99_deg,
                if row.from_mip { "  (mip)" } else { "" }
            )?;
        }
    }
    writeln!(out)
}

/// Short, readable numbers: integers as integers, the rest with 4 significant digits.
fn number(value: f64) -> String {
    if value == value.trunc() && value.abs() < 1e9 {
        format!("{value}")
    } else if value.abs() >= 1e-3 && value.abs() < 1e5 {
        format!("{value:.4}")
    } else {
        format!("{value:.3e}")
    }
}
