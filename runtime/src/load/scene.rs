//! Scenes: a scene with exactly the assets it uses, each loaded once, checked as a whole.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use super::error::{LoadError, ensure, non_negative, positive};
use super::field::{LoadedField, load_field_in};
use super::json::read_json;
use super::options::LoadOptions;
use super::plant::{LoadedPlant, load_plant_in};
use super::resolver::{Resolver, absolute, folder_of};
use crate::format::scene::{self as scene_format, Scene};
use crate::format::sdf::SdfPayload;

/// A scene's terrain and its fields.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadedTerrain {
    pub reference: scene_format::TerrainRef,
    /// The A8 field the runtime collides against.
    pub field: LoadedField,
    /// The float field, when the scene names one and it was asked for.
    pub float_field: Option<LoadedField>,
}

/// A scene with exactly the assets it uses, each loaded once.
#[derive(Debug, Clone)]
pub struct LoadedScene {
    pub path: PathBuf,
    pub scene: Scene,
    pub terrain: Option<LoadedTerrain>,
    /// One entry per distinct plant file, in order of first use.
    pub plants: Vec<Arc<LoadedPlant>>,
    /// For each of `scene.plants`, its index in `plants`.
    pub instance_plants: Vec<usize>,
    /// Every file read, in the order read.
    pub files_read: Vec<PathBuf>,
}

/// Loads a scene and only what it references. Every reference must stay below `root` (the build
/// folder); `None` means the scene's own folder.
pub fn load_scene(path: &Path, root: Option<&Path>, options: LoadOptions) -> Result<LoadedScene, LoadError> {
    let scene_folder = folder_of(path);
    let resolver = Resolver::new(root.unwrap_or(scene_folder))?;
    let path = &absolute(path)?;
    let mut files_read = vec![path.to_path_buf()];
    let scene: Scene = read_json(path, scene_format::SCENE_FORMAT, scene_format::SCENE_VERSION)?;
    validate_scene(path, &scene)?;
    let terrain = match &scene.terrain {
        None => None,
        Some(reference) => {
            let field_path = resolver.resolve(path, &reference.field)?;
            let field = load_field_in(&resolver, &field_path)?;
            files_read.extend([field_path.clone(), resolver.resolve(&field_path, &field.sidecar.file)?]);
            if !field.sidecar.payload.is_quantised() {
                return Err(LoadError::invalid(
                    &field_path,
                    "terrain.field must be an A8 field (dds-a8 or dds-a8-dx10); name the R32F one as float_field",
                ));
            }
            let float_field = match (&reference.float_field, options.float_terrain) {
                (Some(float_reference), true) => {
                    let float_path = resolver.resolve(path, float_reference)?;
                    let float = load_field_in(&resolver, &float_path)?;
                    files_read.extend([float_path.clone(), resolver.resolve(&float_path, &float.sidecar.file)?]);
                    if float.sidecar.payload != SdfPayload::DdsR32F {
                        return Err(LoadError::invalid(
                            &float_path,
                            "terrain.float_field must be an R32F field (dds-r32f)",
                        ));
                    }
                    if (float.sidecar.width, float.sidecar.height) != (field.sidecar.width, field.sidecar.height) {
                        return Err(LoadError::mismatch(
                            &field_path,
                            "the terrain size",
                            format!("{}x{}", field.sidecar.width, field.sidecar.height),
                            &float_path,
                            format!("{}x{}", float.sidecar.width, float.sidecar.height),
                        ));
                    }
                    Some(float)
                }
                _ => None,
            };
            Some(LoadedTerrain { reference: reference.clone(), field, float_field })
        }
    };
    let mut plants: Vec<Arc<LoadedPlant>> = Vec::new();
    let mut by_path: BTreeMap<PathBuf, usize> = BTreeMap::new();
    let mut instance_plants = Vec::with_capacity(scene.plants.len());
    for instance in &scene.plants {
        let plant_path = resolver.resolve(path, &instance.plant)?;
        let index = match by_path.get(&plant_path) {
            Some(&index) => index,
            None => {
                let plant = load_plant_in(&resolver, &plant_path, options, &mut files_read)?;
                plants.push(Arc::new(plant));
                by_path.insert(plant_path, plants.len() - 1);
                plants.len() - 1
            }
        };
        instance_plants.push(index);
    }
    // Silk attachments name plant segments: checked now that the plants are known.
    let segment_counts: Vec<usize> = instance_plants
        .iter()
        .map(|&index| {
            plants[index]
                .parts
                .iter()
                .flat_map(|part| &part.segments.branches)
                .map(|branch| branch.segments.len())
                .sum()
        })
        .collect();
    crate::sim::effects::validate(&scene, Some(&segment_counts))
        .map_err(|message| LoadError::invalid(path, message))?;
    Ok(LoadedScene { path: path.to_path_buf(), scene, terrain, plants, instance_plants, files_read })
}

fn validate_scene(path: &Path, scene: &Scene) -> Result<(), LoadError> {
    let finite = |values: &[f32; 2]| values.iter().all(|v| v.is_finite());
    ensure(path, finite(&scene.gravity), "gravity", format!("{:?}", scene.gravity), "finite")?;
    if let Some(wind) = &scene.wind {
        ensure(path, finite(&wind.velocity), "wind.velocity", format!("{:?}", wind.velocity), "finite")?;
        ensure(path, non_negative(wind.gust), "wind.gust", wind.gust, "a finite fraction >= 0")?;
        ensure(path, positive(wind.gust_period), "wind.gust_period", wind.gust_period, "a finite time > 0")?;
        ensure(path, non_negative(wind.drag), "wind.drag", wind.drag, "a finite rate >= 0 per second")?;
    }
    if let Some(terrain) = &scene.terrain {
        ensure(path, positive(terrain.texel_size), "terrain.texel_size", terrain.texel_size, "a finite number > 0")?;
        ensure(path, finite(&terrain.origin), "terrain.origin", format!("{:?}", terrain.origin), "finite")?;
    }
    for (index, instance) in scene.plants.iter().enumerate() {
        let what = |field: &str| format!("plants[{index}].{field}");
        ensure(path, finite(&instance.position), what("position"), format!("{:?}", instance.position), "finite")?;
        ensure(path, positive(instance.scale), what("scale"), instance.scale, "a finite number > 0")?;
        ensure(path, non_negative(instance.planted_at), what("planted_at"), instance.planted_at, "a finite time >= 0")?;
    }
    Ok(())
}
