//! Silk's extreme cases and its error against a fine reference.
//!
//! Every case takes the chain and solver settings to test, so the tests run them on canonical
//! chains and `sprig check` on each scene's own threads.

use glam::DVec2;

use super::{CaseReport, NamedCase};
use crate::check::budget::expired;
use crate::sim::silk::{ChainSpec, LinkModel, SilkError, SilkFrame, SilkSystem, SolverSettings};

/// The reference is the same model with this many times more substeps (one iteration each).
pub const REFERENCE_REFINEMENT: u32 = 64;

/// Standard gravity, m/s^2 (y down).
pub const GRAVITY: DVec2 = DVec2::new(0.0, 9.81);

/// How far a run is from its reference, and what it cost.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ErrorAgainstReference {
    /// Time-averaged RMS node position error at the frame times, m.
    pub position_error: f64,
    /// Largest relative link violation `|len - L| / L` over all frames.
    pub max_strain: f64,
    /// Largest energy gain over the start, `max_t (E(t) - E0) / (M g L)`.
    pub max_energy_gain: f64,
    /// Final energy drift, `(E(T) - E0) / (M g L)`.
    pub final_energy_drift: f64,
    /// Constraint projections per simulated second (links x substeps x iterations / dt).
    pub projections_per_second: f64,
    /// True when every state of the run was finite.
    pub finite: bool,
}

/// Runs `chain` for `frames` frames of `settings` and of `reference`, comparing node positions at
/// every frame. The root anchor (slot 0, if used) stays where the chain starts.
pub fn error_against_reference(
    chain: &ChainSpec,
    settings: SolverSettings,
    reference: SolverSettings,
    frames: usize,
    wind: DVec2,
) -> Result<ErrorAgainstReference, SilkError> {
    let anchors = [chain.positions[0]];
    let mut system = SilkSystem::new(settings, std::slice::from_ref(chain), &anchors)?;
    let mut fine = SilkSystem::new(reference, std::slice::from_ref(chain), &anchors)?;
    let scale = energy_scale(chain);
    let start_energy = system.energy(0, GRAVITY);
    let frame = SilkFrame { gravity: GRAVITY, wind, anchors: &anchors };
    let (mut error_sum, mut max_strain, mut max_gain, mut finite) = (0.0, 0.0_f64, f64::NEG_INFINITY, true);
    for _ in 0..frames {
        if expired() {
            break;
        }
        system.step(&frame);
        let fine_steps = (reference.frame_dt / settings.frame_dt).round().max(1.0) as usize;
        for _ in 0..fine_steps {
            fine.step(&frame);
        }
        let (ours, theirs) = (system.positions(0), fine.positions(0));
        let squared: f64 = ours.iter().zip(&theirs).map(|(a, b)| a.distance_squared(*b)).sum();
        error_sum += (squared / ours.len() as f64).sqrt();
        max_strain = max_strain.max(system.max_strain(0));
        max_gain = max_gain.max((system.energy(0, GRAVITY) - start_energy) / scale);
        finite &= system.is_finite();
    }
    let links = (chain.node_count() - 1) as f64;
    Ok(ErrorAgainstReference {
        position_error: error_sum / frames.max(1) as f64,
        max_strain,
        max_energy_gain: max_gain,
        final_energy_drift: (system.energy(0, GRAVITY) - start_energy) / scale,
        projections_per_second: links * f64::from(settings.substeps) * f64::from(settings.iterations)
            / settings.frame_dt,
        finite,
    })
}

/// `M g L`: the energy scale the drift is measured in.
pub fn energy_scale(chain: &ChainSpec) -> f64 {
    chain.free_mass() * GRAVITY.length() * chain.rest_length().max(f64::MIN_POSITIVE)
}

/// The chain laid out straight from its root along `direction`, at rest length, at rest.
pub fn laid_out(chain: &ChainSpec, direction: DVec2) -> ChainSpec {
    let mut chain = chain.clone();
    let mut position = chain.positions[0];
    chain.masses[0] = chain.masses.get(1).copied().unwrap_or(1.0);
    chain.positions = std::iter::once(position)
        .chain(chain.rest_lengths.iter().map(|&rest| {
            position += direction * rest;
            position
        }))
        .collect();
    chain.root = Some(0);
    chain.tip = None;
    chain
}

