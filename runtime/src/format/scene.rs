//! A built scene: what the runtime instantiates. Only the subsystems a scene names are created,
//! loaded and stepped ("leave out what a given scene does not need").
//!
//! Paths are relative to the scene file's folder and never leave `build-out/`.

use serde::{Deserialize, Serialize};

pub const SCENE_FORMAT: &str = "sprig-scene";
/// Bumped whenever the meaning or layout of a scene changes.
pub const SCENE_VERSION: u32 = 1;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    pub format: String,
    pub format_version: u32,
    pub name: String,
    /// Gravity in world units per second squared (y down, so usually positive y).
    pub gravity: [f32; 2],
    /// Terrain distance field, if the scene has terrain.
    pub terrain: Option<TerrainRef>,
    #[serde(default)]
    pub plants: Vec<PlantInstance>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TerrainRef {
    /// Sidecar of the A8 field the runtime collides against.
    pub field: String,
    /// Sidecar of the lossless R32F field, used by the check to measure what 8 bits cost.
    pub float_field: Option<String>,
    /// World units per texel of level 0.
    pub texel_size: f32,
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
}
