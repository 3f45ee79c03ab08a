//! The plant extreme cases (P1-P6) and the bad-parameter gate (G3), run on a scene's own plants.
//! Each returns metrics with their limits.

use std::path::Path;
use std::sync::Arc;

use glam::Vec2;

use crate::check::budget::expired;
use crate::check::metric::Metric;
use crate::format::plant::SegmentList;
use crate::load::{LoadError, validate_segment_list};
use crate::sim::plant::{NO_PARENT, Plant, PlantModel, SegmentModel, rest_inertia};
use crate::sim::terrain::Terrain;
use crate::sim::{Environment, WindField, growth};

/// Gravity for cases on a scene without any: 9.81 world units / s^2, downwards.
fn case_gravity(gravity: Vec2) -> Vec2 {
    if gravity.length() > 0.0 { gravity } else { Vec2::new(0.0, 9.81) }
}

/// The plant at the origin, fully grown, nothing else changed.
fn grown(model: &PlantModel) -> PlantModel {
    let mut model = model.clone();
    model.root = Vec2::ZERO;
    for segment in &mut model.segments {
        segment.growth_start = f64::NEG_INFINITY;
    }
    model
}

/// Runs `plant` for `seconds` at `rate` Hz, calling `each` after every step.
fn run(plant: &mut Plant, environment: &Environment, rate: f64, seconds: f64, mut each: impl FnMut(&Plant)) {
    let h = 1.0 / rate;
    let steps = (seconds * rate).round() as u64;
    for n in 0..steps {
        if expired() {
            break;
        }
        plant.step(h as f32, n as f64 * h, environment, None);
        each(plant);
    }
}

/// Damping at ratio `zeta` against each joint's rest inertia at full length.
fn damp(model: &mut PlantModel, zeta: f32) {
    let lengths: Vec<f64> = model.segments.iter().map(|s| f64::from(s.length)).collect();
    let inertia = rest_inertia(model, &model.rest_directions(), &lengths);
    for (segment, inertia) in model.segments.iter_mut().zip(inertia) {
        segment.damping = 2.0 * zeta * (segment.stiffness * inertia).sqrt();
    }
}

/// The largest gravity torque about the root the plant can feel: |g| times the sum of each
/// segment's mass times the distance of its centre from the root in the rest pose, at full length.
/// The stiffness sweep counts its stiffness in this unit.
pub fn weight_torque(model: &PlantModel, gravity: Vec2) -> f32 {
    let directions = model.rest_directions();
    let mut base = vec![Vec2::ZERO; model.segments.len()];
    let mut moment = 0.0f64;
    for (i, segment) in model.segments.iter().enumerate() {
        base[i] = match segment.parent {
            NO_PARENT => segment.anchor,
            p => base[p as usize] + directions[p as usize] * (segment.attach * model.segments[p as usize].length),
        };
        let centre = base[i] + directions[i] * (0.5 * segment.length);
        moment += f64::from(segment.mass) * f64::from(centre.length());
    }
    (moment * f64::from(case_gravity(gravity).length())) as f32
}

/// Largest relative error of the joint distances against the current lengths: every segment's
/// base must sit at `attach * length` along its parent.
pub fn length_error(plant: &Plant) -> f64 {
    let state = plant.state();
    let mut worst = 0f64;
    for (i, segment) in plant.model.segments.iter().enumerate() {
        if segment.parent == NO_PARENT {
            continue;
        }
        let p = segment.parent as usize;
        let expected = f64::from(segment.attach) * state.length[p];
        let actual = f64::from((state.base[i] - state.base[p]).length());
        let scale = f64::from(plant.model.segments[p].length).max(1e-6);
        worst = worst.max((actual - expected).abs() / scale);
    }
    worst
}

/// Largest deflection of any joint from its rest angle.
fn max_deflection(plant: &Plant) -> f32 {
    plant.state().angle.iter().zip(&plant.model.segments).fold(0f32, |m, (a, s)| m.max((a - s.rest_angle).abs()))
}

