//! Silk, particles and picking as members of the world: built from a scene's descriptions
//! ([`crate::format::effects`]), validated when the scene loads, and stepped after the plants so
//! that silk follows this step's segments and picking sees everything.

use glam::{DVec2, Vec2};

use super::field::SignedDistance;
use super::particles::{
    Binning, EmitterSpec, ParticleFrame, ParticleSettings, ParticleSystem, StepStats, TerrainCollision,
};
use super::picking::{Coverage, IdImage, PickScene, PickShape, PickingLayout};
use super::plants::Plants;
use super::query::{Aabb, QueryAnswers, QueryPrefetch};
use super::silk::{ChainSpec, LinkSolver, SilkFrame, SilkSystem, SilkWarning, SolverSettings};
use super::terrain::Terrain;
use super::{Environment, StateHasher};
use crate::format::effects::{
    BinningKind, CoverageKind, ParticlesDesc, PickingDesc, SilkAttachment, SilkDesc, SilkSolverKind,
    TerrainCollisionKind,
};

/// Where a silk anchor slot gets its position each step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AnchorSource {
    /// Plant instance, flattened segment index, position along the segment.
    Plant {
        instance: usize,
        segment: usize,
        at: f32,
    },
    Fixed(Vec2),
}

/// Every silk thread of a scene.
#[derive(Debug, Clone)]
pub struct Silk {
    pub system: SilkSystem,
    /// The threads as built (rest shape and parameters), for the check's cases.
    pub chains: Vec<ChainSpec>,
    pub names: Vec<String>,
    pub anchors: Vec<AnchorSource>,
}

impl AnchorSource {
    /// Where the anchor is in this step's world: on its plant segment as the plants stand now
    /// (simulated, after growth), or fixed. `None` when the plant is missing.
    pub fn position(&self, plants: Option<&Plants>) -> Option<Vec2> {
        match *self {
            AnchorSource::Fixed(point) => Some(point),
            AnchorSource::Plant { instance, segment, at } => {
                let plant = plants?.plants.get(instance)?;
                (segment < plant.model.segments.len())
                    .then(|| plant.world_base(segment).lerp(plant.world_end(segment), at))
            }
        }
    }
}

fn solver_settings(desc: &SilkDesc, frame_dt: f64) -> SolverSettings {
    SolverSettings {
        frame_dt,
        substeps: desc.substeps,
        iterations: desc.iterations,
        solver: match desc.solver {
            SilkSolverKind::Auto => LinkSolver::Auto,
            SilkSolverKind::GaussSeidel => LinkSolver::GaussSeidel,
            SilkSolverKind::Direct => LinkSolver::Direct,
        },
        ..SolverSettings::DEFAULT
    }
}

/// Why the effects of a scene cannot be built: the description and what is wrong with it.
pub type EffectsError = String;

