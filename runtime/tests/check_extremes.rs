//! The check on extreme scenes built from the synthetic assets, one class each with several
//! numbers: gales of 10 to 100 times the breeze on terrain, gravity up to a thousand times, plant
//! presets scaled by 1e-6 to 1e6, silk at one substep with tips up to a thousand times heavier than
//! the links (hanging free or held at both ends), a thread too long for the time budget, and the
//! ranges of the counts that multiply work.

mod support;

use sprig_runtime::check::{CheckSettings, SceneReport, check_scene};
use sprig_runtime::format::effects::{SilkAttachment, SilkDesc, SilkSolverKind, SilkThread};
use sprig_runtime::format::plant::Plant;
use sprig_runtime::format::scene::{Scene, Wind};
use sprig_runtime::load::{self, LoadOptions};
use support::*;

fn check(out: &BuildOut, scene: &Scene, settings: &CheckSettings) -> SceneReport {
    let path = out.scene(scene);
    let loaded = load::load_scene(&path, Some(out.dir.path()), LoadOptions::ALL).expect("load");
    check_scene(&loaded, settings, &mut |_| {})
}

fn quick() -> CheckSettings {
    CheckSettings { seconds: 2.0, ..CheckSettings::default() }
}

/// The failed metrics whose names contain any of `parts`.
fn failed_among<'a>(report: &'a SceneReport, parts: &[&str]) -> Vec<(&'a str, f64)> {
    report
        .metrics
        .iter()
        .filter(|metric| !metric.passed && parts.iter().any(|part| metric.name.contains(part)))
        .map(|metric| (metric.name.as_str(), metric.value))
        .collect()
}

/// The plant gates of the scene run and the plant cases. The skin's fold (`run.skin_fold`) is among
/// them: a fern folded double under 100 g (two segments at 179.98 degrees) flipped its skin, 0.057
/// against the gate's 1e-6, before hairpin joints got zero width.
const PLANT_RUN_GATES: &[&str] = &[
    "run.non_finite",
    "run.skin_fold",
    "run.length_error",
    "run.max_joint_depth",
    "run.max_root_depth",
    "stiffness_sweep",
    "preset_sweep",
    "wind_50g",
    "ground_gale",
];

fn value(report: &SceneReport, name: &str) -> f64 {
    report.metrics.iter().find(|metric| metric.name == name).map(|metric| metric.value).expect(name)
}

#[test]
fn plants_in_gales_and_under_heavy_gravity_pass_every_plant_gate() {
    let out = BuildOut::new();
    for (wind, gravity) in [
        (30.0f32, 98.1f32),
        (2000.0, 98.1),
        (-3000.0, 98.1),
        (20.0, 9810.0),
        (-50.0, 9810.0),
        (20.0, 30000.0),
        (500.0, 98100.0),
    ] {
        let mut scene = fern_garden(&out, "extreme");
        scene.gravity = [0.0, gravity];
        scene.wind = Some(Wind { velocity: [wind, 0.3 * wind.abs()], gust: 0.7, gust_period: 1.1, drag: 1.5 });
        let report = check(&out, &scene, &quick());
        let gates = [PLANT_RUN_GATES, &["unforced_energy"]].concat();
        let failed = failed_among(&report, &gates);
        assert!(failed.is_empty(), "wind {wind}, gravity {gravity}: {failed:?}");
        // The pushed-out joints are judged where the check can see them.
        assert!(report.metrics.iter().any(|m| m.name.ends_with("ground_gale_100x.max_joint_depth")));
        assert!(value(&report, "run.max_joint_depth") <= 1.0);
    }
}

#[test]
fn heavy_plants_under_hundreds_of_g_fail_the_preset_sweep_only_by_winding_the_heavy_runs() {
    // Wind 100 with 300 g (found last session) and the numbers around it. Every plant gate passes
    // except the preset sweep, whose step gates pass too (no joint turns more than pi / 2 in a
    // step, nothing jumps, everything finite) and whose every run at the preset's own mass passes:
    // the failures are the runs a million times heavier than the preset, wound past two turns.
    // The next test shows the converged motion winds them as far.
    let out = BuildOut::new();
    let mut wound_runs = 0.0;
    for (wind, gravity) in [(100.0f32, 3000.0f32), (-100.0, 3000.0), (60.0, 981.0), (300.0, 2000.0), (-40.0, 5000.0)] {
        let mut scene = fern_garden(&out, "heavy");
        scene.gravity = [0.0, gravity];
        scene.wind = Some(Wind { velocity: [wind, 0.3 * wind.abs()], gust: 0.7, gust_period: 1.1, drag: 1.5 });
        let report = check(&out, &scene, &quick());
        let gates = [PLANT_RUN_GATES, &["unforced_energy"]].concat();
        let failed: Vec<_> = failed_among(&report, &gates)
            .into_iter()
            .filter(|(name, _)| !name.ends_with("preset_sweep.failures"))
            .collect();
        assert!(failed.is_empty(), "wind {wind}, gravity {gravity}: {failed:?}");
        let sweep = |what: &str| value(&report, &format!("plant fern.preset_sweep.{what}"));
        let case = format!("wind {wind}, gravity {gravity}");
        assert_eq!(sweep("step_failures"), 0.0, "{case}");
        assert_eq!(sweep("failures_at_preset_mass"), 0.0, "{case}");
        assert_eq!(sweep("failures"), sweep("wound_past_two_turns"), "{case}");
        wound_runs += sweep("wound_past_two_turns");
    }
    // The class is reached: heavy runs do wind past two turns here.
    assert!(wound_runs > 0.0);
}