/// Largest change from `previous` to `now`, entry by entry; `previous` becomes `now`.
fn largest_jump(previous: &mut [f32], now: &[f32]) -> f32 {
    let mut jump = 0f32;
    for (before, now) in previous.iter_mut().zip(now) {
        jump = jump.max((now - *before).abs());
        *before = *now;
    }
    jump
}

/// P1: root stiffness 1 to 1e4 with root:tip 1000:1 (geometric in depth), gravity and gusty wind,
/// 10 s at 60 and at 30 Hz: every value finite, no joint turning half a turn in one step, no
/// deflection beyond two turns. Also reports the largest sqrt(k/I) h, what an explicit step would
/// have had to stay below 2.
///
/// The stiffness is counted in units of the plant's [`weight_torque`]: the sweep's numbers are
/// the ones chosen for a reference chain (1 m, 0.1 kg, 9.81 m/s^2: a weight torque of 0.49 N m, so
/// 1 to 1e4 spans a chain folding under its own weight to one far beyond the explicit limit), and
/// in absolute units its verdict would depend on the unit of mass. A traced plant in texels
/// weighs 1e8 in those units: absolute stiffnesses of 1 to 1e4 left every run the same limp
/// chain falling over, with nothing stiff in it (largest sqrt(k/I) h 0.007).
pub fn stiffness_sweep(model: &PlantModel, gravity: Vec2, seconds: f64) -> Vec<Metric> {
    let unit = weight_torque(model, gravity);
    let gravity = case_gravity(gravity);
    let g = gravity.length();
    let environment = Environment {
        gravity,
        wind: Some(WindField { velocity: Vec2::new(0.5 * g, 0.0), gust: 0.8, gust_period: 2.0, drag: 1.0 }),
    };
    let depths = model.depths();
    let deepest = depths.iter().copied().max().unwrap_or(1).max(2) - 1;
    let (mut failures, mut worst_step_turn, mut worst_deflection, mut worst_explicit) = (0u32, 0f32, 0f32, 0f32);
    for root_stiffness in [1.0f32, 10.0, 100.0, 1e3, 1e4] {
        let mut swept = grown(model);
        for (segment, depth) in swept.segments.iter_mut().zip(&depths) {
            segment.stiffness = unit * root_stiffness * 1e-3f32.powf((depth - 1) as f32 / deepest as f32);
        }
        damp(&mut swept, 0.1);
        for rate in [60.0, 30.0] {
            worst_explicit = worst_explicit.max(swept.max_explicit_stability(1.0 / rate as f32));
            let mut plant = Plant::new(Arc::new(swept.clone()), 0.0);
            let mut failed = false;
            run(&mut plant, &environment, rate, seconds, |plant| {
                let h = (1.0 / rate) as f32;
                let turn = plant.state().omega.iter().fold(0f32, |m, w| m.max(w.abs() * h));
                let deflection = max_deflection(plant);
                worst_step_turn = worst_step_turn.max(turn);
                worst_deflection = worst_deflection.max(deflection);
                let bounded = turn < std::f32::consts::PI && deflection < 4.0 * std::f32::consts::PI;
                failed |= !plant.is_finite() || !bounded;
            });
            failures += u32::from(failed);
        }
    }
    vec![
        Metric::at_most("stiffness_sweep.failures", f64::from(failures), 0.0, "runs"),
        Metric::at_most("stiffness_sweep.max_turn_per_step", f64::from(worst_step_turn), std::f64::consts::PI, "rad"),
        Metric::info("stiffness_sweep.max_deflection", f64::from(worst_deflection), "rad"),
        Metric::info("stiffness_sweep.max_explicit_omega_h", f64::from(worst_explicit), ""),
        Metric::info("stiffness_sweep.stiffness_unit", f64::from(unit), "torque"),
    ]
}

/// The factors the preset sweep multiplies a plant's own stiffness and its mass by.
pub const PRESET_SCALES: [f32; 5] = [1e-6, 1e-3, 1.0, 1e3, 1e6];

