//! The world: a scene's subsystems behind one fixed time step.
//!
//! Every subsystem is an optional member; a scene creates only what it uses, and
//! [`World::step`] steps the present ones in a fixed order:
//!
//! 1. plants (growth, dynamics, terrain push-out, skinning);
//! 2. silk (anchors follow this step's plant segments), 3. particles (queries declared, particles
//!    moved against the terrain, coins answered), 4. picking (local windows around the scene's
//!    points over everything above); each reads what the earlier ones produced this step.
//!
//! The terrain is static: it is read by every subsystem and never stepped. Time advances by a
//! fixed step behind an accumulator with a cap on steps per frame, so a frame hitch changes how
//! many steps run, never their size. Everything a step does is deterministic, and parallel work
//! (over plants) writes only to its own plant, so the state hash is the same for any thread count.

use std::sync::Arc;

use glam::Vec2;

use crate::load::LoadedScene;
pub use crate::sim::StepContext;
use crate::sim::effects::{Particles, Picking, Silk};
use crate::sim::plant::PlantModel;
use crate::sim::plants::Plants;
use crate::sim::terrain::Terrain;
use crate::sim::{Environment, StateHasher, WindField};

/// Step size and frame cap.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepSettings {
    /// Fixed step, seconds.
    pub step: f64,
    /// At most this many steps per [`World::advance`]; the rest of a long frame is dropped.
    pub max_steps_per_frame: u32,
}

impl StepSettings {
    pub fn hz(rate: f64) -> Self {
        Self { step: 1.0 / rate, ..Self::default() }
    }
}

impl Default for StepSettings {
    fn default() -> Self {
        Self { step: 1.0 / 60.0, max_steps_per_frame: 8 }
    }
}

/// What one [`World::advance`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameSteps {
    pub steps: u32,
    /// Seconds dropped because the frame needed more than the cap.
    pub dropped: f64,
}

/// Which optional work a world does beyond what the scene needs to move.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorldSettings {
    pub step: StepSettings,
    /// Build the plants' skins every step (the preview and the check want them).
    pub skinning: bool,
}

impl Default for WorldSettings {
    fn default() -> Self {
        Self { step: StepSettings::default(), skinning: true }
    }
}

/// A scene's subsystems and its clock.
#[derive(Debug, Clone)]
pub struct World {
    pub settings: WorldSettings,
    pub environment: Environment,
    pub terrain: Option<Terrain>,
    pub plants: Option<Plants>,
    pub silk: Option<Silk>,
    pub particles: Option<Particles>,
    pub picking: Option<Picking>,
    /// Subsystems the scene describes but that could not be built (the loader validates scenes,
    /// so this stays empty for anything it accepted); the check reports them as failures.
    pub build_errors: Vec<String>,
    time: f64,
    steps: u64,
    accumulator: f64,
}

impl World {
    /// An empty world: no terrain, no subsystems.
    pub fn new(settings: WorldSettings, environment: Environment) -> Self {
        Self {
            settings,
            environment,
            terrain: None,
            plants: None,
            silk: None,
            particles: None,
            picking: None,
            build_errors: Vec::new(),
            time: 0.0,
            steps: 0,
            accumulator: 0.0,
        }
    }

    /// Instantiates exactly what the scene uses: terrain only if it names one, plants only if it
    /// has some. The field collided against is the A8 one, as a game would ship it.
    pub fn from_scene(scene: &LoadedScene, settings: WorldSettings) -> Self {
        let environment = Environment {
            gravity: Vec2::from(scene.scene.gravity),
            wind: scene.scene.wind.as_ref().map(WindField::from_scene),
        };
        let mut world = World::new(settings, environment);
        world.terrain = scene.terrain.as_ref().map(|terrain| {
            let origin = Vec2::from(terrain.reference.origin);
            Terrain::new(terrain.field.levels[0].clone(), terrain.reference.texel_size, origin)
        });
        if !scene.scene.plants.is_empty() {
            let models = scene
                .scene
                .plants
                .iter()
                .zip(&scene.instance_plants)
                .map(|(instance, &index)| Arc::new(scene.plants[index].model(instance)))
                .collect();
            world.plants = Some(Plants::new(models, 0.0, settings.skinning));
        }
        world.add_effects(&scene.scene);
        world
    }