#[test]
fn a_heavy_limp_fern_winds_past_two_turns_in_its_converged_motion_too() {
    // The preset sweep's failing runs (the fern's mass x1e6, its stiffness and damping as the preset
    // has them, the sweep's gusty half-g wind) stepped at 60 Hz as the check does and at 64 times
    // that, where the step has converged: both wind a joint past two turns (4 pi), so no step that
    // converges to the model's motion can pass that gate on these runs. Measured: 21.0 and 20.4 rad
    // at 100 g, 20.0 and 61.4 rad at 300 g (the 60 Hz turn limit takes energy out there).
    use sprig_runtime::sim::plant::Plant as Stepped;
    use sprig_runtime::sim::{Environment, WindField};
    let out = BuildOut::new();
    let scene = fern_garden(&out, "limp");
    let path = out.scene(&scene);
    let loaded = load::load_scene(&path, Some(out.dir.path()), LoadOptions::ALL).expect("load");
    let world = sprig_runtime::world::World::from_scene(&loaded, Default::default());
    let mut model = (*world.plants.as_ref().expect("plants").plants[0].model).clone();
    for segment in &mut model.segments {
        segment.growth_start = f64::NEG_INFINITY;
        segment.mass *= 1e6;
    }
    let model = std::sync::Arc::new(model);
    for g in [981.0f32, 3000.0] {
        let environment = Environment {
            gravity: glam::Vec2::new(0.0, g),
            wind: Some(WindField { velocity: glam::Vec2::new(0.5 * g, 0.0), gust: 0.8, gust_period: 2.0, drag: 1.0 }),
        };
        for substeps in [1u32, 64] {
            let h = 1.0 / (60.0 * f64::from(substeps));
            let mut plant = Stepped::new(model.clone(), 0.0);
            let mut deflection = 0f32;
            for n in 0..120 * substeps {
                plant.step(h as f32, f64::from(n) * h, &environment, None);
                let rest = plant.model.segments.iter().map(|segment| segment.rest_angle);
                deflection = plant.state().angle.iter().zip(rest).fold(deflection, |m, (a, r)| m.max((a - r).abs()));
                assert!(plant.is_finite());
            }
            assert!(deflection > 4.0 * std::f32::consts::PI, "{g}, {substeps} substeps: {deflection} rad");
        }
    }
}

#[test]
fn plants_with_presets_scaled_from_1e_minus_6_to_1e6_pass_every_plant_gate() {
    let out = BuildOut::new();
    let mut scene = fern_garden(&out, "presets");
    let fern_path = out.path("plants/fern.plant.json");
    let original: Plant = serde_json::from_slice(&std::fs::read(&fern_path).expect("plant")).expect("plant json");
    for (stiffness, mass, damping) in [(1e-6f32, 1.0f32, 1.0f32), (1e6, 1.0, 1.0), (1.0, 1e6, 1.0), (1e-6, 1e6, 1e-6)] {
        let mut plant = original.clone();
        for part in &mut plant.parts {
            part.preset.stiffness_scale = stiffness;
            part.preset.mass_scale = mass;
            part.preset.damping_scale = damping;
        }
        out.write_json("plants/fern.plant.json", &plant);
        scene.wind = Some(Wind { velocity: [300.0, 0.0], gust: 0.8, gust_period: 1.7, drag: 1.0 });
        let report = check(&out, &scene, &quick());
        let gates = PLANT_RUN_GATES;
        let failed = failed_among(&report, gates);
        assert!(failed.is_empty(), "stiffness x{stiffness} mass x{mass} damping x{damping}: {failed:?}");
    }
}

fn thread(name: &str, from: [f32; 2], to: Option<[f32; 2]>, links: u32, tip_mass: f32) -> SilkThread {
    SilkThread {
        name: name.into(),
        from: SilkAttachment::Terrain { position: from },
        to: to.map(|position| SilkAttachment::Terrain { position }),
        length: 60.0,
        links,
        mass: 0.05,
        tip_mass,
        compliance: 0.0,
        max_stretch: 1.01,
        max_speed: 400.0,
        radial_damping: 1.0,
    }
}

