//! The asset check behind `sprig check`: runs a built scene for a while, checks invariants at
//! every step, runs the built-in extreme cases on the scene's own plants, and measures what the
//! terrain field's encoding and resolution cost. Pure: the CLI loads, prints and picks the exit
//! code.

pub mod accuracy;
pub mod budget;
pub mod cases;
pub mod effects;
mod metric;

use std::collections::BTreeSet;

use glam::Vec2;
use serde::Serialize;

use crate::load::LoadedScene;
use crate::sim::plant::{NO_PARENT, Plant, PlantModel};
use crate::sim::{growth, terrain::Terrain};
use crate::world::{StepSettings, World, WorldSettings};
use accuracy::{ProjectionStats, ResolutionRow, SmoothTerrainAccuracy};
pub use budget::{Budget, CaseTiming};
use cases::plants::{self as plant_cases, length_error};
pub use metric::Metric;

/// What to run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CheckSettings {
    /// Simulated seconds of the scene run and of each timed extreme case.
    pub seconds: f64,
    pub step: StepSettings,
    /// Wall seconds one scene's check may take; the cases still running or not yet started when it
    /// runs out are cut and fail by name. `None` never cuts.
    pub time_budget: Option<f64>,
}

/// The default [`CheckSettings::time_budget`], seconds per scene.
pub const DEFAULT_TIME_BUDGET: f64 = 60.0;

impl Default for CheckSettings {
    fn default() -> Self {
        Self { seconds: 10.0, step: StepSettings::default(), time_budget: Some(DEFAULT_TIME_BUDGET) }
    }
}

/// The terrain measurements of one scene.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TerrainReport {
    pub width: u32,
    pub height: u32,
    pub spread: f32,
    pub a8_step: f32,
    /// One projection with the A8 field, and with the float field, against the float field.
    pub a8_against_float: Option<ProjectionStats>,
    pub float_against_float: Option<ProjectionStats>,
    /// The built-in smooth-terrain case at this scene's spread.
    pub smooth: SmoothTerrainAccuracy,
    /// Resolution against accuracy (docs/techniques.md §8.6), against the float field (or the A8
    /// one when the scene names no float field).
    pub resolution: Vec<ResolutionRow>,
}

/// Everything the check found about one scene.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SceneReport {
    pub scene: String,
    pub path: String,
    pub passed: bool,
    pub seconds: f64,
    pub steps: u64,
    pub plants: usize,
    pub segments: usize,
    /// The world's state hash at the end of the run (hex), for comparing runs and machines.
    pub state_hash: String,
    pub metrics: Vec<Metric>,
    pub terrain: Option<TerrainReport>,
    /// The time budget, wall seconds (`None`: unlimited).
    pub time_budget: Option<f64>,
    /// Every phase and extreme case in the order run, with its wall time and why it was cut.
    pub timings: Vec<CaseTiming>,
}

impl SceneReport {
    /// The judged metric with the least margin (the worst one when any failed); the first of
    /// equals, so the pick follows the report's order.
    pub fn tightest_metric(&self) -> Option<&Metric> {
        let mut best: Option<(&Metric, f64)> = None;
        for metric in &self.metrics {
            let Some(margin) = metric.margin() else { continue };
            if best.is_none_or(|(_, least)| margin < least) {
                best = Some((metric, margin));
            }
        }
        best.map(|(metric, _)| metric)
    }
}

