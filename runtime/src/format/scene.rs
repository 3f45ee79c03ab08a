//! A built scene: what the runtime instantiates. Only the subsystems a scene names are created,
//! loaded and stepped ("leave out what a given scene does not need").
//!
//! Layout: a scene named `N` is written to `build-out/scenes/N.scene.json`. Paths inside it (and
//! inside the files it references) are relative to the folder of the file holding them; they may
//! use `..` but never leave `build-out/` (the loader refuses them).
//!
//! Units: world units are terrain texels times `texel_size`; plant part pixels become world units
//! through the part scale and the instance scale. Time in seconds. y points down, so gravity is
//! usually `[0, +g]`.

use serde::{Deserialize, Serialize};

pub const SCENE_FORMAT: &str = "sprig-scene";
/// Bumped whenever the meaning or layout of a scene changes.
pub const SCENE_VERSION: u32 = 1;
/// Where a scene named `name` lives, relative to the build folder.
pub fn scene_file(name: &str) -> String {
    format!("scenes/{name}.scene.json")
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    pub format: String,
    pub format_version: u32,
    pub name: String,
    /// Gravity in world units per second squared (y down, so usually positive y).
    pub gravity: [f32; 2],
    /// Wind blowing over the plants; none means still air.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wind: Option<Wind>,
    /// Terrain distance field, if the scene has terrain.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub terrain: Option<TerrainRef>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub plants: Vec<PlantInstance>,
    /// Silk threads hanging from plants and terrain (see [`super::effects`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub silk: Option<super::effects::SilkDesc>,
    /// The particle system, with its coins and prefetch queries.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub particles: Option<super::effects::ParticlesDesc>,
    /// The picking buffer and the points picked every step.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub picking: Option<super::effects::PickingDesc>,
}

/// Wind: a mean velocity with gusts that travel with it. Each segment feels the drag
/// `mass * drag * (wind(t, x) - v)`, where `wind(t, x) = velocity * (1 + gust * g(t - x / |velocity|))`
/// and `g` is a fixed sum of two sines of period `gust_period` and `gust_period / 2.37`, in [-1, 1].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Wind {
    /// Mean wind velocity, world units per second.
    pub velocity: [f32; 2],
    /// Gust strength as a fraction of the mean velocity (0 = steady).
    #[serde(default)]
    pub gust: f32,
    /// Period of the main gust, seconds.
    #[serde(default = "default_gust_period")]
    pub gust_period: f32,
    /// Drag rate per unit mass, 1/s: how fast a segment comes to move with the air.
    pub drag: f32,
}

fn default_gust_period() -> f32 {
    3.0
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TerrainRef {
    /// Sidecar of the A8 field the runtime collides against.
    pub field: String,
    /// Sidecar of the lossless R32F field, used by the check to measure what 8 bits cost.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub float_field: Option<String>,
    /// World units per texel of level 0.
    pub texel_size: f32,
    /// World position of the field's top-left corner.
    #[serde(default)]
    pub origin: [f32; 2],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantInstance {
    /// Plant assembly file.
    pub plant: String,
    /// Root position in world units.
    pub position: [f32; 2],
    /// Uniform scale.
    pub scale: f32,
    /// Scene time at which the plant is planted: its segments' growth start times count from here.
    #[serde(default)]
    pub planted_at: f32,
}
