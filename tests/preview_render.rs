//! The preview renderer on a small project built through the real pipeline (a synthetic twig and
//! leaf assembled into a bush, a disc of ground, silk, dust, coins and a picked point): golden
//! images, the rest pose against the painting, the animations' frames and delays as an
//! independent decoder reads them, and the same bytes on one and two threads.
//!
//! Goldens live in `tests/data/goldens/preview/`; after an intended change regenerate them with
//! `SPRIG_BLESS=1 cargo test --test preview_render` and say why in the commit.

mod graph_support;
mod support;

use std::path::{Path, PathBuf};

use glam::Vec2;
use graph_support::{Project, disc_tga};
use sprig::preview::render::{
    Camera, PlantArt, PlantImages, PlantOptions, SceneImages, SceneOptions, draw_skins, render_plant, render_scene,
    rest_skin,
};
use sprig::trace::raster::Raster;
use sprig::trace::synthetic::{KnownCurve, StripTexture};
use sprig_runtime::format::scene::PlantInstance;
use sprig_runtime::load::{LoadOptions, LoadedPlant, LoadedScene, load_plant_under, load_scene};

fn arc_part(project: &Project, name: &str, bend: f64, radius: f64, width: f64, seed: u64) {
    let curve = KnownCurve::arc([0.0, 0.0], bend, radius, 90.0, 1.0);
    let (painting, trace) =
        support::painted_part(curve, width, 0.6 * width, StripTexture::bark(seed, [0.45, 0.32, 0.2]));
    project.write(&format!("plants/{name}.tga"), &painting);
    project.write(&format!("plants/{name}.json"), trace.as_bytes());
}

const PLANTS: &str = r#"
[defaults.plant-part]
max_segment_length = 10.0

[plant-part.twig]
painting = "twig.tga"
trace = "twig.json"

[plant-part.leaf]
painting = "leaf.tga"
trace = "leaf.json"

[plant.lone]
parts = [{ name = "twig" }]

[plant.bush]
parts = [
  { name = "twig" },
  { name = "leaf", scale = 0.5, attach = { part = "twig", branch = "main", segment = 4, at = 0.5, angle_degrees = 30.0 } },
]
"#;

const SCENE: &str = r#"
[sdf.ground]
source = "masks/ground.tga"
spread = 4

[scene.garden]
gravity = [0.0, 40.0]
wind = { velocity = [20.0, 0.0], gust = 0.4, drag = 1.5 }
terrain = { field = "ground" }
plants = [{ plant = "bush", position = [40.0, 44.0] }]

[scene.garden.silk]
threads = [
    { name = "over-the-ground", from = { terrain = { position = [14.0, 52.0] } }, to = { terrain = { position = [84.0, 53.0] } }, length = 80.0, links = 12, mass = 0.02 },
    { name = "from-the-twig", from = { plant = { instance = 0, segment = 6, at = 1.0 } }, length = 14.0, links = 6, mass = 0.005 },
]

[scene.garden.particles]
domain = [0.0, 0.0, 96.0, 64.0]
repulsion_stiffness = 800.0
contact_damping = 6.0
max_speed = 100.0
capacity = 2000
emitters = [
    { name = "dust", position = [48.0, 4.0], spread = 40.0, rate = 60.0, velocity = [0.0, 5.0], radius = [0.6, 1.0], mass = 1.0, lifetime = [1.0, 2.0], seed = 1 },
    { name = "coins", position = [30.0, 10.0], spread = 8.0, burst = 6, radius = [1.5, 1.5], mass = 2.0, coin = true, seed = 2 },
]
queries = [{ name = "collector", min = [20.0, 30.0], max = [34.0, 42.0], velocity = [4.0, 0.0] }]

[scene.garden.picking]
texel_size = 2.0
window_radius = 3
points = [{ name = "cursor", position = [48.0, 38.0] }]
"#;

/// The project, built once per test.
fn garden() -> Project {
    let project = Project::empty();
    arc_part(&project, "twig", -0.2, 80.0, 9.0, 5);
    arc_part(&project, "leaf", 0.5, 30.0, 12.0, 9);
    project.write("plants/sprig.toml", PLANTS.as_bytes());
    project.write("masks/ground.tga", &disc_tga(96, 64, (48.0, 110.0), 60.0));
    project.write("sprig.toml", SCENE.as_bytes());
    project.ok(&["build", "--all"]);
    project
}

const WITH_STRIPS: LoadOptions = LoadOptions { strip_textures: true, float_terrain: false };

