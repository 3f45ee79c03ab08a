//! `scene`: what the runtime instantiates (`sprig_runtime::format::scene::Scene`), built to
//! `build-out/scenes/NAME.scene.json` with every reference relative to that file. Scenes are the build's
//! default targets: `sprig build` builds every scene's closure, `--scene NAME` one closure.
//!
//! ```toml
//! [scene.meadow]
//! gravity = [0.0, 9.81]                          # settings (folders may default them) ...
//! wind = { velocity = [3.0, 0.0], gust = 0.4, gust-period = 3.0, drag = 1.5 }
//! terrain = { field = "hills", texel-size = 1.0, origin = [0.0, 0.0] } # an sdf asset with "dds"
//! plants = [{ plant = "fern", position = [300.0, 600.0], scale = 1.0, planted-at = 0.0 }]
//! ```

use serde::{Deserialize, Serialize};
use sprig_runtime::format::scene::{
    self as format, PlantInstance, SCENE_FORMAT, SCENE_VERSION, Scene, TerrainRef, Wind,
};
use toml::Spanned;

use crate::graph::diagnostic::Diagnostic;
use crate::graph::kind::{AssetDecl, InputDecl, InputUse, Kind, Links, NodePlan, Output};
use crate::graph::paths::relative_from;
use crate::graph::stage::{ExtraReads, Stage, StageInputs, StageOutput};

