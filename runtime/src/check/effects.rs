//! The check of silk, particles and picking: invariants watched at every step of the
//! scene run, then the extreme cases on the scene's own threads and particles. Only the
//! subsystems a scene has are checked.

use glam::Vec2;

use super::budget::Budget;
use super::cases::{CaseReport, NamedCase, particles as particle_cases, silk as silk_cases};
use super::metric::Metric;
use crate::sim::effects::{AnchorSource, Silk};
use crate::sim::field::SignedDistance;
use crate::sim::plants::Plants;
use crate::sim::query::resolve_reference;
use crate::sim::terrain::Terrain;
use crate::world::World;

/// What the scene run saw, step by step.
#[derive(Debug, Clone, Default)]
pub struct EffectsWatch {
    silk_non_finite: u64,
    silk_extension: f64,
    silk_speed_excess: f64,
    /// Largest distance between a plant-held thread end and its point on the segment.
    plant_anchor_gap: f64,
    /// How far the plant-held ends moved over the run, and where each was last step.
    plant_anchor_travel: f64,
    plant_anchor_last: Vec<Option<Vec2>>,
    plant_anchors: usize,
    particle_non_finite: u64,
    outside_domain: u64,
    penetration: f64,
    truncated: u64,
    query_mismatches: u64,
    queried_coins: u64,
    picked: u64,
}

impl EffectsWatch {
    /// Called after every step of the scene run.
    pub fn observe(&mut self, world: &World) {
        if let Some(silk) = &world.silk {
            let system = &silk.system;
            self.silk_non_finite += u64::from(!system.is_finite());
            for (chain, spec) in silk.chains.iter().enumerate() {
                if spec.max_stretch.is_finite() {
                    self.silk_extension =
                        self.silk_extension.max(system.max_extension(chain) - (spec.max_stretch - 1.0));
                }
                self.silk_speed_excess =
                    self.silk_speed_excess.max(system.max_free_speed(chain) / spec.max_speed - 1.0);
            }
            self.observe_plant_anchors(silk, world.plants.as_ref());
        }
        if let Some(particles) = &world.particles {
            let stats = particles.last;
            self.particle_non_finite += stats.non_finite as u64;
            self.truncated += stats.truncated_sweeps as u64;
            let texel = world.terrain.as_ref().map_or(1.0, |terrain| terrain.texel_size);
            self.penetration = self.penetration.max(f64::from(stats.max_penetration / texel));
            let front = particles.system.front();
            let settings = particles.system.settings();
            self.outside_domain += particle_cases::count_outside(front, settings) as u64;
            // The prefetch answer against brute force on the same (post-update) positions.
            let time = world.time() - world.settings.step.step;
            let regions = particles.query_regions(time);
            self.query_mismatches += u64::from(resolve_reference(&regions, front) != particles.answers);
            self.queried_coins += particles.answers.iter().map(|answer| answer.len() as u64).sum::<u64>();
        }
        if let Some(picking) = &world.picking {
            self.picked += picking.picked.iter().filter(|&&id| id != 0).count() as u64;
        }
    }

    /// A thread end held by a plant segment must sit on the point of the segment as the plant
    /// stands after this step (the attachment follows the simulated, growing segment).
    fn observe_plant_anchors(&mut self, silk: &Silk, plants: Option<&Plants>) {
        self.plant_anchor_last.resize(silk.anchors.len(), None);
        self.plant_anchors = 0;
        for (chain, spec) in silk.chains.iter().enumerate() {
            let nodes = silk.system.positions(chain);
            for (node, slot) in [(0, spec.root), (nodes.len() - 1, spec.tip)] {
                let Some(slot) = slot else { continue };
                let source = &silk.anchors[slot];
                if !matches!(source, AnchorSource::Plant { .. }) {
                    continue;
                }
                self.plant_anchors += 1;
                // A plant that vanished leaves the end where it was: an infinite gap.
                let Some(point) = source.position(plants) else {
                    self.plant_anchor_gap = f64::INFINITY;
                    continue;
                };
                self.plant_anchor_gap = self.plant_anchor_gap.max(nodes[node].distance(point.as_dvec2()));
                if let Some(last) = self.plant_anchor_last[slot].replace(point) {
                    self.plant_anchor_travel += f64::from(last.distance(point));
                }
            }
        }
    }