/// P1 on the plant's own parameters: its stiffness times each of [`PRESET_SCALES`] (damping as
/// the preset has it, as a user scaling one preset key gets), with its masses at 1e-6, 1 and 1e6,
/// under gravity with the gusty wind of the sweep and with the 50 g gale of P4: every run finite,
/// no joint turning more than `pi / 2` in one step, no deflection beyond two turns, and no segment's
/// absolute angle jumping by more than `pi / 2` in one step (P4's gate).
///
/// Beside the failures it reports why runs failed (a step gate, or winding past two turns) and how
/// many failed at the preset's own mass: a plant made a million times heavier without its
/// stiffness or damping is a near-free chain whose converged motion winds its joints round many
/// times under hundreds of g (docs/perf/runtime-speed.md, 2026-12-20), and the report should say
/// so rather than leave one count.
pub fn preset_sweep(model: &PlantModel, gravity: Vec2, seconds: f64) -> Vec<Metric> {
    let gravity = case_gravity(gravity);
    let g = gravity.length();
    let winds = [
        WindField { velocity: Vec2::new(0.5 * g, 0.0), gust: 0.8, gust_period: 2.0, drag: 1.0 },
        WindField { velocity: Vec2::new(50.0 * g, 0.0), gust: 0.5, gust_period: 1.3, drag: 1.0 },
    ];
    let (mut failures, mut runs) = (0u32, 0u32);
    // Runs failing a step gate (non-finite, turn or jump), runs wound past two turns, and failed runs
    // at the preset's own mass.
    let (mut step_failures, mut wound, mut failures_at_preset_mass) = (0u32, 0u32, 0u32);
    let (mut worst_turn, mut worst_jump, mut worst_deflection) = (0f32, 0f32, 0f32);
    for stiffness_scale in PRESET_SCALES {
        for mass_scale in [1e-6f32, 1.0, 1e6] {
            let mut scaled = grown(model);
            for segment in &mut scaled.segments {
                segment.stiffness *= stiffness_scale;
                segment.mass *= mass_scale;
            }
            let scaled = Arc::new(scaled);
            for wind in &winds {
                let environment = Environment { gravity, wind: Some(wind.clone()) };
                let mut plant = Plant::new(scaled.clone(), 0.0);
                let mut previous = plant.state().absolute.clone();
                let (mut step_failed, mut wound_round) = (false, false);
                run(&mut plant, &environment, 60.0, seconds, |plant| {
                    let turn = plant.state().omega.iter().fold(0f32, |m, w| m.max(w.abs() / 60.0));
                    let jump = largest_jump(&mut previous, &plant.state().absolute);
                    let deflection = max_deflection(plant);
                    worst_turn = worst_turn.max(turn);
                    worst_jump = worst_jump.max(jump);
                    worst_deflection = worst_deflection.max(deflection);
                    let step_bounded = turn <= std::f32::consts::FRAC_PI_2 && jump <= std::f32::consts::FRAC_PI_2;
                    step_failed |= !plant.is_finite() || !step_bounded;
                    // A NaN deflection fails the step gate's `is_finite`.
                    wound_round |= deflection >= 4.0 * std::f32::consts::PI;
                });
                let failed = step_failed || wound_round;
                failures += u32::from(failed);
                step_failures += u32::from(step_failed);
                wound += u32::from(wound_round);
                failures_at_preset_mass += u32::from(failed && mass_scale == 1.0);
                runs += 1;
            }
        }
    }
    vec![
        Metric::at_most("preset_sweep.failures", f64::from(failures), 0.0, "runs"),
        Metric::info("preset_sweep.runs", f64::from(runs), "runs"),
        Metric::info("preset_sweep.step_failures", f64::from(step_failures), "runs"),
        Metric::info("preset_sweep.wound_past_two_turns", f64::from(wound), "runs"),
        Metric::info("preset_sweep.failures_at_preset_mass", f64::from(failures_at_preset_mass), "runs"),
        Metric::at_most("preset_sweep.max_turn_per_step", f64::from(worst_turn), std::f64::consts::FRAC_PI_2, "rad"),
        Metric::at_most("preset_sweep.max_angle_jump", f64::from(worst_jump), std::f64::consts::FRAC_PI_2, "rad/step"),
        Metric::info("preset_sweep.max_deflection", f64::from(worst_deflection), "rad"),
    ]
}

