//! Writes synthetic build outputs (DDS fields with sidecars, segment lists, plants, scenes) into a
//! temporary build folder, so that the runtime's tests need nothing another stage produced. Shared
//! by the runtime's tests and the CLI's `sprig check` tests.
#![allow(dead_code)]

use std::f32::consts::FRAC_PI_2;
use std::path::{Path, PathBuf};

use ddsfile::{
    AlphaMode, D3D10ResourceDimension, D3DFormat, Dds, DxgiFormat, NewD3dParams, NewDxgiParams, PixelFormatFlags,
};
use sprig_runtime::format::ContentHash;
use sprig_runtime::format::plant::{
    Attachment, Branch, PLANT_FORMAT, PLANT_VERSION, Plant, PlantPart, SEGMENT_LIST_FORMAT, SEGMENT_LIST_VERSION,
    Segment, SegmentList, StripRef,
};
use sprig_runtime::format::scene::{PlantInstance, SCENE_FORMAT, SCENE_VERSION, Scene, TerrainRef, Wind};
use sprig_runtime::format::sdf::{self, SdfMethod, SdfPayload, SdfSidecar};

/// Every level of a mip chain, level 0 first.
pub fn level_sizes(width: u32, height: u32, mips: u32) -> Vec<(u32, u32)> {
    (0..mips).map(|level| sdf::level_size(width, height, level)).collect()
}

/// A legacy-header A8 DDS, flagged `DDPF_ALPHA` as DirectX expects (patching `ddsfile`'s writer).
pub fn a8_legacy_dds(width: u32, height: u32, mips: u32, texels: &[u8]) -> Vec<u8> {
    let mut dds = Dds::new_d3d(NewD3dParams {
        height,
        width,
        depth: None,
        format: D3DFormat::A8,
        mipmap_levels: Some(mips),
        caps2: None,
    })
    .expect("dds");
    dds.header.spf.flags = PixelFormatFlags::ALPHA;
    dds.header.spf.rgb_bit_count = Some(8);
    dds.header.spf.r_bit_mask = None;
    dds.header.spf.g_bit_mask = None;
    dds.header.spf.b_bit_mask = None;
    dds.header.spf.a_bit_mask = Some(0xFF);
    dds.data = texels.to_vec();
    written(&dds)
}

/// The bytes of a DDS file.
fn written(dds: &Dds) -> Vec<u8> {
    let mut out = Vec::new();
    dds.write(&mut out).expect("write dds");
    out
}

/// A legacy-header texture of one level, as `ddsfile` writes it.
fn d3d_dds(width: u32, height: u32, format: D3DFormat, data: &[u8]) -> Vec<u8> {
    let mut dds = Dds::new_d3d(NewD3dParams { height, width, depth: None, format, mipmap_levels: None, caps2: None })
        .expect("dds");
    dds.data = data.to_vec();
    written(&dds)
}

/// What `ddsfile` writes for A8 when not patched: `DDPF_RGB | DDPF_ALPHAPIXELS`.
pub fn a8_unpatched_dds(width: u32, height: u32, texels: &[u8]) -> Vec<u8> {
    d3d_dds(width, height, D3DFormat::A8, texels)
}

fn dxgi_dds(width: u32, height: u32, mips: u32, format: DxgiFormat, data: Vec<u8>) -> Vec<u8> {
    let mut dds = Dds::new_dxgi(NewDxgiParams {
        height,
        width,
        depth: None,
        format,
        mipmap_levels: Some(mips),
        array_layers: None,
        caps2: None,
        is_cubemap: false,
        resource_dimension: D3D10ResourceDimension::Texture2D,
        alpha_mode: AlphaMode::Unknown,
    })
    .expect("dds");
    dds.header.spf.flags = PixelFormatFlags::FOURCC;
    dds.header.spf.rgb_bit_count = None;
    dds.data = data;
    written(&dds)
}

pub fn a8_dx10_dds(width: u32, height: u32, mips: u32, texels: &[u8]) -> Vec<u8> {
    dxgi_dds(width, height, mips, DxgiFormat::A8_UNorm, texels.to_vec())
}

