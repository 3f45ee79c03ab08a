//! Skinned plants: the runtime's skin meshes (`sprig_runtime::sim::skin`) textured with their
//! parts' straightened strips.
//!
//! The runtime's skin spans each branch's painted thickness. The painted edge is antialiased, half
//! covered at that width, so the preview widens every joint (position and v together, keeping the
//! skin's own mapping) by up to [`EDGE_TEXELS`] texels of the strip's transparent margin: the
//! painted soft edge is drawn instead of a hard polygon edge, as the trace stage's re-skin does.

use glam::Vec2;
use sprig_runtime::load::{DdsTexels, LoadedPlant};
use sprig_runtime::sim::skin::SkinMesh;

use super::RenderError;
use super::canvas::{Band, Camera};
use super::raster::{Texture, Vertex, textured_triangle};

/// Strip texels of soft edge the preview adds outside the painted thickness on each side.
pub const EDGE_TEXELS: f32 = 2.0;

/// A plant's strip textures and, per branch of its model, how far its skin may widen.
#[derive(Debug, Clone)]
pub struct PlantArt {
    /// One texture per part, in the assembly's order.
    pub textures: Vec<Texture>,
    /// Per branch of the assembled model (parts in order, their branches in order): the strip
    /// rectangle's half height, in normalised v.
    half_heights: Vec<f32>,
}

impl PlantArt {
    /// Decodes the strips of a plant loaded with `LoadOptions { strip_textures: true, .. }`.
    pub fn new(plant: &LoadedPlant) -> Result<Self, RenderError> {
        let mut textures = Vec::with_capacity(plant.parts.len());
        let mut half_heights = Vec::new();
        for part in &plant.parts {
            let strip = part.strip.as_ref().ok_or_else(|| RenderError::MissingStrip { part: part.path.clone() })?;
            let DdsTexels::Rgba8(rgba) = &strip.texels else {
                return Err(RenderError::StripLayout { part: part.path.clone() });
            };
            let (offset, width, height) = strip.level_range(0);
            let bytes = &rgba[4 * offset..4 * (offset + width as usize * height as usize)];
            textures.push(Texture::from_rgba8(width, height, bytes, part.segments.strip.premultiplied));
            let strip_height = part.segments.strip.height.max(1) as f32;
            half_heights
                .extend(part.segments.branches.iter().map(|branch| 0.5 * branch.strip_rect[3] as f32 / strip_height));
        }
        Ok(Self { textures, half_heights })
    }
}

/// Draws one plant's skin over the band: its branches in order, each strip as the runtime's
/// triangle strip.
pub fn draw(band: &mut Band, skin: &SkinMesh, art: &PlantArt, camera: &Camera) {
    let (positions, uvs) = (skin.positions(), skin.uvs());
    for (branch, strip) in skin.strips().iter().enumerate() {
        let Some(texture) = art.textures.get(strip.part as usize) else { continue };
        let half_height = art.half_heights.get(branch).copied().unwrap_or(0.0);
        let size = Vec2::new(texture.width as f32, texture.height as f32);
        let first = strip.first_vertex as usize;
        let count = strip.vertex_count as usize;
        let mut vertices = Vec::with_capacity(count);
        for joint in (first..first + count).step_by(2) {
            let (left, right) = (positions[joint], positions[joint + 1]);
            let (uv_left, uv_right) = (uvs[joint], uvs[joint + 1]);
            let scale = widening(0.5 * (uv_right.y - uv_left.y), half_height, texture.height as f32);
            let (centre, offset) = (0.5 * (left + right), 0.5 * (left - right) * scale);
            let (uv_centre, uv_offset) = (0.5 * (uv_left + uv_right), 0.5 * (uv_left - uv_right) * scale);
            for (position, uv) in [(centre + offset, uv_centre + uv_offset), (centre - offset, uv_centre - uv_offset)] {
                vertices.push(Vertex { position: camera.to_pixels(position), uv: uv * size });
            }
        }
        for k in 0..vertices.len().saturating_sub(2) {
            textured_triangle(band, [vertices[k], vertices[k + 1], vertices[k + 2]], texture);
        }
    }
}

/// How much a joint whose v spans `half_v` either side of the spine widens: by [`EDGE_TEXELS`]
/// texels of v, never past the strip rectangle's `half_height`.
fn widening(half_v: f32, half_height: f32, strip_height: f32) -> f32 {
    if half_v <= 0.0 {
        return 1.0;
    }
    let wanted = half_v + EDGE_TEXELS / strip_height.max(1.0);
    wanted.min(half_height.max(half_v)) / half_v
}

/// The world box every position of the skins lies in, `None` when there are none.
pub fn bounds<'a>(skins: impl IntoIterator<Item = &'a SkinMesh>) -> Option<(Vec2, Vec2)> {
    skins
        .into_iter()
        .flat_map(|skin| skin.positions().iter().copied())
        .filter(|p| p.is_finite())
        .fold(None, |box_, p| Some(box_.map_or((p, p), |(low, high): (Vec2, Vec2)| (low.min(p), high.max(p)))))
}