/// P7 in a gale: the plant where the scene plants it, fully grown, on the scene's terrain, under
/// `factor` times the scene's wind (or half a g when it has none), gusting, for `seconds` at
/// 60 Hz: no segment end more than one texel inside the terrain at any step, unless its base
/// is itself buried (then no turn can free it; those are counted apart).
pub fn ground_gale(
    model: &PlantModel,
    terrain: &Terrain,
    gravity: Vec2,
    wind: Option<&WindField>,
    factor: f32,
    seconds: f64,
) -> Vec<Metric> {
    let gravity = case_gravity(gravity);
    let base_wind = wind.map_or(Vec2::new(0.5 * gravity.length(), 0.0), |wind| wind.velocity);
    let environment = Environment {
        gravity,
        wind: Some(WindField {
            velocity: base_wind * factor,
            gust: wind.map_or(0.5, |wind| wind.gust.max(0.3)),
            gust_period: wind.map_or(1.3, |wind| wind.gust_period),
            drag: wind.map_or(1.0, |wind| wind.drag),
        }),
    };
    let mut grown = grown(model);
    grown.root = model.root;
    let mut plant = Plant::new(Arc::new(grown), 0.0);
    let h = 1.0 / 60.0;
    let (mut deepest, mut buried, mut finite) = (f32::NEG_INFINITY, 0u64, true);
    for n in 0..(seconds * 60.0).round() as u64 {
        if expired() {
            break;
        }
        plant.step(h as f32, n as f64 * h, &environment, Some(terrain));
        finite &= plant.is_finite();
        for i in 0..plant.model.segments.len() {
            if plant.state().length[i] <= 0.0 {
                continue;
            }
            let depth = terrain.depth(plant.world_end(i)) / terrain.texel_size;
            let base_depth = terrain.depth(plant.world_base(i)) / terrain.texel_size;
            if base_depth > 0.0 && depth > 1.0 {
                buried += 1;
            } else {
                deepest = deepest.max(depth);
            }
        }
    }
    let name = |what: &str| format!("ground_gale_{factor}x.{what}");
    vec![
        Metric::at_most(&name("non_finite"), f64::from(u8::from(!finite)), 0.0, ""),
        Metric::at_most(&name("max_joint_depth"), f64::from(deepest.max(0.0)), 1.0, "texel"),
        Metric::info(&name("buried_base_joint_steps"), buried as f64, "joint-steps"),
    ]
}

/// P2: the plant's root segment alone under gravity settles where k (theta* - theta0) balances
/// the gravity torque (l / 2) u(theta*) x m g; theta* by Newton's method from the settled angle.
pub fn static_equilibrium(model: &PlantModel, gravity: Vec2) -> Vec<Metric> {
    let gravity = case_gravity(gravity);
    let source = model.segments.iter().find(|s| s.length > 0.0).unwrap_or(&model.segments[0]);
    let mut one = PlantModel::chain("one", Vec2::ZERO, source.rest_angle, &Default::default());
    one.segments.truncate(1);
    one.branches[0].segment_count = 1;
    let segment = &mut one.segments[0];
    *segment = SegmentModel {
        parent: NO_PARENT,
        rest_angle: source.rest_angle,
        growth_start: f64::NEG_INFINITY,
        ..source.clone()
    };
    // Stiff enough to have one equilibrium near the rest angle, soft enough to move visibly.
    let gravity_torque = 0.5 * segment.length * segment.mass * gravity.length();
    segment.stiffness = segment.stiffness.max(2.0 * gravity_torque);
    damp(&mut one, 1.0);
    let (k, rest) = (f64::from(one.segments[0].stiffness), f64::from(source.rest_angle));
    let (half, m, g) = (0.5 * f64::from(one.segments[0].length), f64::from(one.segments[0].mass), gravity.as_dvec2());
    let mut plant = Plant::new(Arc::new(one), 0.0);
    let environment = Environment::still(gravity);
    let mut settled = f64::from(plant.state().angle[0]);
    for _ in 0..200 {
        run(&mut plant, &environment, 60.0, 1.0, |_| {});
        let now = f64::from(plant.state().angle[0]);
        let done = (now - settled).abs() < 1e-9 && plant.state().omega[0].abs() < 1e-9;
        settled = now;
        if done {
            break;
        }
    }
    // Newton on f(theta) = k (theta - rest) - (l/2) m (cos theta g_y - sin theta g_x).
    let mut expected = settled;
    for _ in 0..50 {
        let (sin, cos) = expected.sin_cos();
        let residual = k * (expected - rest) - half * m * (cos * g.y - sin * g.x);
        let slope = k + half * m * (sin * g.y + cos * g.x);
        expected -= residual / slope;
    }
    vec![Metric::at_most("static_equilibrium.error", (settled - expected).abs(), 1e-4, "rad")]
}

