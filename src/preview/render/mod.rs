//! The preview's software renderer: loaded runtime data in, pixels and encoded PNG / APNG bytes
//! out. Pure: no file IO, deterministic (every parallel phase writes disjoint pixels in a fixed
//! order, so the same inputs give the same bytes on any thread count).
//!
//! It draws in the runtime's conventions (world units, y down, texel centres at +0.5) with the
//! runtime's own simulation and skinning, so what it shows is what the game would:
//!
//! - `canvas`: the premultiplied float canvas, its bands of parallel work, the [`Camera`];
//! - `raster`: textured triangles under the top-left fill rule, antialiased discs, lines, text;
//! - `terrain`: distance-field terrain with the zoom-dependent antialiasing width
//!   (docs/techniques.md §1.2-§1.3) and the still of several zooms;
//! - `plant`: skin meshes textured with their straightened strips;
//! - `scene`: a whole world's frame (terrain, plants, silk, particles, coins, queries, picking);
//! - `apng`: PNG and APNG encoding.
//!
//! [`render_plant`] and [`render_scene`] are the entry points of `sprig preview`.

mod apng;
mod canvas;
mod plant;
mod raster;
mod scene;
mod terrain;

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use glam::Vec2;
use rayon::prelude::*;
use sprig_runtime::format::scene::{PlantInstance, Wind};
use sprig_runtime::load::{LoadedPlant, LoadedScene};
use sprig_runtime::sim::plant::PlantModel;
use sprig_runtime::sim::plants::Plants;
use sprig_runtime::sim::skin::SkinMesh;
use sprig_runtime::sim::{Environment, WindField};
use sprig_runtime::world::{World, WorldSettings};

pub use apng::{Channels, FrameDelay, encode_apng, encode_png};
pub use canvas::{Camera, Canvas, straight_rgba8};
pub use plant::{EDGE_TEXELS, PlantArt};
pub use scene::{SceneArt, frame as scene_frame, scene_bounds};
pub use terrain::{ZOOMS as TERRAIN_ZOOMS, zoom_still as terrain_zoom_still};

/// Why a preview could not be rendered.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error("{}: the strip texture was not loaded (load the plant with strip_textures)", part.display())]
    MissingStrip { part: PathBuf },
    #[error("{}: the strip texture is not RGBA8", part.display())]
    StripLayout { part: PathBuf },
    #[error("{}: {message}", path.display())]
    Scene { path: PathBuf, message: String },
    #[error("preview options: {0}")]
    Options(String),
    #[error("encoding the preview: {0}")]
    Encode(String),
}

/// Wall time of each phase of one render, milliseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct PhaseTimes {
    /// Stepping the runtime's simulation (growth, dynamics, skinning, effects).
    pub simulate_ms: f64,
    /// Rasterising every frame and still.
    pub draw_ms: f64,
    /// PNG / APNG encoding.
    pub encode_ms: f64,
}

impl PhaseTimes {
    pub fn total_ms(&self) -> f64 {
        self.simulate_ms + self.draw_ms + self.encode_ms
    }
}

fn milliseconds(since: Instant) -> f64 {
    since.elapsed().as_secs_f64() * 1e3
}

/// How a plant's preview is rendered.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantOptions {
    /// Canvas size of the still and of every frame, pixels.
    pub width: u32,
    pub height: u32,
    /// Frames per second of the animation (the simulation steps at 60 Hz regardless).
    pub fps: u32,
    /// Growth is shown until every segment is within e^-5 of its length, at most this long.
    pub max_growth_seconds: f32,
    /// Then the plant sways in `wind` for this long.
    pub sway_seconds: f32,
    /// World units per second squared, y down (the samples use 98.1: a part pixel as a decimetre).
    pub gravity: [f32; 2],
    pub wind: Wind,
}

impl Default for PlantOptions {
    fn default() -> Self {
        Self {
            width: 320,
            height: 320,
            fps: 30,
            max_growth_seconds: 6.0,
            sway_seconds: 3.0,
            gravity: [0.0, 98.1],
            wind: Wind { velocity: [30.0, 0.0], gust: 0.4, gust_period: 3.0, drag: 1.5 },
        }
    }
}

/// A plant's preview: the rest-pose still and the grow-then-sway animation.
#[derive(Debug, Clone)]
pub struct PlantImages {
    /// PNG, RGBA, transparent background.
    pub rest_png: Vec<u8>,
    /// APNG, RGBA, looping: growth from nothing, then gusty wind.
    pub animation_png: Vec<u8>,
    pub width: u32,
    pub height: u32,
    pub frame_count: u32,
    pub frame_delay: FrameDelay,
    /// Seconds of the animation spent growing (the wind starts after).
    pub growth_seconds: f64,
    pub times: PhaseTimes,
}