/// Runs the whole check on a loaded scene. `progress` hears the name of each phase as it starts.
pub fn check_scene(scene: &LoadedScene, settings: &CheckSettings, progress: &mut dyn FnMut(&str)) -> SceneReport {
    let world_settings = WorldSettings { step: settings.step, skinning: true };
    let mut world = World::from_scene(scene, world_settings);
    let mut budget = Budget::new(settings.time_budget);
    let mut metrics = Vec::new();
    progress("scene run");
    let mut watch = effects::EffectsWatch::default();
    let run = budget.run("scene run", || {
        let mut run = run_scene(&mut world, settings.seconds, &mut watch);
        run.extend(watch.metrics(&world));
        run
    });
    metrics.extend(run.unwrap_or_default());
    metrics.extend(effects::extreme_cases(&world, &mut budget, progress));
    let gravity = Vec2::from(scene.scene.gravity);
    let mut seen = BTreeSet::new();
    if let Some(plants) = &world.plants {
        for ((plant, &loaded_index), instance) in
            plants.plants.iter().zip(&scene.instance_plants).zip(&scene.scene.plants)
        {
            if !seen.insert(loaded_index) {
                continue;
            }
            let model = &plant.model;
            let prefix = format!("plant {}.", model.name);
            progress(&format!("extreme cases of {}", model.name));
            let loaded = &scene.plants[loaded_index];
            let part = &loaded.parts[0];
            let seconds = settings.seconds;
            let cases: [cases::NamedCase<'_, Vec<Metric>>; 10] = [
                ("rest_pose_error", Box::new(|| vec![rest_pose_error(loaded, model, instance.scale)])),
                ("unforced_energy", Box::new(|| plant_cases::unforced_energy(model, seconds))),
                ("stiffness_sweep", Box::new(|| plant_cases::stiffness_sweep(model, gravity, seconds))),
                ("preset_sweep", Box::new(|| plant_cases::preset_sweep(model, gravity, seconds))),
                ("static_equilibrium", Box::new(|| plant_cases::static_equilibrium(model, gravity))),
                ("cantilever", Box::new(|| plant_cases::cantilever(model))),
                ("wind_50g", Box::new(|| plant_cases::strong_wind(model, gravity, seconds))),
                ("growth_from_zero", Box::new(|| plant_cases::growth_from_zero(model, gravity))),
                ("depth_maps", Box::new(|| plant_cases::depth_maps(model, gravity))),
                ("bad_parameters", Box::new(|| plant_cases::bad_parameters(&part.segments, &part.path))),
            ];
            for (name, case) in cases {
                let case_metrics = budget.run(&format!("{prefix}{name}"), case).unwrap_or_default();
                metrics.extend(case_metrics.into_iter().map(|metric| metric.prefixed(&prefix)));
            }
            if let Some(terrain) = &world.terrain {
                // Where the scene plants it: the push-out must hold at any wind.
                let wind = world.environment.wind.as_ref();
                for factor in [10.0, 100.0] {
                    let case = || plant_cases::ground_gale(model, terrain, gravity, wind, factor, seconds);
                    let case_metrics = budget.run(&format!("{prefix}ground_gale_{factor}x"), case).unwrap_or_default();
                    metrics.extend(case_metrics.into_iter().map(|metric| metric.prefixed(&prefix)));
                }
            }
        }
    }
    let terrain = scene.terrain.as_ref().and_then(|terrain| {
        progress("terrain accuracy");
        budget.run("terrain accuracy", || terrain_report(terrain))
    });
    if let Some(report) = &terrain {
        metrics.extend(terrain_metrics(report));
    }
    metrics.extend(budget.cut_metrics());
    let plants = world.plants.as_ref();
    SceneReport {
        scene: scene.scene.name.clone(),
        path: scene.path.display().to_string(),
        passed: metrics.iter().all(|metric| metric.passed),
        seconds: world.time(),
        steps: world.steps(),
        plants: plants.map_or(0, |p| p.plants.len()),
        segments: plants.map_or(0, |p| p.segment_count()),
        state_hash: format!("{:016x}", world.state_hash()),
        metrics,
        terrain,
        time_budget: settings.time_budget.filter(|s| s.is_finite()),
        timings: budget.timings,
    }
}

/// The judged terrain metrics of a scene's terrain report.
fn terrain_metrics(report: &TerrainReport) -> Vec<Metric> {
    let mut metrics = Vec::new();
    // The scene's own terrain need not be smooth (a rasterised mask has corners), so its A8
    // cost is judged against the collision bound of one texel and otherwise reported; the
    // smooth-terrain bounds are judged on the built-in smooth case below.
    if let Some(stats) = &report.a8_against_float {
        metrics.push(Metric::at_most("terrain.a8_residual_max", f64::from(stats.residual_max), 1.0, "texel"));
        metrics.push(Metric::info("terrain.a8_residual_p99", f64::from(stats.residual_p99), "texel"));
        metrics.push(Metric::info("terrain.a8_normal_max", f64::from(stats.normal_max_deg), "deg"));
        metrics.push(Metric::info("terrain.a8_normal_p99", f64::from(stats.normal_p99_deg), "deg"));
    }
    let smooth = &report.smooth;
    metrics.push(Metric::at_most(
        "terrain.smooth.float_residual_max",
        f64::from(smooth.float.residual_max),
        0.01,
        "texel",
    ));
    metrics.push(Metric::at_most(
        "terrain.smooth.a8_residual_max",
        f64::from(smooth.a8.residual_max),
        f64::from(smooth.a8_step),
        "texel",
    ));
    metrics.push(Metric::at_most(
        "terrain.smooth.float_normal_max",
        f64::from(smooth.float.normal_max_deg),
        0.1,
        "deg",
    ));
    // The bound of 3 degrees holds for spread 8; the error grows with the spread (one step is
    // 2 spread / 255 texels).
    let a8_normal_limit = 3.0 * f64::from(smooth.spread / 8.0).max(1.0);
    metrics.push(Metric::at_most(
        "terrain.smooth.a8_normal_max",
        f64::from(smooth.a8.normal_max_deg),
        a8_normal_limit,
        "deg",
    ));
    metrics
}