/// P3: the plant's longest branch, straightened and loaded uniformly (small load), with the
/// joint stiffness of an Euler-Bernoulli beam, k = EI / (the length the joint stands for: half of
/// each adjacent segment, the root only the half beyond it). Tip deflection against
/// w L^4 / (8 EI) at the branch's own segment count and twice and four times finer; within 5% and
/// shrinking. The naive k = EI / l_i is reported beside it: it converges only as (1 + 1/n)^2.
pub fn cantilever(model: &PlantModel) -> Vec<Metric> {
    let branch = model.branches.iter().max_by_key(|b| b.segment_count).unwrap_or(&model.branches[0]);
    let first = branch.first_segment as usize;
    let lengths: Vec<f32> = model.segments[first..first + branch.segment_count as usize]
        .iter()
        .map(|s| s.length)
        .filter(|&l| l > 0.0)
        .collect();
    if lengths.is_empty() {
        return vec![];
    }
    let mut metrics = Vec::new();
    let mut previous = f64::INFINITY;
    let mut converging = true;
    for refine in [1usize, 2, 4] {
        let refined: Vec<f32> = lengths.iter().flat_map(|&l| std::iter::repeat_n(l / refine as f32, refine)).collect();
        let error = cantilever_error(&refined, true);
        converging &= error <= previous + 1e-4;
        previous = error;
        metrics.push(Metric::at_most(&format!("cantilever.error_{}_segments", refined.len()), error, 0.05, ""));
        if refine == 1 {
            metrics.push(Metric::info("cantilever.naive_error", cantilever_error(&refined, false), ""));
        }
    }
    metrics.push(Metric::at_most("cantilever.not_converging", f64::from(u8::from(!converging)), 0.0, ""));
    metrics
}

/// Relative tip-deflection error of a horizontal chain of `lengths` under a uniform load.
pub fn cantilever_error(lengths: &[f32], joint_share: bool) -> f64 {
    let total: f32 = lengths.iter().sum();
    let n = lengths.len();
    // Unit density and a stiffness putting the root's frequency near 10 rad/s, so it settles in
    // seconds; a load deflecting the tip by 1/1000 of the length keeps it linear.
    let ei = 100.0 * total.powi(4) / (6.0 * n as f32);
    let load = 8e-3 * ei / total.powi(3);
    let mut segments = Vec::with_capacity(n);
    for (i, &length) in lengths.iter().enumerate() {
        let share = if !joint_share {
            length
        } else if i == 0 {
            0.5 * length
        } else {
            0.5 * (lengths[i - 1] + length)
        };
        segments.push(SegmentModel {
            parent: if i == 0 { NO_PARENT } else { i as u32 - 1 },
            attach: 1.0,
            anchor: Vec2::ZERO,
            rest_angle: 0.0,
            length,
            mass: length,
            stiffness: ei / share,
            damping: 0.0,
            growth_start: f64::NEG_INFINITY,
            growth_tau: 1.0,
            thickness: [0.0, 0.0],
            u: [0.0, 1.0],
        });
    }
    let mut model = PlantModel::chain("beam", Vec2::ZERO, 0.0, &Default::default());
    model.segments = segments;
    model.branches[0].segment_count = n as u32;
    damp(&mut model, 1.0);
    let mut plant = Plant::new(Arc::new(model), 0.0);
    let environment = Environment::still(Vec2::new(0.0, load));
    let tip = |plant: &Plant| f64::from(plant.end(n - 1).y);
    let mut last = tip(&plant);
    for _ in 0..120 {
        run(&mut plant, &environment, 60.0, 0.5, |_| {});
        let now = tip(&plant);
        if (now - last).abs() < 1e-7 * f64::from(total) {
            break;
        }
        last = now;
    }
    let expected = f64::from(load) * f64::from(total).powi(4) / (8.0 * f64::from(ei));
    (tip(&plant) - expected).abs() / expected
}

