//! Growth timing (docs/techniques.md §3.4, §3.5): when each segment starts to grow, from a depth
//! map or from the distance along the branches.

use std::path::Path;

use anyhow::Result;
use sprig_runtime::format::plant::Branch;

use super::settings::GrowthSettings;
use crate::error::input_error;
use crate::image_io;

/// A depth map as brightness in [0, 1] over the part's pixels.
pub(super) struct DepthMap {
    width: usize,
    height: usize,
    values: Vec<f32>,
}

impl DepthMap {
    /// Bilinear brightness at a part point, clamped to the map.
    fn at(&self, point: [f32; 2]) -> f64 {
        let x = (f64::from(point[0]) - 0.5).clamp(0.0, self.width as f64 - 1.0);
        let y = (f64::from(point[1]) - 0.5).clamp(0.0, self.height as f64 - 1.0);
        let (ix, iy) = (x.floor() as usize, y.floor() as usize);
        let (jx, jy) = ((ix + 1).min(self.width - 1), (iy + 1).min(self.height - 1));
        let (tx, ty) = (x - ix as f64, y - iy as f64);
        let value = |x: usize, y: usize| f64::from(self.values[y * self.width + x]);
        let top = value(ix, iy) * (1.0 - tx) + value(jx, iy) * tx;
        let bottom = value(ix, jy) * (1.0 - tx) + value(jx, jy) * tx;
        top * (1.0 - ty) + bottom * ty
    }
}

/// Reads the depth map `name` for a part of `part_size` whose top-left corner is at `origin` in
/// the map.
pub(super) fn depth_map(
    name: &str,
    bytes: &[u8],
    part_size: [u32; 2],
    origin: [u32; 2],
    max_pixels: u64,
) -> Result<DepthMap> {
    let image = image_io::decode(bytes, Path::new(name), max_pixels)?;
    let coverage = image_io::coverage(&image, image_io::Channel::Luma, Path::new(name))?;
    let (width, height) = (coverage.width as u32, coverage.height as u32);
    if origin[0] + part_size[0] > width || origin[1] + part_size[1] > height {
        return Err(input_error(format!(
            "{}: the depth map is {width}x{height}, too small for the {}x{} part at ({}, {}); give a depth map of the \
             part's size, or of the whole plant with growth.depth_origin set",
            name, part_size[0], part_size[1], origin[0], origin[1]
        )));
    }
    let mut values = Vec::with_capacity((part_size[0] * part_size[1]) as usize);
    for y in 0..part_size[1] {
        for x in 0..part_size[0] {
            values.push(coverage.at((x + origin[0]) as usize, (y + origin[1]) as usize));
        }
    }
    Ok(DepthMap { width: part_size[0] as usize, height: part_size[1] as usize, values })
}

/// Growth start times (docs/techniques.md §3.5): from a depth map, bright first, t = duration * (1 - b) at the
/// segment's start; without one, by distance from the part's root along the branches. Either way
/// a segment never starts before the one it grows from.
pub(super) fn assign_growth(branches: &mut [Branch], depth: Option<&DepthMap>, growth: &GrowthSettings) {
    // Path distance of each branch's base from the part's root.
    let mut base_distance = vec![0.0f64; branches.len()];
    for index in 0..branches.len() {
        if let Some(parent) = branches[index].parent {
            base_distance[index] = base_distance[parent as usize] + f64::from(branches[index].attach_s);
        }
    }
    let farthest = branches
        .iter()
        .zip(&base_distance)
        .map(|(branch, base)| base + f64::from(branch.length))
        .fold(0.0, f64::max)
        .max(1e-9);
    for index in 0..branches.len() {
        let inherited = match (branches[index].parent, branches[index].parent_segment) {
            (Some(parent), Some(segment)) => branches[parent as usize].segments[segment as usize].growth_start,
            _ => 0.0,
        };
        let mut previous = inherited;
        for segment in &mut branches[index].segments {
            let time = match depth {
                Some(depth) => growth.duration * (1.0 - depth.at(segment.start)).clamp(0.0, 1.0),
                None => growth.duration * (base_distance[index] + f64::from(segment.s_range[0])) / farthest,
            } as f32;
            segment.growth_start = time.max(previous);
            previous = segment.growth_start;
        }
    }
}