    /// The run's metrics.
    pub fn metrics(&self, world: &World) -> Vec<Metric> {
        let mut metrics = Vec::new();
        let any = world.silk.is_some() || world.particles.is_some() || world.picking.is_some();
        if any || !world.build_errors.is_empty() {
            metrics.push(Metric::at_most("effects.build_errors", world.build_errors.len() as f64, 0.0, "subsystems"));
        }
        if world.silk.is_some() {
            metrics.push(Metric::at_most("silk.run.non_finite", self.silk_non_finite as f64, 0.0, "steps"));
            metrics.push(Metric::at_most(
                "silk.run.extension_beyond_clamp",
                self.silk_extension.max(0.0),
                1e-6,
                "relative",
            ));
            metrics.push(Metric::at_most(
                "silk.run.speed_beyond_limit",
                self.silk_speed_excess.max(0.0),
                1e-6,
                "relative",
            ));
            if self.plant_anchors > 0 {
                metrics.push(Metric::at_most("silk.run.plant_anchor_gap", self.plant_anchor_gap, 1e-4, "world units"));
                metrics.push(Metric::info("silk.run.plant_anchor_travel", self.plant_anchor_travel, "world units"));
            }
        }
        if world.particles.is_some() {
            metrics.push(Metric::at_most(
                "particles.run.non_finite",
                self.particle_non_finite as f64,
                0.0,
                "particles",
            ));
            metrics.push(Metric::at_most(
                "particles.run.outside_domain",
                self.outside_domain as f64,
                0.0,
                "particle-steps",
            ));
            if world.terrain.is_some() {
                metrics.push(Metric::at_most("particles.run.max_penetration", self.penetration, 1.0, "texel"));
                metrics.push(Metric::info("particles.run.truncated_sweeps", self.truncated as f64, "sweeps"));
            }
            metrics.push(Metric::at_most("particles.run.query_mismatches", self.query_mismatches as f64, 0.0, "steps"));
            metrics.push(Metric::info("particles.run.coins_found", self.queried_coins as f64, "coin-steps"));
        }
        if world.picking.is_some() {
            metrics.push(Metric::info("picking.run.hits", self.picked as f64, "point-steps"));
        }
        metrics
    }
}

/// A case's metrics, each passing with the case.
fn case_metrics(report: &CaseReport) -> Vec<Metric> {
    report
        .metrics
        .iter()
        .map(|(name, value)| Metric {
            name: format!("{}.{name}", report.name),
            value: *value,
            limit: None,
            unit: if report.metric_passed(name) { "" } else { "FAILED (case criterion)" },
            passed: report.metric_passed(name),
        })
        .collect()
}

/// Thinnest terrain wall, in texels: twice the smallest ridge value of the field (a texel inside
/// whose distance is a local maximum along x or along y; a wall of `w` texels peaks at `w / 2`).
pub fn thinnest_wall_texels(terrain: &Terrain) -> Option<f32> {
    let field = &terrain.field;
    let (width, height) = (field.width() as usize, field.height() as usize);
    let distances = field.distances();
    let at = |i: usize, j: usize| distances[j * width + i];
    let mut thinnest: Option<f32> = None;
    for j in 1..height.saturating_sub(1) {
        for i in 1..width.saturating_sub(1) {
            let d = at(i, j);
            if d <= 0.0 {
                continue;
            }
            let ridge_x = d >= at(i - 1, j) && d >= at(i + 1, j);
            let ridge_y = d >= at(i, j - 1) && d >= at(i, j + 1);
            if ridge_x || ridge_y {
                thinnest = Some(thinnest.map_or(2.0 * d, |t: f32| t.min(2.0 * d)));
            }
        }
    }
    thinnest
}

