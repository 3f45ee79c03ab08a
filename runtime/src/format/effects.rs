//! Scene content for silk, particles and picking (docs/techniques.md §5, §7, §8), written inline in
//! the scene file (`silk`, `particles`, `picking`); a scene without them instantiates none of these
//! subsystems.
//!
//! Units: world units (the scene's; metres in the samples), seconds, kilograms. Positions are
//! world positions, y down. Every struct refuses unknown fields, so a typo is an error.

use serde::{Deserialize, Serialize};

/// The scene's silk threads and how they are solved.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SilkDesc {
    /// Substeps per fixed step (each one Verlet step and one solver iteration); more is more
    /// accurate (see `sprig sim-report`).
    #[serde(default = "default_substeps")]
    pub substeps: u32,
    /// Solver iterations per substep.
    #[serde(default = "default_iterations")]
    pub iterations: u32,
    #[serde(default)]
    pub solver: SilkSolverKind,
    pub threads: Vec<SilkThread>,
}

fn default_substeps() -> u32 {
    16
}

fn default_iterations() -> u32 {
    1
}

/// How each iteration solves a thread's links (see the runtime's `LinkSolver`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SilkSolverKind {
    /// Gauss-Seidel for threads of up to 32 links, the direct tridiagonal solve above.
    #[default]
    Auto,
    GaussSeidel,
    Direct,
}

/// One thread: a chain of equal links between two attachments, or hanging from one.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SilkThread {
    pub name: String,
    /// Where the thread is held.
    pub from: SilkAttachment,
    /// Where its other end is held; without it the thread hangs free.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub to: Option<SilkAttachment>,
    /// Rest length of the whole thread, world units.
    pub length: f32,
    /// Number of links (nodes minus one), at least 1.
    pub links: u32,
    /// Mass of the thread, kg, spread evenly over its nodes.
    pub mass: f32,
    /// Extra mass at the last node (a dew drop), kg.
    #[serde(default)]
    pub tip_mass: f32,
    /// Compliance of each link (1 / stiffness), world units per newton; 0 is inextensible.
    #[serde(default)]
    pub compliance: f32,
    /// Maximum node distance as a ratio of the link's rest length (docs/techniques.md §7.4), >= 1.
    #[serde(default = "default_max_stretch")]
    pub max_stretch: f32,
    /// Maximum node speed, world units per second (docs/techniques.md §7.4).
    #[serde(default = "default_silk_speed")]
    pub max_speed: f32,
    /// Rate (1/s) at which radial motion relative to the holding point decays (docs/techniques.md
    /// §7.4).
    #[serde(default)]
    pub radial_damping: f32,
}

fn default_max_stretch() -> f32 {
    1.01
}

fn default_silk_speed() -> f32 {
    50.0
}

/// What holds a thread's end.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub enum SilkAttachment {
    /// A point on a plant segment, moving with the plant.
    Plant {
        /// Index into the scene's `plants`.
        instance: u32,
        /// Segment of that plant, counted over its parts, branches and segments in file order.
        segment: u32,
        /// Position along the segment, 0 at its base and 1 at its end.
        at: f32,
    },
    /// A fixed point on (or near) the terrain, world units.
    Terrain { position: [f32; 2] },
}

/// The particle system of a scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ParticlesDesc {
    /// The box nothing leaves: [min x, min y, max x, max y], world units.
    pub domain: [f32; 4],
    /// Repulsion grid cell; default: the largest particle diameter.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cell_size: Option<f32>,
    #[serde(default)]
    pub binning: BinningKind,
    /// Repulsion force per unit of overlap, N per world unit; `k h^2 / m` must stay <= 0.3.
    #[serde(default)]
    pub repulsion_stiffness: f32,
    /// Contact dashpot, N s per world unit; `c h / m` must stay <= 0.15.
    #[serde(default)]
    pub contact_damping: f32,
    /// Speed limit, world units per second.
    pub max_speed: f32,
    /// Rate (1/s) at which a particle comes to move with the scene's wind.
    #[serde(default)]
    pub drag: f32,
    /// Normal velocity kept at a terrain contact, 0..=1.
    #[serde(default)]
    pub restitution: f32,
    /// Tangential velocity lost at a terrain contact, 0..=1.
    #[serde(default)]
    pub friction: f32,
    #[serde(default)]
    pub terrain_collision: TerrainCollisionKind,
    /// Most particles alive at once.
    pub capacity: u32,
    pub emitters: Vec<EmitterDesc>,
    /// Regions queried against the coins every frame (docs/techniques.md §8.2).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub queries: Vec<QueryDesc>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BinningKind {
    /// Counting sort by centre cell, 3x3 gather (the faster; the default).
    #[default]
    SortGather,
    /// The talk's insert into every overlapped cell with the top-left owner rule.
    MultiCell,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TerrainCollisionKind {
    /// Sphere tracing along the step, then a projection: nothing tunnels.
    #[default]
    Swept,
    /// One projection at the end of the step (tunnels when `v h >= wall / 2 + r`).
    Projection,
    Off,
}

/// A source of particles (or coins).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EmitterDesc {
    pub name: String,
    pub position: [f32; 2],
    /// Radius of the spawn disc.
    #[serde(default)]
    pub spread: f32,
    /// Particles per second while active.
    #[serde(default)]
    pub rate: f32,
    /// Particles spawned at once when the emitter starts.
    #[serde(default)]
    pub burst: u32,
    /// Active from `start` to `stop` seconds (no stop: for ever).
    #[serde(default)]
    pub start: f32,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stop: Option<f32>,
    /// Mean initial velocity and the radius of the uniform disc of velocities around it.
    #[serde(default)]
    pub velocity: [f32; 2],
    #[serde(default)]
    pub velocity_spread: f32,
    /// Radius range, world units.
    pub radius: [f32; 2],
    /// Mass of each particle, kg.
    pub mass: f32,
    /// Lifetime range in seconds; none lives for ever.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lifetime: Option<[f32; 2]>,
    /// Coins are what the query prefetch looks for.
    #[serde(default)]
    pub coin: bool,
    #[serde(default)]
    pub seed: u64,
}

/// A box declared at the start of every frame, moving at a constant velocity.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QueryDesc {
    pub name: String,
    /// Corners at time 0, world units.
    pub min: [f32; 2],
    pub max: [f32; 2],
    #[serde(default)]
    pub velocity: [f32; 2],
}

/// The picking buffer (docs/techniques.md §5) and the points picked every frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PickingDesc {
    /// World units per picking texel (the buffer covers the particle domain, or the terrain).
    pub texel_size: f32,
    /// Local picking renders (2 r + 1)^2 texels around each point.
    #[serde(default = "default_window")]
    pub window_radius: u32,
    #[serde(default)]
    pub coverage: CoverageKind,
    pub points: Vec<PickPointDesc>,
}

fn default_window() -> u32 {
    4
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CoverageKind {
    /// A texel belongs to a shape when its centre is inside (sub-texel shapes can be lost).
    #[default]
    Centre,
    /// Shapes grown by half a texel diagonal: nothing is lost, silhouettes are fatter.
    Conservative,
}

/// A point picked every frame, moving at a constant velocity.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PickPointDesc {
    pub name: String,
    pub position: [f32; 2],
    #[serde(default)]
    pub velocity: [f32; 2],
}