/// The canonical test chain: `links` equal links over 1 m, 1 kg in all, root pinned at the origin.
pub fn canonical_chain(links: usize) -> ChainSpec {
    let links = links.max(1);
    let mut chain = ChainSpec::straight(DVec2::ZERO, DVec2::new(1.0, 0.0), links, 1.0 / links as f64, Some(0));
    chain.masses[0] = 0.0;
    chain
}

fn refined(settings: SolverSettings) -> SolverSettings {
    SolverSettings { substeps: settings.substeps * REFERENCE_REFINEMENT, iterations: 1, ..settings }
}

/// S1: released horizontally for 1 s; max stretch <= 10% and time-averaged position error <= 5%
/// of the chain length (5 cm on 1 m) against the same model with 64x finer steps.
pub fn horizontal_release(chain: &ChainSpec, settings: SolverSettings) -> CaseReport {
    let mut report = CaseReport::new("silk.horizontal_release", "max strain <= 0.10, position error <= 0.05 L");
    let chain = laid_out(chain, DVec2::X);
    let frames = (1.0 / settings.frame_dt).round() as usize;
    match error_against_reference(&chain, settings, refined(settings), frames, DVec2::ZERO) {
        Ok(error) => {
            report.require("max_strain", error.max_strain, error.max_strain <= 0.10);
            let limit = 0.05 * chain.rest_length();
            report.require("position_error_m", error.position_error, error.finite && error.position_error <= limit);
        }
        Err(error) => fail(&mut report, &error),
    }
    report
}

/// S2: a tip 1000 times heavier than the other nodes; max strain <= 15%.
pub fn heavy_tip(chain: &ChainSpec, settings: SolverSettings) -> CaseReport {
    let mut report = CaseReport::new("silk.mass_ratio_1000", "max strain <= 0.15 with a 1:1000 tip");
    let mut chain = laid_out(chain, DVec2::X);
    let light = chain.masses[1..chain.node_count() - 1].iter().copied().fold(f64::INFINITY, f64::min);
    let light = if light.is_finite() { light } else { chain.masses[chain.node_count() - 1] };
    let tip = chain.node_count() - 1;
    chain.masses[tip] = light * 1000.0;
    match run(&chain, settings, 60, DVec2::ZERO, |_, _| {}) {
        Ok(run) => {
            report.require("max_strain", run.max_strain, run.finite && run.max_strain <= 0.15);
        }
        Err(error) => fail(&mut report, &error),
    }
    report
}

/// S3: links of stiffness 1e9 N/m between 1 kg nodes. XPBD stays finite at 1, 4 and the given
/// substeps; the spring form is refused wherever it would explode.
pub fn very_stiff(chain: &ChainSpec, settings: SolverSettings) -> CaseReport {
    let mut report =
        CaseReport::new("silk.stiffness_1e9", "XPBD finite at any substep count; springs refused past omega h = 2");
    let mut chain = laid_out(chain, DVec2::X);
    chain.compliance = 1e-9;
    for mass in chain.masses.iter_mut().skip(1) {
        *mass = 1.0;
    }
    for substeps in [1, 4, settings.substeps] {
        let xpbd = SolverSettings { substeps, model: LinkModel::Xpbd, ..settings };
        let finite = run(&chain, xpbd, 60, DVec2::ZERO, |_, _| {}).is_ok_and(|run| run.finite);
        report.require(format!("xpbd_finite_s{substeps}"), f64::from(u8::from(finite)), finite);
        let spring = SolverSettings { substeps, model: LinkModel::Spring, ..settings };
        let refused = matches!(
            SilkSystem::new(spring, std::slice::from_ref(&chain), &[chain.positions[0]]),
            Err(SilkError::SpringBeyondStabilityLimit { .. })
        );
        report.require(format!("spring_refused_s{substeps}"), f64::from(u8::from(refused)), refused);
    }
    report
}