/// Segments count as grown, for the animation's length, this many time constants after they
/// start (e^-5: under 1 % short).
const GROWTH_TIME_CONSTANTS: f64 = 5.0;

/// How long the model takes to grow to within e^-5 of every length.
pub fn growth_seconds(model: &PlantModel) -> f64 {
    model
        .segments
        .iter()
        .map(|segment| segment.growth_start.max(0.0) + GROWTH_TIME_CONSTANTS * segment.growth_tau)
        .fold(0.0, f64::max)
}

/// The plant placed at the world origin at its own scale, planted at time 0.
fn own_instance() -> PlantInstance {
    PlantInstance { plant: String::new(), position: [0.0, 0.0], scale: 1.0, planted_at: 0.0 }
}

/// The fully grown rest pose of `plant` placed by `instance`: its skin.
pub fn rest_skin(plant: &LoadedPlant, instance: &PlantInstance) -> SkinMesh {
    let model = Arc::new(plant.model(instance));
    let grown = model.growth_complete_at();
    let mut plants = Plants::new(vec![model], grown, true);
    plants.skins.pop().unwrap_or_default()
}

/// Draws skins over a transparent canvas.
pub fn draw_skins(skins: &[&SkinMesh], art: &PlantArt, camera: &Camera) -> Canvas {
    let mut canvas = Canvas::new(camera.width, camera.height);
    canvas.par_bands().for_each(|mut band| {
        for skin in skins {
            plant::draw(&mut band, skin, art, camera);
        }
    });
    canvas
}

fn check_size(width: u32, height: u32, fps: u32) -> Result<(), RenderError> {
    if width == 0 || height == 0 || u64::from(width) * u64::from(height) > 64 << 20 {
        return Err(RenderError::Options(format!("a {width}x{height} canvas is out of range (1 .. 64 M pixels)")));
    }
    if !(1..=240).contains(&fps) {
        return Err(RenderError::Options(format!("{fps} frames per second is out of range (1 ..= 240)")));
    }
    Ok(())
}

/// A plant's rest still and animation. Growth follows the runtime (each segment's exponential
/// chase from its depth-map start time); the wind starts when growth is done.
pub fn render_plant(plant: &LoadedPlant, options: &PlantOptions) -> Result<PlantImages, RenderError> {
    check_size(options.width, options.height, options.fps)?;
    let seconds = [options.max_growth_seconds, options.sway_seconds];
    if !seconds.iter().all(|s| s.is_finite() && *s >= 0.0 && *s <= 600.0) {
        return Err(RenderError::Options(format!("durations {seconds:?} must be 0 to 600 seconds")));
    }
    let art = PlantArt::new(plant)?;
    let simulate = Instant::now();
    let model = Arc::new(plant.model(&own_instance()));
    let growth = growth_seconds(&model).min(f64::from(options.max_growth_seconds));
    let rest = rest_skin(plant, &own_instance());
    let fps = f64::from(options.fps);
    let frame_count = (((growth + f64::from(options.sway_seconds)) * fps).ceil() as usize).max(1);
    let mut world =
        World::new(WorldSettings::default(), Environment::still(Vec2::from(options.gravity))).with_plants(vec![model]);
    let mut skins = Vec::with_capacity(frame_count);
    for frame in 0..frame_count {
        let time = frame as f64 / fps;
        if time >= growth && world.environment.wind.is_none() {
            world.environment.wind = Some(WindField::from_scene(&options.wind));
        }
        // Steps whose end is at or before the frame's time (a millionth of a step of slack for
        // the rounding of frame times).
        while (world.steps() + 1) as f64 * world.settings.step.step <= time + 1e-6 * world.settings.step.step {
            world.step();
        }
        skins.push(world.plants.as_ref().and_then(|plants| plants.skins.first()).cloned().unwrap_or_default());
    }
    let simulate_ms = milliseconds(simulate);

    let draw = Instant::now();
    let margin = 4.0;
    let (width, height) = (options.width, options.height);
    let whole = plant::bounds(skins.iter().chain([&rest])).unwrap_or((Vec2::ZERO, Vec2::ONE));
    let camera = Camera::fit(whole.0, whole.1, width, height, margin);
    let rest_bounds = plant::bounds([&rest]).unwrap_or(whole);
    let rest_camera = Camera::fit(rest_bounds.0, rest_bounds.1, width, height, margin);
    let rest_canvas = draw_skins(&[&rest], &art, &rest_camera);
    let frames: Vec<Canvas> = skins.par_iter().map(|skin| draw_skins(&[skin], &art, &camera)).collect();
    let draw_ms = milliseconds(draw);

    let encode = Instant::now();
    let frame_delay = FrameDelay::per_second(options.fps);
    let rest_png = encode_png(&rest_canvas, Channels::Rgba)?;
    let animation_png = encode_apng(&frames, frame_delay, Channels::Rgba)?;
    let encode_ms = milliseconds(encode);
    Ok(PlantImages {
        rest_png,
        animation_png,
        width,
        height,
        frame_count: frames.len() as u32,
        frame_delay,
        growth_seconds: growth,
        times: PhaseTimes { simulate_ms, draw_ms, encode_ms },
    })
}