    /// Builds the silk, particles and picking the scene describes (and nothing it does not).
    pub fn add_effects(&mut self, scene: &crate::format::scene::Scene) {
        let step = self.settings.step.step;
        let segment_counts: Vec<usize> = self
            .plants
            .as_ref()
            .map(|plants| plants.plants.iter().map(|plant| plant.model.segments.len()).collect())
            .unwrap_or_default();
        if let Some(desc) = &scene.silk {
            match Silk::build(desc, &segment_counts, self.plants.as_ref(), self.environment.gravity, step) {
                Ok(silk) => self.silk = Some(silk),
                Err(error) => self.build_errors.push(error),
            }
        }
        if let Some(desc) = &scene.particles {
            match Particles::build(desc, step as f32) {
                Ok(particles) => self.particles = Some(particles),
                Err(error) => self.build_errors.push(error),
            }
        }
        if let Some(desc) = &scene.picking {
            match crate::sim::effects::picking_area(scene, self.terrain.as_ref()) {
                Some(area) => match Picking::build(desc, area) {
                    Ok(picking) => self.picking = Some(picking),
                    Err(error) => self.build_errors.push(error),
                },
                None => self.build_errors.push("picking: the scene has neither particles nor terrain to cover".into()),
            }
        }
    }

    /// Adds a plant subsystem built from models (tests, benchmarks and the check's cases).
    pub fn with_plants(mut self, models: Vec<Arc<PlantModel>>) -> Self {
        self.plants = Some(Plants::new(models, self.time, self.settings.skinning));
        self
    }

    pub fn with_terrain(mut self, terrain: Terrain) -> Self {
        self.terrain = Some(terrain);
        self
    }

    /// Scene time, seconds: steps times the step size.
    pub fn time(&self) -> f64 {
        self.time
    }

    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// One fixed step of every present subsystem, in the order of the module documentation.
    pub fn step(&mut self) {
        let context = StepContext {
            h: self.settings.step.step as f32,
            time: self.time,
            step_index: self.steps,
            environment: &self.environment,
            terrain: self.terrain.as_ref(),
        };
        if let Some(plants) = &mut self.plants {
            plants.step(&context);
        }
        let wind = |position: Vec2| {
            self.environment.wind.as_ref().map_or(Vec2::ZERO, |wind| wind.velocity_at(self.time, position))
        };
        if let Some(silk) = &mut self.silk {
            // Wind reaches silk as the drag acceleration of still nodes, drag * wind.
            let drag = self.environment.wind.as_ref().map_or(0.0, |wind| wind.drag);
            let at = silk.chains.first().map_or(Vec2::ZERO, |chain| chain.positions[0].as_vec2());
            silk.step(&self.environment, wind(at) * drag, self.plants.as_ref());
        }
        if let Some(particles) = &mut self.particles {
            let settings = particles.system.settings();
            let centre = (settings.domain_min + settings.domain_max) * 0.5;
            particles.step(&self.environment, wind(centre), self.time, self.terrain.as_ref());
        }
        if let Some(picking) = &mut self.picking {
            let scene = picking.scene(
                self.plants.as_ref(),
                self.silk.as_ref(),
                self.particles.as_ref(),
                self.terrain.is_some(),
            );
            picking.step(&scene, self.terrain.as_ref(), self.time + self.settings.step.step);
        }
        self.steps += 1;
        // From the step count, not by summing, so that time never drifts.
        self.time = self.steps as f64 * self.settings.step.step;
    }

    /// Advances by a frame of `seconds` of real time: runs as many fixed steps as have
    /// accumulated, at most the cap, and drops what the cap cut off. A negative or NaN frame
    /// time counts as 0.
    pub fn advance(&mut self, seconds: f64) -> FrameSteps {
        let seconds = if seconds.is_nan() { 0.0 } else { seconds.max(0.0) };
        let step = self.settings.step.step;
        self.accumulator += seconds;
        let due = (self.accumulator / step).floor();
        let steps = due.min(f64::from(self.settings.step.max_steps_per_frame)) as u32;
        // Keep the fraction of a step that is not yet due; drop only whole steps beyond the cap.
        let dropped = (due - f64::from(steps)) * step;
        self.accumulator = (self.accumulator - due * step).max(0.0);
        for _ in 0..steps {
            self.step();
        }
        FrameSteps { steps, dropped }
    }