/// P4: wind at 50 g, gusting, 10 s at 60 Hz: finite, lengths exact, and no angle jumps (angles
/// are unwrapped, so a segment swinging past +-pi turns smoothly).
pub fn strong_wind(model: &PlantModel, gravity: Vec2, seconds: f64) -> Vec<Metric> {
    let gravity = case_gravity(gravity);
    let environment = Environment {
        gravity,
        wind: Some(WindField {
            velocity: Vec2::new(50.0 * gravity.length(), 0.0),
            gust: 0.5,
            gust_period: 1.3,
            drag: 1.0,
        }),
    };
    let mut plant = Plant::new(Arc::new(grown(model)), 0.0);
    let (mut finite, mut length_error, mut jump) = (true, 0f64, 0f32);
    let mut previous = plant.state().absolute.clone();
    run(&mut plant, &environment, 60.0, seconds, |plant| {
        finite &= plant.is_finite();
        length_error = length_error.max(self::length_error(plant));
        jump = jump.max(largest_jump(&mut previous, &plant.state().absolute));
    });
    vec![
        Metric::at_most("wind_50g.non_finite", f64::from(u8::from(!finite)), 0.0, ""),
        Metric::at_most("wind_50g.length_error", length_error, 1e-4, "relative"),
        Metric::at_most("wind_50g.max_angle_jump", f64::from(jump), std::f64::consts::FRAC_PI_2, "rad/step"),
    ]
}

/// P5: growth from length 0, the plant's own start times and time constants, at 1/30 and 1/240
/// s: no NaN, the same curve within 1e-6 L at every common time, monotone, never past L.
pub fn growth_from_zero(model: &PlantModel, gravity: Vec2) -> Vec<Metric> {
    let mut model = model.clone();
    model.root = Vec2::ZERO;
    let start = model.segments.iter().map(|s| s.growth_start).fold(f64::INFINITY, f64::min);
    for segment in &mut model.segments {
        segment.growth_start -= start;
    }
    let end = model.growth_complete_at() + 0.1;
    let environment = Environment::still(case_gravity(gravity));
    let model = Arc::new(model);
    let mut coarse = Plant::new(model.clone(), 0.0);
    let mut fine = Plant::new(model.clone(), 0.0);
    let (mut disagreement, mut overshoot, mut decreases, mut finite) = (0f64, 0f64, 0u32, true);
    let frames = (end * 30.0).ceil() as u64;
    for frame in 0..frames {
        let t = frame as f64 / 30.0;
        let before = coarse.state().length.clone();
        coarse.step(1.0 / 30.0, t, &environment, None);
        for sub in 0..8 {
            fine.step(1.0 / 240.0, t + f64::from(sub) / 240.0, &environment, None);
        }
        finite &= coarse.is_finite() && fine.is_finite();
        for (i, segment) in model.segments.iter().enumerate() {
            let full = f64::from(segment.length).max(f64::MIN_POSITIVE);
            disagreement = disagreement.max((coarse.state().length[i] - fine.state().length[i]).abs() / full);
            overshoot = overshoot.max((coarse.state().length[i] - f64::from(segment.length)) / full);
            decreases += u32::from(coarse.state().length[i] < before[i]);
        }
    }
    let incomplete =
        coarse.state().length.iter().zip(&model.segments).filter(|(l, s)| **l != f64::from(s.length)).count();
    vec![
        Metric::at_most("growth_from_zero.non_finite", f64::from(u8::from(!finite)), 0.0, ""),
        Metric::at_most("growth_from_zero.dt_disagreement", disagreement, 1e-6, "L"),
        Metric::at_most("growth_from_zero.overshoot", overshoot.max(0.0), 0.0, "L"),
        Metric::at_most("growth_from_zero.decreases", f64::from(decreases), 0.0, "steps"),
        Metric::at_most("growth_from_zero.incomplete", incomplete as f64, 0.0, "segments"),
    ]
}