/// Roles of an sdf asset's outputs that a scene's terrain uses.
pub const FIELD_ROLE: &str = "dds.json";
pub const FIELD_PAYLOAD_ROLE: &str = "dds";
pub const FLOAT_FIELD_ROLE: &str = "r32f.dds.json";
pub const FLOAT_FIELD_PAYLOAD_ROLE: &str = "r32f.dds";
use super::plant::PLANT_ROLE;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneEntry {
    pub terrain: Option<TerrainEntry>,
    #[serde(default)]
    pub plants: Vec<PlantEntry>,
    /// Silk, particles and picking, in the scene file's own spelling
    /// (`sprig_runtime::format::effects`), copied into the built scene.
    pub silk: Option<sprig_runtime::format::effects::SilkDesc>,
    pub particles: Option<sprig_runtime::format::effects::ParticlesDesc>,
    pub picking: Option<sprig_runtime::format::effects::PickingDesc>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct TerrainEntry {
    /// An sdf asset that builds a DDS A8 field (`formats` includes "dds").
    pub field: Spanned<String>,
    /// World units per texel of the field's level 0.
    #[serde(default = "one")]
    pub texel_size: Spanned<f32>,
    /// World position of the field's top-left corner.
    #[serde(default)]
    pub origin: [f32; 2],
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct PlantEntry {
    pub plant: Spanned<String>,
    /// Root position in world units.
    pub position: Spanned<[f32; 2]>,
    #[serde(default = "one")]
    pub scale: Spanned<f32>,
    /// Scene time at which the plant is planted, seconds.
    #[serde(default = "zero")]
    pub planted_at: Spanned<f32>,
}

fn one() -> Spanned<f32> {
    Spanned::new(0..0, 1.0)
}

fn zero() -> Spanned<f32> {
    Spanned::new(0..0, 0.0)
}

#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default, rename_all = "kebab-case")]
pub struct SceneSettings {
    /// World units per second squared; y is down, so gravity points to +y.
    pub gravity: [f32; 2],
    /// Wind over the plants; none is still air.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wind: Option<WindSettings>,
}

impl Default for SceneSettings {
    fn default() -> Self {
        Self { gravity: [0.0, 9.81], wind: None }
    }
}

/// [`Wind`] in manifest spelling.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct WindSettings {
    /// Mean velocity, world units per second.
    pub velocity: [f32; 2],
    /// Gust strength as a fraction of the mean velocity.
    #[serde(default)]
    pub gust: f32,
    /// Period of the main gust, seconds.
    #[serde(default = "gust_period")]
    pub gust_period: f32,
    /// Drag rate per unit mass, 1/s.
    pub drag: f32,
}

fn gust_period() -> f32 {
    3.0
}

#[derive(Debug)]
pub struct SceneKind;

impl Kind for SceneKind {
    const TABLE: &'static str = "scene";
    const DESCRIPTION: &'static str = "scene the runtime loads";
    const ENTRY_KEYS: &'static [&'static str] = &["terrain", "plants", "silk", "particles", "picking"];
    type Entry = SceneEntry;
    type Settings = SceneSettings;
    type Stage = SceneStage;

    fn validate(_entry: &SceneEntry, settings: &SceneSettings) -> Result<(), String> {
        if settings.gravity.iter().any(|g| !g.is_finite()) {
            return Err(format!("gravity {:?} must be finite", settings.gravity));
        }
        if let Some(wind) = &settings.wind {
            if wind.velocity.iter().any(|v| !v.is_finite()) || !wind.gust.is_finite() {
                return Err(format!("wind velocity {:?} and gust {} must be finite", wind.velocity, wind.gust));
            }
            if !(wind.gust_period > 0.0 && wind.gust_period.is_finite()) {
                return Err(format!("wind gust-period {} must be a positive number of seconds", wind.gust_period));
            }
            if !(wind.drag >= 0.0 && wind.drag.is_finite()) {
                return Err(format!("wind drag {} must be a finite rate >= 0", wind.drag));
            }
        }
        Ok(())
    }

    fn outputs(asset: &AssetDecl<'_, Self>) -> Vec<Output> {
        vec![Output { role: "scene", path: format::scene_file(asset.name) }]
    }

    fn node(asset: &AssetDecl<'_, Self>, links: &Links<'_>) -> Result<NodePlan<Scene>, Diagnostic> {
        let own = links.own_output(0);
        let mut inputs = Vec::new();
        let key_only = |path: &crate::graph::paths::ProjectPath, span| InputDecl {
            path: path.clone(),
            use_: InputUse::KeyOnly,
            span: Some(span),
        };
        let terrain = match &asset.entry.terrain {
            None => None,
            Some(terrain) => {
                let field = links.asset(&terrain.field, &["sdf"])?;
                let sidecar = field.output(FIELD_ROLE).ok_or_else(|| {
                    asset.error_at(
                        &terrain.field,
                        format!("terrain '{}' builds no DDS field; add \"dds\" to its formats", field.name),
                    )
                })?;
                inputs.push(key_only(sidecar, terrain.field.span()));
                if let Some(payload) = field.output(FIELD_PAYLOAD_ROLE) {
                    inputs.push(key_only(payload, terrain.field.span()));
                }
                let float_field = field.output(FLOAT_FIELD_ROLE).map(|path| {
                    inputs.push(key_only(path, terrain.field.span()));
                    relative_from(own, path)
                });
                if let Some(payload) = field.output(FLOAT_FIELD_PAYLOAD_ROLE) {
                    inputs.push(key_only(payload, terrain.field.span()));
                }
                let texel_size = *terrain.texel_size.get_ref();
                if !(texel_size > 0.0 && texel_size.is_finite()) {
                    return Err(asset
                        .error_at(&terrain.texel_size, format!("texel-size {texel_size} must be a positive number")));
                }
                if terrain.origin.iter().any(|v| !v.is_finite()) {
                    return Err(
                        asset.error_at(&terrain.field, format!("terrain origin {:?} must be finite", terrain.origin))
                    );
                }
                Some(TerrainRef { field: relative_from(own, sidecar), float_field, texel_size, origin: terrain.origin })
            }
        };
        let mut plants = Vec::new();
        for entry in &asset.entry.plants {
            let plant = links.asset(&entry.plant, &["plant"])?;
            let path = plant
                .output(PLANT_ROLE)
                .ok_or_else(|| asset.error_at(&entry.plant, "that plant builds no assembly"))?;
            let position = *entry.position.get_ref();
            if position.iter().any(|v| !v.is_finite()) {
                return Err(asset.error_at(&entry.position, format!("position {position:?} must be finite")));
            }
            let scale = *entry.scale.get_ref();
            if !(scale > 0.0 && scale.is_finite()) {
                return Err(asset.error_at(&entry.scale, format!("scale {scale} must be a positive number")));
            }
            let planted_at = *entry.planted_at.get_ref();
            if !(planted_at >= 0.0 && planted_at.is_finite()) {
                return Err(asset.error_at(&entry.planted_at, format!("planted-at {planted_at} must be a time >= 0")));
            }
            inputs.push(key_only(path, entry.plant.span()));
            plants.push(PlantInstance { plant: relative_from(own, path), position, scale, planted_at });
        }
        let scene = Scene {
            format: SCENE_FORMAT.into(),
            format_version: SCENE_VERSION,
            name: asset.name.to_owned(),
            gravity: asset.settings.gravity,
            wind: asset.settings.wind.as_ref().map(|wind| Wind {
                velocity: wind.velocity,
                gust: wind.gust,
                gust_period: wind.gust_period,
                drag: wind.drag,
            }),
            terrain,
            plants,
            silk: asset.entry.silk.clone(),
            particles: asset.entry.particles.clone(),
            picking: asset.entry.picking.clone(),
        };
        sprig_runtime::sim::effects::validate(&scene, None).map_err(|message| asset.error(message))?;
        Ok(NodePlan { params: scene, inputs })
    }
}

#[derive(Debug)]
pub struct SceneStage;

impl Stage for SceneStage {
    const NAME: &'static str = "scene";
    /// Follows the runtime's scene format version.
    const FORMAT_VERSION: u32 = SCENE_VERSION;
    type Params = Scene;

    fn run(scene: &Scene, _inputs: &StageInputs<'_>, _reads: &mut dyn ExtraReads) -> anyhow::Result<StageOutput> {
        let mut bytes = serde_json::to_vec_pretty(scene)?;
        bytes.push(b'\n');
        Ok(StageOutput::files(vec![bytes]))
    }
}