fn plant(project: &Project, name: &str) -> LoadedPlant {
    let build_out = project.root().join("build-out");
    load_plant_under(&project.out(&format!("plants/{name}.plant.json")), &build_out, WITH_STRIPS).expect("plant loads")
}

fn scene(project: &Project) -> LoadedScene {
    let build_out = project.root().join("build-out");
    load_scene(&project.out("scenes/garden.scene.json"), Some(&build_out), WITH_STRIPS).expect("scene loads")
}

fn small_plant_options() -> PlantOptions {
    PlantOptions {
        width: 96,
        height: 96,
        fps: 8,
        max_growth_seconds: 2.5,
        sway_seconds: 1.0,
        ..PlantOptions::default()
    }
}

fn small_scene_options() -> SceneOptions {
    SceneOptions { width: 192, height: None, fps: 8, seconds: 1.5, zoom_panel: 64 }
}

/// Every frame of an animated PNG as RGBA8, with its delay, read by the `png` crate's decoder;
/// also the frame count the file declares.
fn decode_apng(bytes: &[u8]) -> (Vec<Vec<u8>>, Vec<(u16, u16)>, u32) {
    let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    let mut reader = decoder.read_info().expect("png header");
    let declared = reader.info().animation_control.expect("an APNG").num_frames;
    let (mut frames, mut delays) = (Vec::new(), Vec::new());
    let mut buffer = vec![0; reader.output_buffer_size().expect("size")];
    while let Ok(output) = reader.next_frame(&mut buffer) {
        let control = reader.info().frame_control.expect("every frame has a frame control");
        delays.push((control.delay_num, control.delay_den));
        let pixels = &buffer[..output.buffer_size()];
        frames.push(match output.color_type {
            png::ColorType::Rgba => pixels.to_vec(),
            png::ColorType::Rgb => pixels.chunks_exact(3).flat_map(|p| [p[0], p[1], p[2], 255]).collect(),
            other => panic!("unexpected colour type {other:?}"),
        });
    }
    (frames, delays, declared)
}

fn decode_png(bytes: &[u8]) -> (u32, u32, Vec<u8>) {
    let image = image::load_from_memory(bytes).expect("a png").to_rgba8();
    (image.width(), image.height(), image.into_raw())
}

fn golden_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/goldens/preview").join(format!("{name}.png"))
}

/// Compares an RGBA8 image with its golden PNG (or rewrites it under `SPRIG_BLESS=1`). Rounding
/// may differ between machines (fused multiply-adds, libm), so up to 0.5 % of the pixels may
/// differ by more than 2 levels, none by more than 48.
fn assert_golden(name: &str, width: u32, height: u32, rgba: &[u8]) {
    let path = golden_path(name);
    if std::env::var_os("SPRIG_BLESS").is_some_and(|value| value == "1") {
        std::fs::create_dir_all(path.parent().expect("folder")).expect("golden folder");
        image::save_buffer(&path, rgba, width, height, image::ExtendedColorType::Rgba8).expect("write golden");
        return;
    }
    let bytes =
        std::fs::read(&path).unwrap_or_else(|error| panic!("{}: {error} (bless with SPRIG_BLESS=1)", path.display()));
    let (golden_width, golden_height, golden) = decode_png(&bytes);
    assert_eq!((golden_width, golden_height), (width, height), "{name}: size");
    let mut differing = 0;
    let mut worst = 0;
    for (a, b) in rgba.chunks_exact(4).zip(golden.chunks_exact(4)) {
        let difference = (0..4).map(|c| a[c].abs_diff(b[c])).max().unwrap_or(0);
        worst = worst.max(difference);
        differing += usize::from(difference > 2);
    }
    let pixels = (width * height) as usize;
    assert!(
        differing * 200 <= pixels && worst <= 48,
        "{name}: {differing} of {pixels} pixels differ by more than 2 levels, at most by {worst} \
         (regenerate with SPRIG_BLESS=1 only for an intended change)"
    );
}

fn in_pool<T: Send>(threads: usize, work: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("pool").install(work)
}

/// The frames the goldens keep: a quarter, half and three quarters through, and the last.
fn kept_frames(count: usize) -> [usize; 4] {
    [count / 4, count / 2, 3 * count / 4, count - 1]
}