#[test]
fn silk_at_one_substep_with_heavy_tips_never_stretches_past_the_clamp_and_is_warned_about() {
    let out = BuildOut::new();
    for (links, tip_ratio, wind) in [(12u32, 1000.0f32, 30.0f32), (40, 1000.0, 3000.0), (5, 30.0, 500.0)] {
        let mut scene = fern_garden(&out, "silk");
        scene.wind = Some(Wind { velocity: [wind, 0.0], gust: 0.6, gust_period: 1.3, drag: 1.0 });
        let node_mass = 0.05 / (links + 1) as f32;
        scene.silk = Some(SilkDesc {
            substeps: 1,
            iterations: 1,
            solver: SilkSolverKind::Auto,
            threads: vec![
                thread("dew", [60.0, 40.0], None, links, tip_ratio * node_mass),
                thread("held", [40.0, 50.0], Some([95.0, 52.0]), links, tip_ratio * node_mass),
                thread("slack", [20.0, 30.0], Some([50.0, 35.0]), links, 0.0),
            ],
        });
        let report = check(&out, &scene, &quick());
        let failed = failed_among(&report, &["silk.run."]);
        assert!(failed.is_empty(), "{links} links, tip x{tip_ratio}, wind {wind}: {failed:?}");
        assert!(value(&report, "silk.run.extension_beyond_clamp") <= 1e-6);
        assert!(
            report.metrics.iter().any(|m| m.name.contains("silk.warning") && m.name.contains("1 substep(s)")),
            "one substep must be warned about"
        );
    }
}

#[test]
fn a_check_over_its_time_budget_names_the_cut_cases_and_fails() {
    let out = BuildOut::new();
    let mut scene = fern_garden(&out, "long-thread");
    scene.silk = Some(SilkDesc {
        substeps: 16,
        iterations: 1,
        solver: SilkSolverKind::Auto,
        threads: vec![thread("long", [60.0, 10.0], None, 2000, 0.0)],
    });
    let settings = CheckSettings { seconds: 5.0, time_budget: Some(0.5), ..CheckSettings::default() };
    let started = std::time::Instant::now();
    let report = check(&out, &scene, &settings);
    let elapsed = started.elapsed().as_secs_f64();
    assert!(!report.passed);
    let cut: Vec<_> = report.timings.iter().filter(|timing| timing.cut.is_some()).collect();
    assert!(!cut.is_empty(), "{:?}", report.timings);
    let first_cut = report.metrics.iter().find(|m| m.name.starts_with("budget.cut: ")).expect("a cut metric");
    assert!(!first_cut.passed && first_cut.name.contains(&cut[0].name), "{first_cut:?}");
    // Every phase and case is timed, the cut ones with the reason.
    assert!(report.timings.iter().all(|timing| timing.seconds >= 0.0));
    assert!(cut.iter().all(|t| t.cut.as_deref().is_some_and(|why| why.contains("time budget of 0.5 s"))));
    // It ends soon after its budget (one step or case of slack), not after the 5 s scene.
    assert!(elapsed < 0.5 + 10.0, "took {elapsed} s");
}

#[test]
fn counts_that_multiply_work_are_refused_at_load_naming_the_key() {
    let out = BuildOut::new();
    type Edit = fn(&mut SilkDesc);
    let cases: [(&str, Edit); 5] = [
        ("silk.substeps = 1000000000 must be in 1..=256", |desc| desc.substeps = 1_000_000_000),
        ("silk.substeps = 0 must be in 1..=256", |desc| desc.substeps = 0),
        ("silk.iterations = 65 must be in 1..=64", |desc| desc.iterations = 65),
        ("links x substeps x iterations per step", |desc| {
            desc.substeps = 256;
            desc.iterations = 64;
            desc.threads[0].links = 10_000;
        }),
        ("the links of all threads", |desc| {
            let many = thread("many", [0.0, 0.0], None, 90_000, 0.0);
            desc.threads = vec![many; 12];
        }),
    ];
    for (message, edit) in cases {
        let mut scene = fern_garden(&out, "ranges");
        let mut desc = SilkDesc {
            substeps: 16,
            iterations: 1,
            solver: SilkSolverKind::Auto,
            threads: vec![thread("t", [60.0, 40.0], None, 10, 0.0)],
        };
        edit(&mut desc);
        scene.silk = Some(desc);
        let path = out.scene(&scene);
        let error = load::load_scene(&path, Some(out.dir.path()), LoadOptions::ALL).expect_err(message);
        let text = error.to_string();
        assert!(text.contains(message), "{text}");
        assert_names(&path, &error);
    }
}