pub fn r32f_dds(width: u32, height: u32, mips: u32, values: &[f32]) -> Vec<u8> {
    dxgi_dds(width, height, mips, DxgiFormat::R32_Float, values.iter().flat_map(|v| v.to_le_bytes()).collect())
}

/// A legacy `A8B8G8R8` texture (bytes R, G, B, A).
pub fn rgba_dds(width: u32, height: u32, pixels: &[u8]) -> Vec<u8> {
    d3d_dds(width, height, D3DFormat::A8B8G8R8, pixels)
}

pub fn sidecar(file: &str, payload: SdfPayload, width: u32, height: u32, spread: f32, mips: u32) -> SdfSidecar {
    SdfSidecar {
        format: sdf::SDF_SIDECAR_FORMAT.into(),
        format_version: sdf::SDF_SIDECAR_VERSION,
        file: file.into(),
        payload,
        width,
        height,
        source_width: width,
        source_height: height,
        scale: [1.0, 1.0],
        spread,
        encode: sdf::A8_ENCODE_FORMULA.into(),
        decode: sdf::A8_DECODE_FORMULA.into(),
        sign_convention: sdf::SIGN_CONVENTION.into(),
        method: SdfMethod::Exact,
        subpixel: false,
        channel: sdf::SdfChannel::Alpha,
        coverage: "coverage = A / max".into(),
        threshold: 0.5,
        empty_mask_value: -((width + height) as f32),
        source_hash: ContentHash::from_bytes(&[7; 32]),
        mip_count: mips,
        level_spreads: (0..mips).map(|level| sdf::level_spread(spread, level)).collect(),
        level_spread_rule: sdf::LEVEL_SPREAD_RULE.into(),
    }
}

/// A field of `width` x `height` texels whose distance at texel centre p is `distance(p)`, with
/// every mip level computed from the same function in that level's texels.
pub fn field_levels(width: u32, height: u32, mips: u32, distance: &dyn Fn(f32, f32) -> f32) -> Vec<f32> {
    let mut values = Vec::new();
    for (level, (w, h)) in level_sizes(width, height, mips).into_iter().enumerate() {
        let scale = (1u32 << level) as f32;
        for j in 0..h {
            for i in 0..w {
                let (x, y) = ((i as f32 + 0.5) * scale, (j as f32 + 0.5) * scale);
                values.push(distance(x, y) / scale);
            }
        }
    }
    values
}

/// Encodes every level with its own spread.
pub fn encode_levels(width: u32, height: u32, mips: u32, spread: f32, values: &[f32]) -> Vec<u8> {
    let mut out = Vec::with_capacity(values.len());
    let mut offset = 0;
    for (level, (w, h)) in level_sizes(width, height, mips).into_iter().enumerate() {
        let level_spread = sdf::level_spread(spread, level as u32);
        let count = (w * h) as usize;
        out.extend(values[offset..offset + count].iter().map(|&d| sdf::encode_a8(d, level_spread)));
        offset += count;
    }
    out
}

/// Ground below `surface` texels (y down), tilted hills: smooth terrain for plants to stand on.
pub fn ground(surface: f32) -> impl Fn(f32, f32) -> f32 {
    move |_x, y| y - surface
}

/// A build folder in a temporary directory.
pub struct BuildOut {
    pub dir: tempfile::TempDir,
}

impl BuildOut {
    pub fn new() -> Self {
        Self { dir: tempfile::tempdir().expect("temp dir") }
    }

    pub fn path(&self, relative: &str) -> PathBuf {
        self.dir.path().join(relative)
    }

    pub fn write(&self, relative: &str, bytes: &[u8]) -> PathBuf {
        let path = self.path(relative);
        std::fs::create_dir_all(path.parent().expect("parent")).expect("mkdir");
        std::fs::write(&path, bytes).expect("write");
        path
    }

    pub fn write_json<T: serde::Serialize>(&self, relative: &str, value: &T) -> PathBuf {
        self.write(relative, &serde_json::to_vec_pretty(value).expect("json"))
    }