/// S4: hanging at rest for 2 s; total stretch <= 1%.
pub fn hanging_at_rest(chain: &ChainSpec, settings: SolverSettings, name: &str) -> CaseReport {
    let mut report = CaseReport::new(name, "total stretch <= 0.01 after 2 s hanging at rest");
    let chain = laid_out(chain, GRAVITY.normalize());
    let frames = (2.0 / settings.frame_dt).round() as usize;
    let mut last_stretch = f64::NAN;
    let mut last_speed = f64::NAN;
    match run(&chain, settings, frames, DVec2::ZERO, |system, _| {
        last_stretch = system.total_stretch(0);
        last_speed = system.max_free_speed(0);
    }) {
        Ok(run) => {
            // The 1e-9 absorbs rounding when the 1% node-distance clamp holds every link.
            report.require("total_stretch", last_stretch, run.finite && last_stretch.abs() <= 0.01 + 1e-9);
            report.metric("max_strain", run.max_strain);
            report.metric("final_max_node_speed", last_speed);
        }
        Err(error) => fail(&mut report, &error),
    }
    report
}

/// S5: wind of 50 g sideways on every node; finite, stretch within the clamp.
pub fn gale(chain: &ChainSpec, settings: SolverSettings) -> CaseReport {
    let mut report = CaseReport::new("silk.wind_50g", "finite, link stretch <= max_stretch - 1");
    let chain = laid_out(chain, GRAVITY.normalize());
    let mut max_stretch = 0.0_f64;
    match run(&chain, settings, 120, DVec2::new(50.0 * 9.81, 0.0), |system, _| {
        max_stretch = max_stretch.max(stretch_only(system));
    }) {
        Ok(run) => {
            let limit = if chain.max_stretch.is_finite() { chain.max_stretch - 1.0 + 1e-9 } else { f64::INFINITY };
            report.require("max_stretch", max_stretch, run.finite && max_stretch <= limit);
        }
        Err(error) => fail(&mut report, &error),
    }
    report
}

/// S6: `frames` frames without damping; the energy never rises above `E0 + 1e-3 M g L`.
pub fn energy_without_damping(chain: &ChainSpec, settings: SolverSettings, frames: usize) -> CaseReport {
    let mut report = CaseReport::new("silk.energy_1e5_frames", "E(t) <= E0 + 1e-3 M g L for every frame");
    let mut chain = laid_out(chain, DVec2::X);
    chain.radial_damping = 0.0;
    let scale = energy_scale(&chain);
    let start = match SilkSystem::new(settings, std::slice::from_ref(&chain), &[chain.positions[0]]) {
        Ok(system) => system.energy(0, GRAVITY),
        Err(error) => {
            fail(&mut report, &error);
            return report;
        }
    };
    let mut max_gain = f64::NEG_INFINITY;
    let mut last = 0.0;
    match run(&chain, settings, frames, DVec2::ZERO, |system, _| {
        let energy = system.energy(0, GRAVITY);
        max_gain = max_gain.max((energy - start) / scale);
        last = (energy - start) / scale;
    }) {
        Ok(run) => {
            report.require("max_energy_gain_mgl", max_gain, run.finite && max_gain <= 1e-3);
            report.metric("final_energy_drift_mgl", last);
        }
        Err(error) => fail(&mut report, &error),
    }
    report
}

/// S7: every node starts at the root; finite, and the chain is back to within 5% of its rest
/// length within 1 s.
pub fn all_nodes_coincident(chain: &ChainSpec, settings: SolverSettings) -> CaseReport {
    let mut report = CaseReport::new("silk.coincident_nodes", "finite; |total stretch| < 0.05 after 1 s");
    let mut chain = laid_out(chain, DVec2::X);
    let root = chain.positions[0];
    chain.positions.iter_mut().for_each(|position| *position = root);
    let frames = (1.0 / settings.frame_dt).round() as usize;
    let mut stretch = f64::NAN;
    match run(&chain, settings, frames, DVec2::ZERO, |system, _| stretch = system.total_stretch(0)) {
        Ok(run) => {
            report.require("total_stretch_after_1s", stretch, run.finite && stretch.abs() < 0.05);
        }
        Err(error) => fail(&mut report, &error),
    }
    report
}