    /// A hash of the whole moving state, the same across runs and thread counts.
    pub fn state_hash(&self) -> u64 {
        let mut hasher = StateHasher::default();
        hasher.write_u64(self.steps);
        if let Some(plants) = &self.plants {
            hasher.write_bytes(b"plants");
            plants.hash_state(&mut hasher);
        }
        if let Some(silk) = &self.silk {
            hasher.write_bytes(b"silk");
            silk.hash_state(&mut hasher);
        }
        if let Some(particles) = &self.particles {
            hasher.write_bytes(b"particles");
            particles.hash_state(&mut hasher);
        }
        if let Some(picking) = &self.picking {
            hasher.write_bytes(b"picking");
            picking.hash_state(&mut hasher);
        }
        hasher.finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::plant::ChainSpec;

    fn garden(count: usize) -> World {
        let models = (0..count)
            .map(|k| {
                let spec = ChainSpec { count: 5 + k % 7, root_stiffness: 10.0 + k as f32, ..ChainSpec::default() };
                Arc::new(PlantModel::chain("p", Vec2::new(k as f32 * 3.0, 0.0), -1.4, &spec))
            })
            .collect();
        let environment = Environment {
            gravity: Vec2::new(0.0, 9.81),
            wind: Some(WindField { velocity: Vec2::new(3.0, 0.0), gust: 0.7, gust_period: 2.0, drag: 1.5 }),
        };
        World::new(WorldSettings::default(), environment).with_plants(models)
    }

    #[test]
    fn an_empty_world_steps_and_hashes_its_clock() {
        let mut world = World::new(WorldSettings::default(), Environment::still(Vec2::ZERO));
        let before = world.state_hash();
        world.step();
        assert_eq!(world.steps(), 1);
        assert_ne!(world.state_hash(), before);
        assert!(world.plants.is_none() && world.terrain.is_none());
    }

    #[test]
    fn the_state_hash_is_the_same_on_one_and_two_threads() {
        let hash_with = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("thread pool");
            pool.install(|| {
                let mut world = garden(40);
                for _ in 0..240 {
                    world.step();
                }
                world.state_hash()
            })
        };
        let one = hash_with(1);
        assert_eq!(one, hash_with(2));
        assert_eq!(one, hash_with(1));
    }

    #[test]
    fn a_frame_hitch_runs_the_same_steps_as_steady_frames() {
        let mut steady = garden(3);
        for _ in 0..12 {
            steady.advance(1.0 / 60.0);
        }
        let mut hitched = garden(3);
        hitched.settings.step.max_steps_per_frame = 16;
        let frame = hitched.advance(0.2);
        assert_eq!(frame.steps, 12);
        assert_eq!(frame.dropped, 0.0);
        assert_eq!(steady.steps(), 12);
        assert_eq!(steady.state_hash(), hitched.state_hash());
    }

    #[test]
    fn the_step_cap_drops_the_rest_of_a_long_frame() {
        let mut world = garden(1);
        let frame = world.advance(1.0);
        assert_eq!(frame.steps, 8);
        assert!(frame.dropped > 51.0 / 60.0 && frame.dropped < 53.0 / 60.0, "{}", frame.dropped);
        // What is left is less than one step, and carries over.
        let next = world.advance(0.0);
        assert_eq!(next.steps, 0);
        assert_eq!(world.advance(1.0 / 60.0).steps, 1);
        assert_eq!(world.advance(f64::NAN).steps, 0);
        assert_eq!(world.advance(-5.0).steps, 0);
    }

    #[test]
    fn time_is_steps_times_the_step() {
        let mut world = garden(1);
        for _ in 0..6000 {
            world.step();
        }
        assert_eq!(world.time(), 100.0);
    }
}