    /// Writes `sdf/NAME.dds` (A8, legacy) and `sdf/NAME.float.dds` (R32F) with sidecars, from one
    /// distance function; returns the two sidecar references relative to the build folder.
    pub fn terrain_fields(
        &self,
        name: &str,
        width: u32,
        height: u32,
        spread: f32,
        distance: &dyn Fn(f32, f32) -> f32,
    ) -> (String, String) {
        let values = field_levels(width, height, 1, distance);
        let a8 = encode_levels(width, height, 1, spread, &values);
        self.write(&format!("sdf/{name}.dds"), &a8_legacy_dds(width, height, 1, &a8));
        self.write_json(
            &format!("sdf/{name}.dds.json"),
            &sidecar(&format!("{name}.dds"), SdfPayload::DdsA8, width, height, spread, 1),
        );
        self.write(&format!("sdf/{name}.float.dds"), &r32f_dds(width, height, 1, &values));
        self.write_json(
            &format!("sdf/{name}.float.dds.json"),
            &sidecar(&format!("{name}.float.dds"), SdfPayload::DdsR32F, width, height, spread, 1),
        );
        (format!("../sdf/{name}.dds.json"), format!("../sdf/{name}.float.dds.json"))
    }

    /// Writes `parts/NAME.segments.json` with its strip and returns its path relative to the
    /// build folder.
    pub fn part(&self, list: &SegmentList) -> String {
        let strip = &list.strip;
        let pixels = vec![200u8; (strip.width * strip.height * 4) as usize];
        self.write(&format!("parts/{}", strip.file), &rgba_dds(strip.width, strip.height, &pixels));
        let relative = format!("parts/{}.segments.json", list.name);
        self.write_json(&relative, list);
        relative
    }

    /// Writes `plants/NAME.plant.json` made of the given parts (the first is the root, the others
    /// attached to its branch 0 at segment `attach_segment`).
    pub fn plant(&self, name: &str, parts: &[&SegmentList], attach_segment: u32) -> String {
        let plant_parts = parts
            .iter()
            .enumerate()
            .map(|(index, list)| PlantPart {
                segments: format!("../{}", self.part(list)),
                attach: (index > 0).then_some(Attachment {
                    part: 0,
                    branch: 0,
                    segment: attach_segment,
                    at: 0.6,
                    angle: 0.7,
                }),
                scale: 1.0,
                preset: Default::default(),
            })
            .collect();
        let plant =
            Plant { format: PLANT_FORMAT.into(), format_version: PLANT_VERSION, name: name.into(), parts: plant_parts };
        let relative = format!("plants/{name}.plant.json");
        self.write_json(&relative, &plant);
        relative
    }

    pub fn scene(&self, scene: &Scene) -> PathBuf {
        self.write_json(&format!("scenes/{}.scene.json", scene.name), scene)
    }
}

pub fn scene(name: &str) -> Scene {
    Scene {
        format: SCENE_FORMAT.into(),
        format_version: SCENE_VERSION,
        name: name.into(),
        gravity: [0.0, 98.1],
        wind: Some(Wind { velocity: [20.0, 0.0], gust: 0.6, gust_period: 2.5, drag: 0.8 }),
        terrain: None,
        plants: vec![],
        silk: None,
        particles: None,
        picking: None,
    }
}

pub fn terrain_ref(field: String, float_field: Option<String>) -> TerrainRef {
    TerrainRef { field, float_field, texel_size: 1.0, origin: [0.0, 0.0] }
}

pub fn instance(plant: &str, x: f32, y: f32) -> PlantInstance {
    PlantInstance { plant: format!("../{plant}"), position: [x, y], scale: 1.0, planted_at: 0.0 }
}