/// P6: depth maps all black (everything starts last), all white (everything at once) and with
/// ties: valid (finite), ordered by start time then index, and the same state hash twice.
pub fn depth_maps(model: &PlantModel, gravity: Vec2) -> Vec<Metric> {
    let environment = Environment::still(case_gravity(gravity));
    let duration = 1.0f32;
    // All black (everything starts last), all white (everything at once), and ties.
    let maps: [fn(usize) -> f32; 3] = [|_| 0.0, |_| 1.0, |i| if i % 3 == 0 { 1.0 } else { 0.5 }];
    let mut failures = 0u32;
    for brightness in maps {
        let mut mapped = model.clone();
        mapped.root = Vec2::ZERO;
        let starts: Vec<f32> =
            (0..mapped.segments.len()).map(|i| growth::start_from_depth(brightness(i), duration)).collect();
        for (segment, &start) in mapped.segments.iter_mut().zip(&starts) {
            segment.growth_start = f64::from(start);
        }
        let order = growth::growth_order(&starts);
        let ordered = order.windows(2).all(|w| {
            let (a, b) = (w[0] as usize, w[1] as usize);
            starts[a] < starts[b] || (starts[a] == starts[b] && a < b)
        });
        let mapped = Arc::new(mapped);
        let hash = || {
            let mut plant = Plant::new(mapped.clone(), 0.0);
            let mut finite = true;
            run(&mut plant, &environment, 60.0, f64::from(duration) + 1.0, |p| finite &= p.is_finite());
            let mut hasher = crate::sim::StateHasher::default();
            plant.hash_state(&mut hasher);
            (finite, hasher.finish())
        };
        let (first, second) = (hash(), hash());
        failures += u32::from(!(ordered && first.0 && first == second));
    }
    vec![Metric::at_most("depth_maps.failures", f64::from(failures), 0.0, "maps")]
}

/// G3: each bad parameter injected into the plant's own segment list must be refused by the
/// loader's validation, never simulated.
pub fn bad_parameters(list: &SegmentList, path: &Path) -> Vec<Metric> {
    type Edit = fn(&mut crate::format::plant::Segment);
    let edits: [Edit; 9] = [
        |s| s.mass = f32::NAN,
        |s| s.mass = -1.0,
        |s| s.mass = 0.0,
        |s| s.stiffness = -1.0,
        |s| s.stiffness = f32::NAN,
        |s| s.length = -1.0,
        |s| s.growth_tau = 0.0,
        |s| s.growth_tau = -1.0,
        |s| s.damping = f32::INFINITY,
    ];
    let mut accepted = 0u32;
    for edit in edits {
        let mut bad = list.clone();
        edit(&mut bad.branches[0].segments[0]);
        accepted += u32::from(!matches!(validate_segment_list(path, &bad), Err(LoadError::OutOfRange { .. })));
    }
    vec![Metric::at_most("bad_parameters.accepted", f64::from(accepted), 0.0, "of 9")]
}