impl Silk {
    /// Builds the threads at rest: straight between their two holds, or hanging along gravity.
    /// `segment_counts[i]` is the number of segments of plant instance `i`.
    pub fn build(
        desc: &SilkDesc,
        segment_counts: &[usize],
        plants: Option<&Plants>,
        gravity: Vec2,
        frame_dt: f64,
    ) -> Result<Self, EffectsError> {
        let mut anchors = Vec::new();
        let mut chains = Vec::new();
        let mut add_anchor = |attachment: &SilkAttachment, thread: &str| -> Result<usize, EffectsError> {
            let source = match *attachment {
                SilkAttachment::Plant { instance, segment, at } => {
                    let count = segment_counts.get(instance as usize).copied().ok_or_else(|| {
                        format!(
                            "silk thread {thread:?}: plant instance {instance} does not exist ({} plants)",
                            segment_counts.len()
                        )
                    })?;
                    if segment as usize >= count {
                        return Err(format!(
                            "silk thread {thread:?}: plant instance {instance} has {count} segments, not segment {segment}"
                        ));
                    }
                    if !(0.0..=1.0).contains(&at) {
                        return Err(format!("silk thread {thread:?}: at = {at} must be in [0, 1]"));
                    }
                    AnchorSource::Plant { instance: instance as usize, segment: segment as usize, at }
                }
                SilkAttachment::Terrain { position } => {
                    let point = Vec2::from(position);
                    if !point.is_finite() {
                        return Err(format!("silk thread {thread:?}: terrain position must be finite"));
                    }
                    AnchorSource::Fixed(point)
                }
            };
            anchors.push(source);
            Ok(anchors.len() - 1)
        };
        let down = gravity.try_normalize().unwrap_or(Vec2::Y).as_dvec2();
        let mut names = Vec::new();
        let mut resolved = Vec::new();
        for thread in &desc.threads {
            let name = &thread.name;
            if thread.links == 0 || thread.links > crate::format::limits::MAX_SILK_LINKS {
                return Err(format!("silk thread {name:?}: links = {} must be in 1..=100000", thread.links));
            }
            for (what, value) in [("length", thread.length), ("mass", thread.mass)] {
                if !(value.is_finite() && value > 0.0) {
                    return Err(format!("silk thread {name:?}: {what} = {value} must be finite and > 0"));
                }
            }
            if !(thread.tip_mass.is_finite() && thread.tip_mass >= 0.0) {
                return Err(format!("silk thread {name:?}: tip_mass = {} must be finite and >= 0", thread.tip_mass));
            }
            let root = add_anchor(&thread.from, name)?;
            let tip = thread.to.as_ref().map(|to| add_anchor(to, name)).transpose()?;
            resolved.push((root, tip));
            names.push(name.clone());
        }
        let positions: Vec<Vec2> = anchors.iter().map(|source| source.position(plants).unwrap_or(Vec2::ZERO)).collect();
        for (thread, &(root, tip)) in desc.threads.iter().zip(&resolved) {
            let links = thread.links as usize;
            let from = positions[root].as_dvec2();
            let to = match tip {
                Some(tip) => positions[tip].as_dvec2(),
                None => from + down * f64::from(thread.length),
            };
            let node_mass = f64::from(thread.mass) / (links + 1) as f64;
            let mut chain = ChainSpec::straight(from, to, links, node_mass, Some(root));
            chain.tip = tip;
            chain.rest_lengths = vec![f64::from(thread.length) / links as f64; links];
            chain.masses[links] += f64::from(thread.tip_mass);
            chain.compliance = f64::from(thread.compliance);
            chain.max_stretch = f64::from(thread.max_stretch);
            chain.max_speed = f64::from(thread.max_speed);
            chain.radial_damping = f64::from(thread.radial_damping);
            chains.push(chain);
        }
        let anchor_points: Vec<DVec2> = positions.iter().map(|p| p.as_dvec2()).collect();
        let system = SilkSystem::new(solver_settings(desc, frame_dt), &chains, &anchor_points)
            .map_err(|error| error.to_string())?;
        Ok(Self { system, chains, names, anchors })
    }

    pub fn warnings(&self) -> &[SilkWarning] {
        self.system.warnings()
    }

    /// One fixed step: anchors follow this step's plant segments.
    pub fn step(&mut self, environment: &Environment, wind: Vec2, plants: Option<&Plants>) {
        let anchors: Vec<DVec2> =
            self.anchors.iter().map(|source| source.position(plants).map_or(DVec2::NAN, |p| p.as_dvec2())).collect();
        self.system.step(&SilkFrame {
            gravity: environment.gravity.as_dvec2(),
            wind: wind.as_dvec2(),
            anchors: &anchors,
        });
    }

    pub fn hash_state(&self, hasher: &mut StateHasher) {
        let mut std_hasher = FnvAdapter(hasher);
        self.system.hash_state(&mut std_hasher);
    }
}

/// Lets the subsystems' `std::hash::Hasher` hooks feed the world's [`StateHasher`].
struct FnvAdapter<'a>(&'a mut StateHasher);

impl std::hash::Hasher for FnvAdapter<'_> {
    fn finish(&self) -> u64 {
        self.0.finish()
    }

    fn write(&mut self, bytes: &[u8]) {
        self.0.write_bytes(bytes);
    }
}

impl SignedDistance for Terrain {
    fn distance(&self, point: Vec2) -> f32 {
        self.depth(point)
    }

    fn normal_step(&self) -> f32 {
        self.texel_size * super::terrain::NORMAL_SAMPLE_OFFSET
    }

    fn error_bound(&self) -> f32 {
        self.field.quantisation_step().map_or(0.0, |step| 0.5 * step * self.texel_size)
    }
}

/// The particle system of a scene with its declared queries.
#[derive(Debug, Clone)]
pub struct Particles {
    pub system: ParticleSystem,
    pub emitters: Vec<EmitterSpec>,
    pub queries: Vec<crate::format::effects::QueryDesc>,
    /// The prefetch answer of the last step, one list of coin ids per query.
    pub answers: QueryAnswers,
    pub last: StepStats,
}