#[test]
fn the_plant_preview_matches_its_goldens_and_is_the_same_on_one_and_two_threads() {
    let project = garden();
    let bush = plant(&project, "bush");
    let options = small_plant_options();
    let one: PlantImages = in_pool(1, || render_plant(&bush, &options).expect("renders"));
    let two: PlantImages = in_pool(2, || render_plant(&bush, &options).expect("renders"));
    assert_eq!(one.rest_png, two.rest_png);
    assert_eq!(one.animation_png, two.animation_png);

    let (width, height, rest) = decode_png(&one.rest_png);
    assert_eq!((width, height), (96, 96));
    assert_golden("bush-rest", width, height, &rest);
    let (frames, delays, declared) = decode_apng(&one.animation_png);
    let expected = ((one.growth_seconds + 1.0) * 8.0).ceil() as usize;
    assert_eq!((frames.len(), declared as usize, one.frame_count as usize), (expected, expected, expected));
    assert!(delays.iter().all(|&delay| delay == (1, 8)), "{delays:?}");
    for index in kept_frames(frames.len()) {
        assert_golden(&format!("bush-frame-{index:02}"), width, height, &frames[index]);
    }
}

#[test]
fn the_plant_grows_from_nothing_and_then_moves_in_the_wind() {
    let project = garden();
    let images = render_plant(&plant(&project, "bush"), &small_plant_options()).expect("renders");
    let (frames, ..) = decode_apng(&images.animation_png);
    let coverage: Vec<u64> = frames.iter().map(|f| f.chunks_exact(4).map(|p| u64::from(p[3])).sum()).collect();
    assert_eq!(coverage[0], 0, "the first frame is before any segment starts");
    let growing = (images.growth_seconds * 8.0) as usize;
    assert!(growing >= 4, "{growing} frames of growth");
    // Growth only adds (allowing 2 % for the plant bending as it grows).
    for k in 1..growing {
        assert!(coverage[k] * 100 >= coverage[k - 1] * 98, "frame {k}: {} after {}", coverage[k], coverage[k - 1]);
    }
    assert!(coverage[growing] > 10 * coverage[1].max(1));
    // In the wind, frames keep changing.
    let swaying = &frames[growing..];
    assert!(swaying.windows(2).filter(|pair| pair[0] != pair[1]).count() >= swaying.len() / 2);
}

#[test]
fn the_rest_pose_of_a_synthetic_part_reproduces_its_painting() {
    let project = garden();
    let lone = plant(&project, "lone");
    let part = &lone.parts[0].segments;
    let [width, height] = part.image_size;
    // Placed where the part's root is in its own painting, the plant's world units are the
    // painting's pixels.
    let instance = PlantInstance {
        plant: String::new(),
        position: part.branches[0].segments[0].start,
        scale: 1.0,
        planted_at: 0.0,
    };
    let skin = rest_skin(&lone, &instance);
    let camera = Camera { origin: Vec2::ZERO, zoom: 1.0, width, height };
    let canvas = draw_skins(&[&skin], &PlantArt::new(&lone).expect("strips"), &camera);
    let rendered = Raster { width: width as usize, height: height as usize, pixels: canvas.pixels };
    let tga = std::fs::read(project.source("plants/twig.tga")).expect("painting");
    let painting =
        Raster::from_image(&image::load_from_memory_with_format(&tga, image::ImageFormat::Tga).expect("a tga"));
    let (psnr, _) = sprig::trace::reskin::compare(&painting, &rendered);
    // Measured 26.0 dB: the runtime skins each segment as its chord while the painting is an
    // arc, so this sits below the trace stage's own arc re-skin; a wrong UV, a flipped v or a
    // crack costs far more than the 2 dB of margin.
    assert!(psnr > 24.0, "rest pose PSNR {psnr:.2} dB");
}

#[test]
fn the_scene_preview_matches_its_goldens_and_is_the_same_on_one_and_two_threads() {
    let project = garden();
    let garden = scene(&project);
    let options = small_scene_options();
    let one: SceneImages = in_pool(1, || render_scene(&garden, &options).expect("renders"));
    let two: SceneImages = in_pool(2, || render_scene(&garden, &options).expect("renders"));
    assert_eq!(one.animation_png, two.animation_png);
    assert_eq!(one.terrain_zooms_png, two.terrain_zooms_png);
    // The camera keeps the ground's 96 x 64 aspect.
    assert_eq!((one.width, one.height), (192, 128));
    let (frames, delays, declared) = decode_apng(&one.animation_png);
    assert_eq!((frames.len(), declared, one.frame_count), (12, 12, 12));
    assert!(delays.iter().all(|&delay| delay == (1, 8)), "{delays:?}");
    for index in kept_frames(frames.len()) {
        assert_golden(&format!("garden-frame-{index:02}"), one.width, one.height, &frames[index]);
    }
    let (width, height, zooms) = decode_png(one.terrain_zooms_png.as_deref().expect("the scene has terrain"));
    assert_golden("garden-terrain-zooms", width, height, &zooms);
}