/// S8: the anchor jumps 100 m in one frame; no free node ever exceeds `max_speed`, and the frame
/// after the jump no link is stretched beyond the clamp.
pub fn anchor_teleport(chain: &ChainSpec, settings: SolverSettings) -> CaseReport {
    let mut report =
        CaseReport::new("silk.anchor_teleport_100m", "node speed <= max_speed; stretch <= clamp after the jump");
    let chain = laid_out(chain, GRAVITY.normalize());
    let root = chain.positions[0];
    let mut system = match SilkSystem::new(settings, std::slice::from_ref(&chain), &[root]) {
        Ok(system) => system,
        Err(error) => {
            fail(&mut report, &error);
            return report;
        }
    };
    let mut max_speed = 0.0_f64;
    let mut stretch_after = 0.0;
    for frame in 0..240 {
        if expired() {
            break;
        }
        let anchor = if frame < 60 { root } else { root + DVec2::new(100.0, 0.0) };
        system.step(&SilkFrame { gravity: GRAVITY, wind: DVec2::ZERO, anchors: &[anchor] });
        max_speed = max_speed.max(system.max_free_speed(0));
        if frame == 60 {
            stretch_after = stretch_only(&system);
        }
    }
    report.require("max_node_speed", max_speed, system.is_finite() && max_speed <= chain.max_speed * (1.0 + 1e-9));
    let limit = if chain.max_stretch.is_finite() { chain.max_stretch - 1.0 + 1e-9 } else { f64::INFINITY };
    report.require("stretch_after_jump", stretch_after, stretch_after <= limit);
    report
}

/// S10: radial damping leaves a pendulum's period within 2% of the undamped one (and the
/// undamped one within 1% of the analytic small-angle period `2 pi sqrt(L / g)`), while it damps
/// the bounce of a compliant link.
pub fn radial_damping_keeps_the_period(settings: SolverSettings, damping: f64) -> CaseReport {
    let mut report = CaseReport::new(
        "silk.radial_damping",
        "pendulum period within 2% of the undamped one; bounce amplitude decays",
    );
    let length = 1.0;
    let angle: f64 = 0.05;
    let pendulum = |radial_damping: f64, compliance: f64, stretch: f64| {
        let tip = DVec2::new(angle.sin(), angle.cos()) * length * stretch;
        let mut chain = ChainSpec::straight(DVec2::ZERO, tip, 1, 1.0, Some(0));
        chain.rest_lengths = vec![length];
        chain.radial_damping = radial_damping;
        chain.compliance = compliance;
        chain.max_stretch = f64::INFINITY;
        chain.max_speed = f64::INFINITY;
        chain
    };
    let period = |chain: &ChainSpec| -> Option<f64> {
        let mut system = SilkSystem::new(settings, std::slice::from_ref(chain), &[DVec2::ZERO]).ok()?;
        let mut crossings = Vec::new();
        let mut last_x = system.positions(0)[1].x;
        for frame in 1..=(20.0 / settings.frame_dt) as usize {
            if expired() {
                break;
            }
            system.step(&SilkFrame { gravity: GRAVITY, wind: DVec2::ZERO, anchors: &[DVec2::ZERO] });
            let x = system.positions(0)[1].x;
            if last_x > 0.0 && x <= 0.0 {
                // Linear interpolation of the downward zero crossing inside the frame.
                let fraction = last_x / (last_x - x);
                crossings.push((frame as f64 - 1.0 + fraction) * settings.frame_dt);
            }
            last_x = x;
        }
        let (first, last) = (crossings.first()?, crossings.last()?);
        (crossings.len() >= 2).then(|| (last - first) / (crossings.len() - 1) as f64)
    };
    let analytic = 2.0 * std::f64::consts::PI * (length / GRAVITY.y).sqrt() * (1.0 + angle * angle / 16.0);
    let undamped = period(&pendulum(0.0, 0.0, 1.0)).unwrap_or(f64::NAN);
    let damped = period(&pendulum(damping, 0.0, 1.0)).unwrap_or(f64::NAN);
    report.require(
        "undamped_period_error",
        (undamped - analytic).abs() / analytic,
        (undamped - analytic).abs() <= 0.01 * analytic,
    );
    report.require(
        "damped_period_change",
        (damped - undamped).abs() / undamped,
        (damped - undamped).abs() <= 0.02 * undamped,
    );
    // Bounce: a soft link released 10% stretched; compare the radial amplitude over the last of
    // 2 s with and without damping.
    let bounce = |radial_damping: f64| -> f64 {
        let chain = pendulum(radial_damping, 1e-3, 1.1);
        let Ok(mut system) = SilkSystem::new(settings, std::slice::from_ref(&chain), &[DVec2::ZERO]) else {
            return f64::NAN;
        };
        let mut late_amplitude = 0.0_f64;
        for frame in 0..120 {
            system.step(&SilkFrame { gravity: GRAVITY, wind: DVec2::ZERO, anchors: &[DVec2::ZERO] });
            if frame >= 90 {
                late_amplitude = late_amplitude.max((system.positions(0)[1].length() - length).abs());
            }
        }
        late_amplitude
    };
    let (free_bounce, damped_bounce) = (bounce(0.0), bounce(damping));
    report.metric("bounce_amplitude_undamped_m", free_bounce);
    report.require("bounce_amplitude_damped_m", damped_bounce, damped_bounce < 0.5 * free_bounce);
    report
}