/// The particle settings a description stands for.
pub fn particle_settings(desc: &ParticlesDesc, frame_dt: f32) -> (ParticleSettings, Vec<EmitterSpec>) {
    let largest = desc.emitters.iter().map(|emitter| emitter.radius[1]).fold(0.0_f32, f32::max);
    let settings = ParticleSettings {
        frame_dt,
        domain_min: Vec2::new(desc.domain[0], desc.domain[1]),
        domain_max: Vec2::new(desc.domain[2], desc.domain[3]),
        cell_size: desc.cell_size.unwrap_or((2.0 * largest).max(1e-3)),
        binning: match desc.binning {
            BinningKind::SortGather => Binning::SortGather,
            BinningKind::MultiCell => Binning::MultiCell,
        },
        repulsion_stiffness: desc.repulsion_stiffness,
        contact_damping: desc.contact_damping,
        max_speed: desc.max_speed,
        drag: desc.drag,
        restitution: desc.restitution,
        friction: desc.friction,
        terrain: match desc.terrain_collision {
            TerrainCollisionKind::Swept => TerrainCollision::Swept,
            TerrainCollisionKind::Projection => TerrainCollision::Projection,
            TerrainCollisionKind::Off => TerrainCollision::Off,
        },
        capacity: desc.capacity as usize,
    };
    let emitters = desc
        .emitters
        .iter()
        .map(|emitter| EmitterSpec {
            position: Vec2::from(emitter.position),
            spread: emitter.spread,
            rate: emitter.rate,
            burst: emitter.burst,
            start: emitter.start,
            stop: emitter.stop.unwrap_or(f32::INFINITY),
            velocity: Vec2::from(emitter.velocity),
            velocity_spread: emitter.velocity_spread,
            radius: emitter.radius,
            mass: emitter.mass,
            lifetime: emitter.lifetime.unwrap_or([f32::INFINITY, f32::INFINITY]),
            coin: emitter.coin,
            seed: emitter.seed,
        })
        .collect();
    (settings, emitters)
}

impl Particles {
    pub fn build(desc: &ParticlesDesc, frame_dt: f32) -> Result<Self, EffectsError> {
        let (settings, emitters) = particle_settings(desc, frame_dt);
        for query in &desc.queries {
            let values = [query.min, query.max, query.velocity].concat();
            if !values.iter().all(|value| value.is_finite()) {
                return Err(format!("particle query {:?}: min, max and velocity must be finite", query.name));
            }
        }
        let system = ParticleSystem::new(settings, emitters.clone()).map_err(|error| error.to_string())?;
        Ok(Self { system, emitters, queries: desc.queries.clone(), answers: Vec::new(), last: StepStats::default() })
    }

    /// The declared query boxes at `time`, each moved by its velocity.
    pub fn query_regions(&self, time: f64) -> Vec<Aabb> {
        self.queries
            .iter()
            .map(|query| {
                let offset = Vec2::from(query.velocity) * time as f32;
                Aabb::new(Vec2::from(query.min) + offset, Vec2::from(query.max) + offset)
            })
            .collect()
    }

    /// One fixed step (docs/techniques.md §8.2): the queries are declared for this step, the
    /// particles move, the answers come from the trees on the new positions.
    pub fn step(&mut self, environment: &Environment, wind: Vec2, time: f64, terrain: Option<&Terrain>) {
        let regions = self.query_regions(time);
        let prefetch = QueryPrefetch::declare(&regions);
        let frame = ParticleFrame { gravity: environment.gravity, wind };
        self.last = match terrain {
            Some(terrain) => self.system.step(&frame, terrain),
            None => self.system.step(&frame, &super::field::NoTerrain),
        };
        self.answers = prefetch.resolve(self.system.front());
    }

    pub fn hash_state(&self, hasher: &mut StateHasher) {
        let mut std_hasher = FnvAdapter(hasher);
        self.system.hash_state(&mut std_hasher);
        for answer in &self.answers {
            hasher.write_u64(answer.len() as u64);
            for id in answer {
                hasher.write_u64(u64::from(*id));
            }
        }
    }
}

/// Picking: the points picked every step and what they found.
#[derive(Debug, Clone)]
pub struct Picking {
    pub desc: PickingDesc,
    pub layout: PickingLayout,
    /// The id under each point after the last step (0 = nothing; 1 = terrain when there is one).
    pub picked: Vec<u32>,
}

impl Picking {
    /// The buffer covers `area` (min, max).
    pub fn build(desc: &PickingDesc, area: (Vec2, Vec2)) -> Result<Self, EffectsError> {
        if !(desc.texel_size.is_finite() && desc.texel_size > 0.0) {
            return Err(format!("picking.texel_size = {} must be finite and > 0", desc.texel_size));
        }
        let size = ((area.1 - area.0) / desc.texel_size).ceil();
        if !(size.x >= 1.0 && size.y >= 1.0 && size.x * size.y <= 16e6) {
            return Err(format!(
                "picking: a buffer of {} x {} texels is out of range (1 .. 16 M texels)",
                size.x, size.y
            ));
        }
        for point in &desc.points {
            if !(Vec2::from(point.position).is_finite() && Vec2::from(point.velocity).is_finite()) {
                return Err(format!("picking point {:?}: position and velocity must be finite", point.name));
            }
        }
        let layout =
            PickingLayout { origin: area.0, texel_size: desc.texel_size, width: size.x as u32, height: size.y as u32 };
        Ok(Self { desc: desc.clone(), layout, picked: Vec::new() })
    }