/// The scene itself for `seconds`, invariants checked after every step.
fn run_scene(world: &mut World, seconds: f64, watch: &mut effects::EffectsWatch) -> Vec<Metric> {
    let steps = (seconds / world.settings.step.step).round() as u64;
    let h = world.settings.step.step;
    let terrain = world.terrain.clone();
    let (mut non_finite, mut length, mut joint_depth, mut root_depth, mut fold) =
        (0u64, 0f64, f64::NEG_INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
    let (mut shrinks, mut overshoots, mut late) = (0u64, 0u64, 0u64);
    let mut previous: Vec<Vec<f64>> = world
        .plants
        .as_ref()
        .map(|p| p.plants.iter().map(|plant| plant.state().length.clone()).collect())
        .unwrap_or_default();
    for _ in 0..steps {
        if budget::expired() {
            break;
        }
        world.step();
        watch.observe(world);
        let time = world.time();
        let Some(plants) = &world.plants else { continue };
        for (k, (plant, skin)) in plants.plants.iter().zip(&plants.skins).enumerate() {
            non_finite += u64::from(!plant.is_finite() || !skin.is_finite());
            length = length.max(length_error(plant));
            fold = fold.max(f64::from(skin.worst_fold()));
            if let Some(terrain) = &terrain {
                let (joints, roots) = joint_depths(plant, terrain);
                joint_depth = joint_depth.max(joints);
                root_depth = root_depth.max(roots);
            }
            for (i, segment) in plant.model.segments.iter().enumerate() {
                let now = plant.state().length[i];
                let full = f64::from(segment.length);
                shrinks += u64::from(now < previous[k][i]);
                overshoots += u64::from(now > full);
                let due = growth::completion_time(segment.growth_start, segment.growth_tau) + h;
                late += u64::from(time >= due && now != full);
                previous[k][i] = now;
            }
        }
    }
    let mut metrics = vec![
        Metric::at_most("run.non_finite", non_finite as f64, 0.0, "plant-steps"),
        Metric::at_most("run.length_error", length, 1e-4, "relative"),
    ];
    if world.plants.is_some() {
        metrics.push(Metric::at_most("run.skin_fold", fold, 1e-6, "area/width^2"));
        metrics.push(Metric::at_most("growth.decreases", shrinks as f64, 0.0, "segment-steps"));
        metrics.push(Metric::at_most("growth.overshoots", overshoots as f64, 0.0, "segment-steps"));
        metrics.push(Metric::at_most("growth.incomplete_when_due", late as f64, 0.0, "segment-steps"));
        let complete = world
            .plants
            .as_ref()
            .map_or(0.0, |p| p.plants.iter().map(|plant| plant.model.growth_complete_at()).fold(0.0, f64::max));
        metrics.push(Metric::info("growth.complete_at", complete, "s"));
        if terrain.is_some() {
            metrics.push(Metric::at_most("run.max_joint_depth", joint_depth.max(0.0), 1.0, "texel"));
            metrics.push(Metric::at_most("run.max_root_depth", root_depth.max(0.0), 1.0, "texel"));
        }
    }
    metrics
}

/// Deepest segment end and deepest anchored root of a plant, in texels (negative outside).
fn joint_depths(plant: &Plant, terrain: &Terrain) -> (f64, f64) {
    let (mut joints, mut roots) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
    for (i, segment) in plant.model.segments.iter().enumerate() {
        if plant.state().length[i] > 0.0 {
            joints = joints.max(f64::from(terrain.depth(plant.world_end(i)) / terrain.texel_size));
        }
        if segment.parent == NO_PARENT {
            roots = roots.max(f64::from(terrain.depth(plant.world_base(i)) / terrain.texel_size));
        }
    }
    (joints, roots)
}

/// How far the rest pose rebuilt from lengths and relative angles strays from the traced starts
/// of the root part, in part pixels: a tracing export whose relative angles or attachments do not
/// match its own geometry shows here.
fn rest_pose_error(loaded: &crate::load::LoadedPlant, model: &PlantModel, instance_scale: f32) -> Metric {
    let list = &loaded.parts[0].segments;
    let scale = loaded.plant.parts[0].scale * instance_scale;
    let mut rest = model.clone();
    for segment in &mut rest.segments {
        segment.growth_start = f64::NEG_INFINITY;
    }
    let plant = Plant::new(std::sync::Arc::new(rest), 0.0);
    let origin = Vec2::from(list.branches[0].segments[0].start);
    let traced = list.branches.iter().flat_map(|branch| &branch.segments);
    let worst = traced
        .zip(&plant.state().base)
        .map(|(segment, &rebuilt)| (rebuilt / scale - (Vec2::from(segment.start) - origin)).length())
        .fold(0f32, f32::max);
    Metric::at_most("rest_pose_error", f64::from(worst), 1.0, "px")
}

fn terrain_report(terrain: &crate::load::LoadedTerrain) -> TerrainReport {
    let a8 = &terrain.field.levels[0];
    let spread = terrain.field.sidecar.spread;
    let float = terrain.float_field.as_ref().map(|f| &f.levels[0]);
    let truth_field = float.unwrap_or(a8);
    let truth = |p: Vec2| (truth_field.sample(p), truth_field.outward_normal(p));
    // Two texels from the image edge, where the 4 samples of the normal would straddle the border.
    let surface = accuracy::surface_points(truth_field, 20_000, 2.0);
    let probes = accuracy::probes_inside(truth_field, &surface, &[0.25, 0.5, 1.0]);
    let a8_against_float = float.map(|_| accuracy::measure_projection(a8, &truth, &probes));
    let float_against_float = float.map(|f| accuracy::measure_projection(f, &truth, &probes));
    let mips: Vec<_> = match &terrain.float_field {
        Some(float) => float.levels.clone(),
        None => terrain.field.levels.clone(),
    };
    TerrainReport {
        width: a8.width(),
        height: a8.height(),
        spread,
        a8_step: crate::format::sdf::a8_step(spread),
        a8_against_float,
        float_against_float,
        smooth: accuracy::smooth_terrain_accuracy(spread),
        resolution: accuracy::resolution_tradeoff(truth_field, &mips, &[1, 2, 4, 8]),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(metrics: Vec<Metric>) -> SceneReport {
        SceneReport {
            scene: "s".into(),
            path: "s.scene.json".into(),
            passed: metrics.iter().all(|m| m.passed),
            seconds: 1.0,
            steps: 60,
            plants: 0,
            segments: 0,
            state_hash: String::new(),
            metrics,
            terrain: None,
            time_budget: None,
            timings: Vec::new(),
        }
    }

    #[test]
    fn margins_are_relative_to_the_limit() {
        assert_eq!(Metric::at_most("a", 0.25, 1.0, "").margin(), Some(0.75));
        assert_eq!(Metric::at_most("a", 3.0, 2.0, "").margin(), Some(-0.5));
        assert_eq!(Metric::at_most("a", -3.0, -2.0, "").margin(), Some(0.5));
        assert_eq!(Metric::at_most("a", 0.0, 0.0, "").margin(), Some(f64::INFINITY));
        assert_eq!(Metric::at_most("a", 1.0, 0.0, "").margin(), Some(f64::NEG_INFINITY));
        assert_eq!(Metric::at_most("a", f64::NAN, 1.0, "").margin(), Some(f64::NEG_INFINITY));
        assert_eq!(Metric::info("a", 5.0, "").margin(), None);
    }

    #[test]
    fn the_tightest_metric_is_the_one_closest_to_its_limit() {
        let metrics = vec![
            Metric::info("unjudged", 1e9, "m"),
            Metric::at_most("count", 0.0, 0.0, "steps"),
            // 0.9 of 1 is closer in absolute terms, 95 of 100 relative to the limit.
            Metric::at_most("depth", 0.9, 1.0, "texel"),
            Metric::at_most("angle", 95.0, 100.0, "deg"),
            Metric::at_most("angle again", 95.0, 100.0, "deg"),
            Metric::at_most("error", 1e-5, 1e-4, "relative"),
        ];
        assert_eq!(report(metrics.clone()).tightest_metric().map(|m| m.name.as_str()), Some("angle"));
        let mut failing = metrics;
        failing.push(Metric::at_most("over", 1.5, 1.0, "texel"));
        failing.push(Metric::at_most("far over", 30.0, 10.0, "texel"));
        assert_eq!(report(failing).tightest_metric().map(|m| m.name.as_str()), Some("far over"));
        assert_eq!(report(vec![Metric::info("unjudged", 1.0, "")]).tightest_metric(), None);
        let zeros = vec![Metric::at_most("first", 0.0, 0.0, ""), Metric::at_most("second", 0.0, 0.0, "")];
        assert_eq!(report(zeros).tightest_metric().map(|m| m.name.as_str()), Some("first"));
    }
}
