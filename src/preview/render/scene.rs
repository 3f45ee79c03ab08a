//! One frame of a running world: sky, terrain, plants, silk, particles and coins, the prefetch
//! query boxes and the picked points, in that order.

use glam::Vec2;
use rayon::prelude::*;
use sprig_runtime::load::LoadedScene;
use sprig_runtime::world::World;

use super::RenderError;
use super::canvas::{Band, Camera, Canvas, rgb};
use super::plant::{self, PlantArt};
use super::{raster, terrain};

const SKY_TOP: [f32; 4] = rgb(120, 172, 222);
const SKY_BOTTOM: [f32; 4] = rgb(214, 232, 244);
const SILK: [f32; 4] = [0.92, 0.92, 0.96, 0.9];
const DUST: [f32; 4] = [0.55, 0.5, 0.42, 0.55];
const COIN: [f32; 4] = rgb(250, 200, 40);
const COIN_RIM: [f32; 4] = rgb(150, 100, 10);
const QUERY: [f32; 4] = [0.9, 0.2, 0.6, 0.8];
const PICK_EMPTY: [f32; 4] = rgb(90, 90, 90);
const PICK_TERRAIN: [f32; 4] = rgb(120, 80, 30);
const PICK_OBJECT: [f32; 4] = rgb(230, 40, 40);

/// What a scene's frames are drawn with that the world does not hold: each plant instance's
/// strips.
#[derive(Debug, Clone)]
pub struct SceneArt {
    /// One per entry of `LoadedScene::plants`.
    plants: Vec<PlantArt>,
    /// For each plant instance, its index in `plants`.
    instances: Vec<usize>,
}

impl SceneArt {
    pub fn new(scene: &LoadedScene) -> Result<Self, RenderError> {
        let plants = scene.plants.iter().map(|plant| PlantArt::new(plant)).collect::<Result<_, _>>()?;
        Ok(Self { plants, instances: scene.instance_plants.clone() })
    }

    fn for_instance(&self, instance: usize) -> Option<&PlantArt> {
        self.plants.get(*self.instances.get(instance)?)
    }
}

/// The world box a scene's frames show: the terrain, else the particle domain, else the plants.
pub fn scene_bounds(world: &World) -> (Vec2, Vec2) {
    if let Some(terrain) = &world.terrain {
        let size = Vec2::new(terrain.field.width() as f32, terrain.field.height() as f32) * terrain.texel_size;
        return (terrain.origin, terrain.origin + size);
    }
    if let Some(particles) = &world.particles {
        let settings = particles.system.settings();
        return (settings.domain_min, settings.domain_max);
    }
    world.plants.as_ref().and_then(|plants| plant::bounds(&plants.skins)).unwrap_or((Vec2::ZERO, Vec2::splat(1.0)))
}

/// Draws the world as it stands into a new opaque canvas.
pub fn frame(world: &World, art: &SceneArt, camera: &Camera) -> Canvas {
    let mut canvas = Canvas::new(camera.width, camera.height);
    let particles = world.particles.as_ref().map(|particles| particles.system.front());
    let silk: Vec<Vec<Vec2>> = world
        .silk
        .as_ref()
        .map(|silk| {
            (0..silk.system.chain_count())
                .map(|chain| silk.system.positions(chain).iter().map(|p| camera.to_pixels(p.as_vec2())).collect())
                .collect()
        })
        .unwrap_or_default();
    let height = camera.height.max(1) as f32;
    canvas.par_bands().for_each(|mut band| {
        sky(&mut band, height);
        if let Some(terrain) = &world.terrain {
            terrain::draw(&mut band, terrain, camera);
        }
        if let Some(plants) = &world.plants {
            for (instance, skin) in plants.skins.iter().enumerate() {
                if let Some(art) = art.for_instance(instance) {
                    plant::draw(&mut band, skin, art, camera);
                }
            }
        }
        let pixel_width = (0.6 * camera.zoom).clamp(1.0, 3.0);
        for thread in &silk {
            raster::polyline(&mut band, thread, pixel_width, SILK);
        }
        if let Some(front) = particles {
            for index in 0..front.len() {
                let centre = camera.to_pixels(front.position(index));
                let radius = (front.radius(index) * camera.zoom).max(0.5);
                if front.coin(index) {
                    raster::disc(&mut band, centre, radius + 1.0, COIN_RIM);
                    raster::disc(&mut band, centre, radius, COIN);
                } else {
                    raster::disc(&mut band, centre, radius, DUST);
                }
            }
        }
        if let Some(particles) = &world.particles {
            for region in particles.query_regions(world.time()) {
                raster::rectangle_outline(&mut band, camera.to_pixels(region.min), camera.to_pixels(region.max), QUERY);
            }
        }
        if let Some(picking) = &world.picking {
            for (index, point) in picking.points_at(world.time()).into_iter().enumerate() {
                let id = picking.picked.get(index).copied().unwrap_or(0);
                let colour = match id {
                    0 => PICK_EMPTY,
                    1 if world.terrain.is_some() => PICK_TERRAIN,
                    _ => PICK_OBJECT,
                };
                let centre = camera.to_pixels(point);
                raster::disc(&mut band, centre, 5.0, colour);
                raster::disc(&mut band, centre, 2.5, rgb(255, 255, 255));
                raster::text(
                    &mut band,
                    centre.x as i64 + 7,
                    centre.y as i64 - 4,
                    &picking.desc.points[index].name,
                    1,
                    colour,
                );
            }
        }
    });
    canvas
}

fn sky(band: &mut Band, height: f32) {
    let width = band.width as usize;
    for row in 0..band.rows() as usize {
        let t = ((band.top as usize + row) as f32 + 0.5) / height;
        let colour = [0, 1, 2, 3].map(|c| SKY_TOP[c] + (SKY_BOTTOM[c] - SKY_TOP[c]) * t);
        band.pixels[row * width..][..width].fill(colour);
    }
}