/// Every silk case on one chain and its settings, as `sprig check` runs them (each through the
/// check's time budget).
pub fn named_cases(chain: &ChainSpec, settings: SolverSettings) -> Vec<NamedCase<'_>> {
    let rest = chain.rest_length() / (chain.node_count() - 1) as f64;
    let longer = move |links: usize| {
        let mut long = chain.clone();
        long.rest_lengths = vec![rest; links];
        long.masses = vec![chain.masses[chain.node_count() - 1]; links + 1];
        long.positions = vec![chain.positions[0]; links + 1];
        long
    };
    vec![
        ("horizontal_release", Box::new(move || horizontal_release(chain, settings))),
        ("mass_ratio_1000", Box::new(move || heavy_tip(chain, settings))),
        ("stiffness_1e9", Box::new(move || very_stiff(chain, settings))),
        ("hanging_100_links", Box::new(move || hanging_at_rest(&longer(100), settings, "silk.hanging_100_links"))),
        ("hanging_1000_links", Box::new(move || hanging_at_rest(&longer(1000), settings, "silk.hanging_1000_links"))),
        ("wind_50g", Box::new(move || gale(chain, settings))),
        ("energy_1e5_frames", Box::new(move || energy_without_damping(chain, settings, 100_000))),
        ("coincident_nodes", Box::new(move || all_nodes_coincident(chain, settings))),
        ("anchor_teleport_100m", Box::new(move || anchor_teleport(chain, settings))),
        ("radial_damping", Box::new(move || radial_damping_keeps_the_period(settings, chain.radial_damping.max(10.0)))),
    ]
}

/// Every silk case on one chain, run at once.
pub fn all_cases(chain: &ChainSpec, settings: SolverSettings) -> Vec<CaseReport> {
    named_cases(chain, settings).into_iter().map(|(_, case)| case()).collect()
}

/// Largest relative stretch (not compression) of any link.
fn stretch_only(system: &SilkSystem) -> f64 {
    system.max_extension(0)
}

/// Outcome of a plain run.
struct Run {
    max_strain: f64,
    finite: bool,
}

/// Runs one chain with its root anchor fixed, calling `observe` after every frame.
fn run(
    chain: &ChainSpec,
    settings: SolverSettings,
    frames: usize,
    wind: DVec2,
    mut observe: impl FnMut(&SilkSystem, usize),
) -> Result<Run, SilkError> {
    let anchors = [chain.positions[0]];
    let mut system = SilkSystem::new(settings, std::slice::from_ref(chain), &anchors)?;
    let frame = SilkFrame { gravity: GRAVITY, wind, anchors: &anchors };
    let mut max_strain = 0.0_f64;
    let mut finite = true;
    for index in 0..frames {
        if expired() {
            break;
        }
        system.step(&frame);
        max_strain = max_strain.max(system.max_strain(0));
        finite &= system.is_finite();
        observe(&system, index);
    }
    Ok(Run { max_strain, finite })
}

fn fail(report: &mut CaseReport, error: &SilkError) {
    report.passed = false;
    report.criterion = format!("{} (could not run: {error})", report.criterion);
}