    /// The pickable scene of the current state: plant segments, then silk links, then particles.
    pub fn scene(
        &self,
        plants: Option<&Plants>,
        silk: Option<&Silk>,
        particles: Option<&Particles>,
        terrain: bool,
    ) -> PickScene {
        let mut shapes = Vec::new();
        if let Some(plants) = plants {
            for plant in &plants.plants {
                for (index, segment) in plant.model.segments.iter().enumerate() {
                    if plant.state().length[index] > 0.0 {
                        let radius = 0.25 * (segment.thickness[0] + segment.thickness[1]);
                        shapes.push(PickShape::Capsule {
                            a: plant.world_base(index),
                            b: plant.world_end(index),
                            radius,
                        });
                    }
                }
            }
        }
        if let Some(silk) = silk {
            for chain in 0..silk.system.chain_count() {
                let nodes = silk.system.positions(chain);
                for pair in nodes.windows(2) {
                    let (a, b) = (pair[0].as_vec2(), pair[1].as_vec2());
                    shapes.push(PickShape::Capsule { a, b, radius: 0.5 * self.layout.texel_size });
                }
            }
        }
        if let Some(particles) = particles {
            let front = particles.system.front();
            for index in 0..front.len() {
                shapes.push(PickShape::Disc { centre: front.position(index), radius: front.radius(index) });
            }
        }
        let coverage = match self.desc.coverage {
            CoverageKind::Centre => Coverage::Centre,
            CoverageKind::Conservative => Coverage::Conservative,
        };
        PickScene::new(self.layout, coverage, shapes, terrain)
    }

    /// Where the points are at `time`.
    pub fn points_at(&self, time: f64) -> Vec<Vec2> {
        self.desc
            .points
            .iter()
            .map(|point| Vec2::from(point.position) + Vec2::from(point.velocity) * time as f32)
            .collect()
    }

    /// Local picking of every point (docs/techniques.md §5.2); returns the windows rendered.
    pub fn step(&mut self, scene: &PickScene, terrain: Option<&Terrain>, time: f64) -> Vec<IdImage> {
        let field = terrain.map(|terrain| terrain as &dyn SignedDistance);
        let mut windows = Vec::new();
        self.picked.clear();
        for point in self.points_at(time) {
            match scene.render_local(point, self.desc.window_radius, field) {
                Some(window) => {
                    self.picked.push(scene.pick(&window, point));
                    windows.push(window);
                }
                None => self.picked.push(0),
            }
        }
        windows
    }

    pub fn hash_state(&self, hasher: &mut StateHasher) {
        for id in &self.picked {
            hasher.write_u64(u64::from(*id));
        }
    }
}

/// The world area the picking buffer covers: the particle domain, else the terrain's extent.
pub fn picking_area(scene: &crate::format::scene::Scene, terrain: Option<&Terrain>) -> Option<(Vec2, Vec2)> {
    if let Some(particles) = &scene.particles {
        let [x0, y0, x1, y1] = particles.domain;
        return Some((Vec2::new(x0, y0), Vec2::new(x1, y1)));
    }
    terrain.map(|terrain| {
        let size = Vec2::new(terrain.field.width() as f32, terrain.field.height() as f32) * terrain.texel_size;
        (terrain.origin, terrain.origin + size)
    })
}

/// Checks what can be checked of a scene's effects without its plants (the build graph calls this
/// before writing a scene; the loader again with the plants' segment counts).
pub fn validate(scene: &crate::format::scene::Scene, segment_counts: Option<&[usize]>) -> Result<(), EffectsError> {
    crate::format::limits::check_work_ranges(scene)?;
    let step = 1.0 / 60.0;
    if let Some(desc) = &scene.silk {
        let unlimited: Vec<usize>;
        let counts = match segment_counts {
            Some(counts) => counts,
            None => {
                unlimited = vec![usize::MAX; scene.plants.len()];
                &unlimited
            }
        };
        let gravity = Vec2::from(scene.gravity);
        Silk::build(desc, counts, None, gravity, step)?;
    }
    if let Some(desc) = &scene.particles {
        Particles::build(desc, step as f32)?;
    }
    if let Some(desc) = &scene.picking {
        let area = match &scene.particles {
            Some(particles) => {
                let [x0, y0, x1, y1] = particles.domain;
                (Vec2::new(x0, y0), Vec2::new(x1, y1))
            }
            None if scene.terrain.is_some() => (Vec2::ZERO, Vec2::ONE * desc.texel_size),
            None => return Err("picking: the scene has neither particles nor terrain to cover".into()),
        };
        Picking::build(desc, area)?;
    }
    Ok(())
}