/// The extreme cases on the scene's own subsystems, each through `budget`.
pub fn extreme_cases(world: &World, budget: &mut Budget, progress: &mut dyn FnMut(&str)) -> Vec<Metric> {
    let mut metrics = Vec::new();
    if let Some(silk) = &world.silk {
        let settings = *silk.system.settings();
        let mut seen: Vec<(usize, u64, u64)> = Vec::new();
        for (chain, name) in silk.chains.iter().zip(&silk.names) {
            let key = (chain.node_count(), chain.rest_length().to_bits(), chain.free_mass().to_bits());
            if seen.contains(&key) {
                continue;
            }
            seen.push(key);
            progress(&format!("silk cases of {name}"));
            for (case_name, case) in silk_cases::named_cases(chain, settings) {
                let Some(report) = budget.run(&format!("thread {name}.silk.{case_name}"), case) else { continue };
                metrics.extend(case_metrics(&report).into_iter().map(|mut metric| {
                    metric.name = format!("thread {name}.{}", metric.name);
                    metric
                }));
            }
        }
        for warning in silk.warnings() {
            metrics.push(Metric::info(&format!("silk.warning: {warning}"), 1.0, ""));
        }
    }
    if let Some(particles) = &world.particles {
        progress("particle cases");
        let settings = particles.system.settings().clone();
        let settings = &settings;
        let terrain: &dyn SignedDistance = match &world.terrain {
            Some(terrain) => terrain,
            None => &crate::sim::field::NoTerrain,
        };
        let mut cases: Vec<NamedCase<'_>> = vec![
            ("pairs_match_brute_force", Box::new(|| particle_cases::pairs_match_brute_force(settings, 20))),
            ("coincident_particles", Box::new(|| particle_cases::coincident_particles_separate(settings))),
            ("pile_settles", Box::new(|| particle_cases::pile_settles(settings))),
            ("dense_packing", Box::new(|| particle_cases::dense_packing(settings, 3000))),
            ("compaction_extremes", Box::new(particle_cases::compaction_extremes)),
            // Radii three orders of magnitude apart with a concentrated emitter: the step stays
            // linear in particles and contacts (size classes), at the scene's frame step.
            ("mixed_radii", Box::new(|| particle_cases::mixed_radii(settings, [0.05, 60.0], 3000.0, 120))),
            (
                "same_hash_at_one_and_two_threads",
                Box::new(|| {
                    particle_cases::same_hash_at_one_and_two_threads(settings, &particles.emitters, terrain, 90)
                }),
            ),
        ];
        // Thin walls: the scene's thinnest wall against its fastest particle.
        let wall = world
            .terrain
            .as_ref()
            .and_then(|terrain| thinnest_wall_texels(terrain).map(|texels| texels * terrain.texel_size));
        let smallest_radius = particles.emitters.iter().map(|emitter| emitter.radius[0]).fold(f32::INFINITY, f32::min);
        let step = settings.max_speed * settings.frame_dt;
        if let Some(wall) = wall {
            metrics.push(Metric::info("particles.thinnest_wall", f64::from(wall), "world units"));
            metrics.push(Metric::info("particles.fastest_step", f64::from(step), "world units"));
            // Plain projection would tunnel once v h >= w / 2 + r.
            metrics.push(Metric::info(
                "particles.plain_projection_would_tunnel",
                f64::from(u8::from(step >= wall / 2.0 + smallest_radius)),
                "bool",
            ));
            cases.push(("thin_wall_shots", Box::new(move || particle_cases::thin_wall_shots(settings, wall, 10_000))));
        }
        cases.push(("stress_1000000", Box::new(|| particle_cases::stress(settings, 1_000_000, 2))));
        for (name, case) in cases {
            progress(&format!("particles: {name}"));
            if let Some(report) = budget.run(&format!("particles.{name}"), case) {
                metrics.extend(case_metrics(&report));
            }
        }
    }
    if let Some(picking) = &world.picking {
        progress("picking: local against full");
        let picked = budget.run("picking.local_against_full", || picking_metrics(world, picking));
        metrics.extend(picked.unwrap_or_default());
    }
    metrics
}

/// The picking buffer's local windows against the full render.
fn picking_metrics(world: &World, picking: &crate::sim::effects::Picking) -> Vec<Metric> {
    let mut metrics = Vec::new();
    let scene =
        picking.scene(world.plants.as_ref(), world.silk.as_ref(), world.particles.as_ref(), world.terrain.is_some());
    let field = world.terrain.as_ref().map(|terrain| terrain as &dyn SignedDistance);
    let full = scene.render_full(field);
    let mut mismatches = 0;
    for point in picking.points_at(world.time()) {
        for radius in [0, picking.desc.window_radius, 2 * picking.desc.window_radius + 1] {
            if let Some(local) = scene.render_local(point, radius, field) {
                mismatches += usize::from(local != full.crop(local.rect));
            }
        }
    }
    metrics.push(Metric::at_most("picking.local_differs_from_full", mismatches as f64, 0.0, "windows"));
    metrics.push(Metric::info("picking.objects", scene.objects().len() as f64, "objects"));
    metrics.push(Metric::info("picking.lost_objects", scene.lost_objects(&full).len() as f64, "objects"));
    metrics
}
