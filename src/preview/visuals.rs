//! The renderer's pictures on each card (`super::render`): a plant's rest pose and its animation
//! (growing from nothing, then swaying in gusty wind), a scene's animation at its own settings and
//! its terrain at several zooms. Encoded by the renderer, written here.

use anyhow::Result;
use sprig_runtime::load::{self, LoadOptions};

use super::cards::{Card, Folders, picture_from_bytes};
use super::catalog::{Item, ItemKind};
use super::render::{self, PhaseTimes, PlantOptions, SceneOptions};

/// Milliseconds the renderer spent, by phase.
#[derive(Debug, Default, Clone, Copy)]
pub struct Spent {
    pub simulate_ms: f64,
    pub render_ms: f64,
    pub encode_ms: f64,
}

impl From<&PhaseTimes> for Spent {
    fn from(times: &PhaseTimes) -> Self {
        Self { simulate_ms: times.simulate_ms, render_ms: times.draw_ms, encode_ms: times.encode_ms }
    }
}

const OPTIONS: LoadOptions = LoadOptions { strip_textures: true, float_terrain: false };

/// Adds the renderer's pictures of `item` to its card (parts have none: their card shows the
/// trace overlay).
pub fn draw(folders: &Folders, item: &Item, card: &mut Card) -> Result<Spent> {
    match item.kind {
        ItemKind::Part => Ok(Spent::default()),
        ItemKind::Plant => {
            let path = folders.build_out.join(format!("plants/{}.plant.json", item.name));
            if !path.is_file() {
                return Ok(Spent::default());
            }
            let plant = load::load_plant_under(&path, &folders.build_out, OPTIONS)?;
            let images = render::render_plant(&plant, &PlantOptions::default())?;
            let name = &item.name;
            card.pictures.push(picture_from_bytes(
                folders,
                &images.rest_png,
                &format!("plants/{name}.rest.png"),
                "rest pose",
                false,
            )?);
            let label = format!(
                "grows ({:.1} s), then sways in the wind: {} frames at {:.0} fps",
                images.growth_seconds,
                images.frame_count,
                1.0 / images.frame_delay.seconds()
            );
            card.pictures.push(picture_from_bytes(
                folders,
                &images.animation_png,
                &format!("plants/{name}.animation.png"),
                &label,
                true,
            )?);
            Ok(Spent::from(&images.times))
        }
        ItemKind::Scene => {
            let path = folders.build_out.join(sprig_runtime::format::scene::scene_file(&item.name));
            if !path.is_file() {
                return Ok(Spent::default());
            }
            let scene = load::load_scene(&path, Some(&folders.build_out), OPTIONS)?;
            let images = render::render_scene(&scene, &SceneOptions::default())?;
            let name = &item.name;
            let label = format!(
                "the scene running: {} frames at {:.0} fps",
                images.frame_count,
                1.0 / images.frame_delay.seconds()
            );
            card.pictures.push(picture_from_bytes(
                folders,
                &images.animation_png,
                &format!("scenes/{name}.animation.png"),
                &label,
                true,
            )?);
            if let Some(zooms) = &images.terrain_zooms_png {
                card.pictures.push(picture_from_bytes(
                    folders,
                    zooms,
                    &format!("scenes/{name}.terrain-zooms.png"),
                    "terrain at x1, x4, x16, x64: distance field (top) against the binary mask (bottom)",
                    false,
                )?);
            }
            Ok(Spent::from(&images.times))
        }
    }
}