/// A traced-looking part: a stem of `count` segments growing up from (32, 120) with a gentle
/// curve and a side branch of 4 segments from stem segment `count / 2`. Stiff root, soft tip,
/// growth in depth order.
pub fn stem_part(name: &str, count: usize) -> SegmentList {
    let mut branches = vec![chain_branch("stem", None, [32.0, 120.0], -FRAC_PI_2, count, 8.0, 6.0, 0.04, 0.0)];
    let parent_segment = (count / 2) as u32;
    let attach = &branches[0].segments[parent_segment as usize];
    let start =
        [attach.start[0] + attach.length * attach.angle.cos(), attach.start[1] + attach.length * attach.angle.sin()];
    let s = attach.s_range[1];
    let side_angle = attach.angle + 0.8;
    let mut side = chain_branch("side", Some((0, parent_segment, s)), start, side_angle, 4, 6.0, 3.0, 0.08, 0.4);
    side.segments[0].relative_angle = 0.8;
    branches.push(side);
    SegmentList {
        format: SEGMENT_LIST_FORMAT.into(),
        format_version: SEGMENT_LIST_VERSION,
        name: name.into(),
        source_hash: ContentHash::from_bytes(&[1; 32]),
        image_size: [64, 128],
        strip: StripRef { file: format!("{name}.strip.dds"), width: 256, height: 32, bleed: 2, premultiplied: true },
        branches,
    }
}

/// One branch traced as a chain: equal segments turning by `curl` radians each.
#[allow(clippy::too_many_arguments)]
pub fn chain_branch(
    name: &str,
    parent: Option<(u32, u32, f32)>,
    start: [f32; 2],
    angle: f32,
    count: usize,
    length: f32,
    thickness: f32,
    curl: f32,
    growth_offset: f32,
) -> Branch {
    let mut segments = Vec::with_capacity(count);
    let (mut x, mut y, mut absolute) = (start[0], start[1], angle);
    let root_stiffness = 2e4f32;
    for i in 0..count {
        let t = i as f32 / (count.max(2) - 1) as f32;
        let turn = if i == 0 { 0.0 } else { curl };
        absolute += turn;
        let stiffness = root_stiffness * 1e-3f32.powf(t);
        let taper = thickness * (1.0 - 0.8 * t);
        segments.push(Segment {
            start: [x, y],
            length,
            angle: absolute,
            relative_angle: if i == 0 { absolute } else { turn },
            thickness_start: taper,
            thickness_end: thickness * (1.0 - 0.8 * (i as f32 + 1.0) / count as f32),
            s_range: [i as f32 * length, (i + 1) as f32 * length],
            u_range: [i as f32 * length, (i + 1) as f32 * length],
            rest_curvature: curl / length,
            mass: 0.02,
            stiffness,
            // 30% of critical against the inertia of the rest of the branch about this joint.
            damping: {
                let beyond = (count - i) as f32;
                2.0 * 0.3 * (stiffness * 0.02 * length * length * beyond.powi(3) / 3.0).sqrt()
            },
            growth_start: growth_offset + 0.05 * i as f32,
            growth_tau: 0.3,
        });
        x += length * absolute.cos();
        y += length * absolute.sin();
    }
    let row = if parent.is_some() { 16 } else { 0 };
    Branch {
        name: name.into(),
        parent: parent.map(|p| p.0),
        parent_segment: parent.map(|p| p.1),
        attach_s: parent.map_or(0.0, |p| p.2),
        length: length * count as f32,
        clipped_tip: false,
        strip_rect: [0, row, (length * count as f32) as u32, 16],
        segments,
    }
}

pub fn assert_names(path: &Path, error: &impl std::fmt::Display) {
    let text = error.to_string();
    let name = path.file_name().expect("file name").to_string_lossy();
    assert!(text.contains(name.as_ref()), "error {text:?} does not name {name}");
}

/// The height of the fern garden's rolling ground at `x`: solid below it.
pub fn rolling_ground(x: f32) -> f32 {
    100.0 + 6.0 * (x / 23.0).sin()
}

/// Rolling ground with two ferns (a stem part with a side branch and a frond part attached to it)
/// standing on it.
pub fn fern_garden(out: &BuildOut, name: &str) -> Scene {
    let (field, float_field) = out.terrain_fields("ground", 160, 128, 8.0, &|x, y| y - rolling_ground(x));
    let fern = out.plant("fern", &[&stem_part("fern-stem", 12), &stem_part("fern-frond", 6)], 5);
    let mut scene = scene(name);
    scene.terrain = Some(terrain_ref(field, Some(float_field)));
    scene.plants = vec![instance(&fern, 30.0, rolling_ground(30.0)), instance(&fern, 120.0, rolling_ground(120.0))];
    scene
}