/// How a scene's preview is rendered.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneOptions {
    /// Width of the animation; its height follows the scene's aspect unless given.
    pub width: u32,
    pub height: Option<u32>,
    pub fps: u32,
    pub seconds: f32,
    /// Size of each square panel of the terrain zoom still, pixels.
    pub zoom_panel: u32,
}

impl Default for SceneOptions {
    fn default() -> Self {
        Self { width: 1024, height: None, fps: 20, seconds: 5.0, zoom_panel: 192 }
    }
}

/// A scene's preview.
#[derive(Debug, Clone)]
pub struct SceneImages {
    /// APNG, RGB: the scene running at its own settings from time 0.
    pub animation_png: Vec<u8>,
    /// PNG: the terrain at each of [`TERRAIN_ZOOMS`], field above, binary image below; `None`
    /// without terrain.
    pub terrain_zooms_png: Option<Vec<u8>>,
    pub width: u32,
    pub height: u32,
    pub frame_count: u32,
    pub frame_delay: FrameDelay,
    pub times: PhaseTimes,
}

/// The camera that shows a scene's world whole at `width` (and `height`, else its aspect).
pub fn scene_camera(world: &World, width: u32, height: Option<u32>) -> Camera {
    let (min, max) = scene_bounds(world);
    let size = (max - min).max(Vec2::splat(1e-3));
    let height = height.unwrap_or_else(|| ((width as f32 * size.y / size.x).round() as u32).clamp(1, 8 * width.max(1)));
    Camera::fit(min, max, width, height, 0.0)
}

/// A scene's animation and its terrain zoom still. The scene runs at its own settings through
/// `World::from_scene` at the world's default 60 Hz step.
pub fn render_scene(scene: &LoadedScene, options: &SceneOptions) -> Result<SceneImages, RenderError> {
    check_size(options.width, options.height.unwrap_or(1), options.fps)?;
    if !(options.seconds.is_finite() && options.seconds >= 0.0 && options.seconds <= 600.0) {
        return Err(RenderError::Options(format!("{} seconds must be 0 to 600", options.seconds)));
    }
    let art = SceneArt::new(scene)?;
    let mut world = World::from_scene(scene, WorldSettings::default());
    if !world.build_errors.is_empty() {
        return Err(RenderError::Scene { path: scene.path.clone(), message: world.build_errors.join("; ") });
    }
    let camera = scene_camera(&world, options.width, options.height);
    check_size(camera.width, camera.height, options.fps)?;
    let fps = f64::from(options.fps);
    let frame_count = ((f64::from(options.seconds) * fps).ceil() as usize).max(1);
    let (mut simulate_ms, mut draw_ms) = (0.0, 0.0);
    let mut frames = Vec::with_capacity(frame_count);
    for frame in 0..frame_count {
        let time = frame as f64 / fps;
        let simulate = Instant::now();
        while (world.steps() + 1) as f64 * world.settings.step.step <= time + 1e-6 * world.settings.step.step {
            world.step();
        }
        simulate_ms += milliseconds(simulate);
        let draw = Instant::now();
        frames.push(scene_frame(&world, &art, &camera));
        draw_ms += milliseconds(draw);
    }
    let draw = Instant::now();
    let zooms = world.terrain.as_ref().map(|terrain| terrain_zoom_still(terrain, options.zoom_panel));
    draw_ms += milliseconds(draw);
    let encode = Instant::now();
    let frame_delay = FrameDelay::per_second(options.fps);
    let animation_png = encode_apng(&frames, frame_delay, Channels::Rgb)?;
    let terrain_zooms_png = zooms.map(|canvas| encode_png(&canvas, Channels::Rgb)).transpose()?;
    let encode_ms = milliseconds(encode);
    Ok(SceneImages {
        animation_png,
        terrain_zooms_png,
        width: camera.width,
        height: camera.height,
        frame_count: frames.len() as u32,
        frame_delay,
        times: PhaseTimes { simulate_ms, draw_ms, encode_ms },
    })
}