/// Model energy of the unforced, damped plant (no gravity, no wind), each joint started off its
/// rest angle and moving: it must never grow (backward Euler is a contraction of it).
pub fn unforced_energy(model: &PlantModel, seconds: f64) -> Vec<Metric> {
    let mut plant = Plant::new(Arc::new(grown(model)), 0.0);
    plant.set_motion(|i, angle, omega| {
        *angle += if i % 2 == 0 { 0.2 } else { -0.15 };
        *omega = if i % 3 == 0 { 1.0 } else { -0.5 };
    });
    let environment = Environment::still(Vec2::ZERO);
    let mut previous = plant.energy();
    let mut worst = 0f64;
    run(&mut plant, &environment, 60.0, seconds, |plant| {
        let energy = plant.energy();
        worst = worst.max((energy - previous) / previous.max(f64::MIN_POSITIVE));
        previous = energy;
    });
    vec![Metric::at_most("unforced_energy.max_growth", worst.max(0.0), 1e-6, "relative/step")]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A plant the size of a traced one: 300 texels tall, 20 segments, mass counted in texels of
    /// painted area (4000), under 98.1 texels/s^2.
    fn texel_sized_chain() -> PlantModel {
        PlantModel::chain("tall", Vec2::ZERO, -1.5, &crate::sim::plant::ChainSpec::texel_sized())
    }

    #[test]
    fn the_stiffness_sweep_gives_the_same_verdict_in_any_unit_of_mass() {
        // Scaling every mass, stiffness and damping by a power of two scales every product and
        // quotient of the step exactly: the motion is bit for bit the same, and so must the
        // verdict be. With absolute stiffnesses it was not (the heavier copy folded over).
        let model = texel_sized_chain();
        let mut heavier = model.clone();
        for segment in &mut heavier.segments {
            segment.mass *= 1048576.0;
            segment.stiffness *= 1048576.0;
            segment.damping *= 1048576.0;
        }
        let gravity = Vec2::new(0.0, 98.1);
        let (light, heavy) = (stiffness_sweep(&model, gravity, 2.0), stiffness_sweep(&heavier, gravity, 2.0));
        assert_eq!(light.len(), heavy.len());
        for (a, b) in light.iter().zip(&heavy) {
            if a.name == "stiffness_sweep.stiffness_unit" {
                assert_eq!(b.value, a.value * 1048576.0);
            } else {
                assert_eq!(a, b);
            }
        }
    }

    #[test]
    fn the_stiffness_sweep_reaches_the_stiff_regime_on_a_plant_in_texels() {
        let metrics = stiffness_sweep(&texel_sized_chain(), Vec2::new(0.0, 98.1), 2.0);
        let value = |name: &str| metrics.iter().find(|m| m.name == name).map(|m| m.value).expect(name);
        assert!(metrics.iter().all(|m| m.passed), "{metrics:?}");
        // Well past where an explicit step diverges (2), and the softest runs still bend visibly.
        assert!(value("stiffness_sweep.max_explicit_omega_h") > 2.0, "{metrics:?}");
        assert!(value("stiffness_sweep.max_deflection") > 0.1, "{metrics:?}");
    }

    #[test]
    fn the_weight_torque_of_a_straight_chain_is_its_weight_at_half_its_length() {
        let spec = crate::sim::plant::ChainSpec { curl: 0.0, ..Default::default() };
        // Horizontal or upright, the distances of the segment centres from the root are the same.
        let chain = PlantModel::chain("c", Vec2::ZERO, 0.3, &spec);
        let expected = spec.mass * 9.81 * spec.length / 2.0;
        assert!((weight_torque(&chain, Vec2::new(0.0, 9.81)) - expected).abs() < 1e-5 * expected);
    }

    #[test]
    fn cantilever_converges_to_euler_bernoulli() {
        let mut previous = f64::INFINITY;
        for n in [10usize, 20, 40] {
            let lengths = vec![1.0 / n as f32; n];
            let error = cantilever_error(&lengths, true);
            // Joint shares make the chain a consistent beam discretisation: error 1 / n^2.
            assert!(error <= 0.05 && error < previous, "n = {n}: {error}");
            assert!((error - 1.0 / (n * n) as f64).abs() < 2e-3, "n = {n}: {error}");
            previous = error;
            // k = EI / l_i at every joint overestimates the tip deflection by exactly
            // (1 + 1/n)^2 - 1 (moments taken at each segment's base).
            let naive = cantilever_error(&lengths, false);
            let expected = (1.0 + 1.0 / n as f64).powi(2) - 1.0;
            assert!((naive - expected).abs() < 2e-3, "n = {n}: naive {naive}, expected {expected}");
        }
    }
}
