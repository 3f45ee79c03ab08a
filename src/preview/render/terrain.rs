//! Terrain from its distance field (docs/techniques.md §1.2-§1.3): every pixel samples the field
//! bilinearly at its centre and takes the runtime's coverage, a smoothstep one screen pixel wide
//! in field units, so edges stay crisp and one pixel soft at any zoom. The still of several zooms
//! puts this beside the binary image magnified the plain way.

use glam::Vec2;
use sprig_runtime::sim::terrain::{DistanceField, Terrain, coverage};

use super::canvas::{Band, Camera, Canvas, over, rgb};
use super::raster;

const GRASS: [f32; 4] = rgb(96, 160, 72);
const SOIL: [f32; 4] = rgb(120, 92, 60);
const DEEP_SOIL: [f32; 4] = rgb(62, 46, 34);
/// Depth, in screen pixels, of the grass rim along the surface.
const RIM_PIXELS: f32 = 3.0;
/// Depth, in texels, over which the soil darkens.
const DARKENING_TEXELS: f32 = 24.0;

fn mix(a: [f32; 4], b: [f32; 4], t: f32) -> [f32; 4] {
    [0, 1, 2, 3].map(|c| a[c] + (b[c] - a[c]) * t)
}

/// The terrain's colour at `depth` texels inside, seen at `zoom` pixels per texel.
fn colour_at(depth: f32, zoom: f32) -> [f32; 4] {
    let rim = ((depth * zoom) / RIM_PIXELS).clamp(0.0, 1.0);
    let soil = mix(SOIL, DEEP_SOIL, (depth / DARKENING_TEXELS).clamp(0.0, 1.0));
    mix(GRASS, soil, rim * rim)
}

/// Draws the terrain over the band.
///
/// Every pixel takes `DistanceField::sample` at its centre. Along a row inside the field the
/// texel row and its weight are the same for every pixel and each column's texel pair is the
/// same for every row, so those are computed once and the sample is finished with the same
/// operations in the same order (bit for bit the runtime's value); rows further outside the field
/// than its border's largest distance are empty and skipped.
pub fn draw(band: &mut Band, terrain: &Terrain, camera: &Camera) {
    // Pixel centre (x + 0.5, y + 0.5) lands at texel `start + (x, y) * step`.
    let step = 1.0 / (camera.zoom * terrain.texel_size);
    let start = terrain.to_texels(camera.to_world(Vec2::splat(0.5)));
    let zoom = 1.0 / step;
    let field = &terrain.field;
    let (field_width, field_height) = (field.width() as usize, field.height() as usize);
    let distances = field.distances();
    let high_y = field_height as f32 - 0.5;
    let width = band.width as usize;
    let columns: Vec<Column> = (0..width).map(|x| Column::of(start.x + x as f32 * step, field_width)).collect();
    let border_max =
        |row: usize| distances[row * field_width..][..field_width].iter().copied().fold(f32::MIN, f32::max);
    let (top_max, bottom_max) = (border_max(0), border_max(field_height - 1));
    let ramp = sprig_runtime::sim::terrain::antialias_half_width(zoom);
    for row in 0..band.rows() as usize {
        let y = start.y + (band.top as usize + row) as f32 * step;
        let pixels = &mut band.pixels[row * width..][..width];
        if !(0.5..=high_y).contains(&y) {
            // Outside the rows of texel centres every sample is at most the border row's largest
            // value minus the distance past it.
            let past = if y < 0.5 { (0.5 - y, top_max) } else { (y - high_y, bottom_max) };
            if past.1 - past.0 + ramp <= 0.0 {
                continue;
            }
            for (x, pixel) in pixels.iter_mut().enumerate() {
                let depth = field.sample(Vec2::new(start.x + x as f32 * step, y));
                shade(pixel, depth, zoom);
            }
            continue;
        }
        let texel_y = y - 0.5;
        let j = (texel_y as u32).min(field_height as u32 - 1);
        let fy = texel_y - j as f32;
        let j1 = (j as usize + 1).min(field_height - 1);
        let (upper, lower) =
            (&distances[j as usize * field_width..][..field_width], &distances[j1 * field_width..][..field_width]);
        for (pixel, column) in pixels.iter_mut().zip(&columns) {
            let (i, i1, fx) = (column.i, column.i1, column.fx);
            let top = upper[i] * (1.0 - fx) + upper[i1] * fx;
            let bottom = lower[i] * (1.0 - fx) + lower[i1] * fx;
            let depth = top * (1.0 - fy) + bottom * fy - column.outside;
            shade(pixel, depth, zoom);
        }
    }
}

/// One column's part of a bilinear sample: its texel pair and weight, and how far it lies past
/// the outermost texel centres (0 inside).
#[derive(Debug, Clone, Copy)]
struct Column {
    i: usize,
    i1: usize,
    fx: f32,
    outside: f32,
}

impl Column {
    /// As `DistanceField::sample` computes them for a point at texel x `x`.
    fn of(x: f32, width: usize) -> Self {
        let clamped = x.clamp(0.5, width as f32 - 0.5);
        let outside = (x - clamped).abs();
        let texel = clamped - 0.5;
        let i = (texel as u32).min(width as u32 - 1);
        let fx = texel - i as f32;
        Self { i: i as usize, i1: (i as usize + 1).min(width - 1), fx, outside }
    }
}

#[inline]
fn shade(pixel: &mut [f32; 4], depth: f32, zoom: f32) {
    let alpha = coverage(depth, zoom);
    if alpha > 0.0 {
        over(pixel, colour_at(depth.max(0.0), zoom), alpha);
    }
}

/// The binary image the field was made from, magnified by nearest neighbour: what the talk's
/// slide compares the field against.
fn draw_binary(band: &mut Band, terrain: &Terrain, camera: &Camera) {
    let field = &terrain.field;
    let width = band.width as usize;
    let zoom = camera.zoom * terrain.texel_size;
    for row in 0..band.rows() as usize {
        for x in 0..width {
            let centre = Vec2::new(x as f32 + 0.5, (band.top as usize + row) as f32 + 0.5);
            let texel = terrain.to_texels(camera.to_world(centre)).floor();
            let inside = texel.x >= 0.0
                && texel.y >= 0.0
                && (texel.x as u32) < field.width()
                && (texel.y as u32) < field.height()
                && field.distances()[texel.y as usize * field.width() as usize + texel.x as usize] >= 0.0;
            if inside {
                let depth = field.distances()[texel.y as usize * field.width() as usize + texel.x as usize];
                over(&mut band.pixels[row * width + x], colour_at(depth, zoom), 1.0);
            }
        }
    }
}

/// A point on the terrain's surface near the middle of the field: the first texel, going down the
/// centre column, whose centre is inside. `None` for a field with no inside there.
pub fn surface_point(field: &DistanceField) -> Option<Vec2> {
    let (width, height) = (field.width() as usize, field.height() as usize);
    let distances = field.distances();
    for offset in 0..width / 2 + 1 {
        for column in [width / 2 + offset, (width / 2).saturating_sub(offset)] {
            if column >= width {
                continue;
            }
            if let Some(row) = (0..height).find(|&row| distances[row * width + column] >= 0.0) {
                return Some(Vec2::new(column as f32 + 0.5, row as f32));
            }
        }
    }
    None
}

/// Zooms of the still, in screen pixels per texel.
pub const ZOOMS: [f32; 4] = [1.0, 4.0, 16.0, 64.0];

const SKY_TOP: [f32; 4] = rgb(150, 196, 232);
const LABEL: [f32; 4] = rgb(20, 24, 32);

/// The terrain around a surface point at each of [`ZOOMS`], `panel` pixels square each: the
/// field's alpha-tested magnification on the top row, the binary image magnified by nearest
/// neighbour below it.
pub fn zoom_still(terrain: &Terrain, panel: u32) -> Canvas {
    let gap = 4;
    let label_height = 12;
    let columns = ZOOMS.len() as u32;
    let width = columns * panel + (columns + 1) * gap;
    let height = 2 * (panel + label_height) + 3 * gap;
    let mut canvas = Canvas::new(width, height);
    let focus = terrain.to_world(surface_point(&terrain.field).unwrap_or(Vec2::ZERO));
    let panels: Vec<(u32, u32, f32, bool)> = [false, true]
        .into_iter()
        .enumerate()
        .flat_map(|(row, binary)| {
            ZOOMS.iter().enumerate().map(move |(column, &zoom)| {
                let left = gap + column as u32 * (panel + gap);
                let top = gap + row as u32 * (panel + label_height + gap) + label_height;
                (left, top, zoom, binary)
            })
        })
        .collect();
    use rayon::prelude::*;
    canvas.par_bands().for_each(|mut band| {
        band.pixels.fill([0.93, 0.93, 0.93, 1.0]);
        for &(left, top, zoom, binary) in &panels {
            let name = format!("{} x{}", if binary { "binary" } else { "field" }, zoom as u32);
            raster::text(&mut band, i64::from(left), i64::from(top - label_height + 2), &name, 1, LABEL);
            let camera = Camera {
                origin: focus - Vec2::splat(0.5 * panel as f32) / (zoom / terrain.texel_size),
                zoom: zoom / terrain.texel_size,
                width: panel,
                height: panel,
            };
            draw_panel(&mut band, terrain, &camera, left, top, binary);
        }
    });
    canvas
}

/// One panel of the zoom still: sky, then the terrain, inside the panel's rectangle only.
fn draw_panel(band: &mut Band, terrain: &Terrain, camera: &Camera, left: u32, top: u32, binary: bool) {
    let (first, last) = (top.max(band.top), (top + camera.height).min(band.top + band.rows()));
    if first >= last {
        return;
    }
    // A band of the panel's own, so the drawing functions see panel coordinates.
    let mut panel = Canvas::new(camera.width, last - first);
    let mut sub = Band { width: camera.width, top: first - top, pixels: &mut panel.pixels };
    sub.pixels.fill(SKY_TOP);
    if binary {
        draw_binary(&mut sub, terrain, camera);
    } else {
        draw(&mut sub, terrain, camera);
    }
    let width = band.width as usize;
    for row in 0..(last - first) as usize {
        let target = (first - band.top) as usize + row;
        let source = &panel.pixels[row * camera.width as usize..][..camera.width as usize];
        band.pixels[target * width + left as usize..][..camera.width as usize].copy_from_slice(source);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rayon::prelude::*;

    /// A disc of radius 10 texels in a 32-texel field, stored as exact distances at texel centres.
    fn disc() -> (Terrain, Vec2, f32) {
        let (size, radius, centre) = (32u32, 10.0f32, Vec2::splat(16.0));
        let distances = (0..size * size)
            .map(|k| radius - (Vec2::new((k % size) as f32 + 0.5, (k / size) as f32 + 0.5) - centre).length())
            .collect();
        let field = DistanceField::from_distances(size, size, distances).expect("field");
        (Terrain::new(field, 1.0, Vec2::ZERO), centre, radius)
    }

    /// Coverage of each pixel of a `size` square canvas at `zoom` pixels per texel, and the
    /// true signed distance of its centre from the circle in pixels.
    fn drawn(binary: bool, zoom: f32) -> Vec<(f32, f32)> {
        let (terrain, centre, radius) = disc();
        let size = (32.0 * zoom) as u32;
        let camera = Camera { origin: Vec2::ZERO, zoom, width: size, height: size };
        let mut canvas = Canvas::new(size, size);
        canvas.par_bands().for_each(|mut band| {
            if binary {
                draw_binary(&mut band, &terrain, &camera);
            } else {
                draw(&mut band, &terrain, &camera);
            }
        });
        (0..size * size)
            .map(|k| {
                let pixel = Vec2::new((k % size) as f32 + 0.5, (k / size) as f32 + 0.5);
                let distance = (radius - (camera.to_world(pixel) - centre).length()) * zoom;
                (canvas.pixels[k as usize][3], distance)
            })
            .collect()
    }

    #[test]
    fn the_magnified_field_is_exact_beyond_one_pixel_of_the_edge_at_every_zoom() {
        for zoom in [1.0, 4.0, 16.0] {
            let wrong = drawn(false, zoom)
                .into_iter()
                .filter(|&(alpha, distance)| distance.abs() > 1.0 && alpha != f32::from(u8::from(distance > 0.0)))
                .count();
            assert_eq!(wrong, 0, "zoom {zoom}");
        }
    }

    #[test]
    fn the_binary_image_magnified_is_off_by_whole_texels() {
        // What the field avoids (docs/techniques.md §1.2): the staircase of the binary image puts
        // pixels several pixels from the true edge on the wrong side.
        let wrong = drawn(true, 16.0)
            .into_iter()
            .filter(|&(alpha, distance)| distance.abs() > 3.0 && (alpha > 0.5) != (distance > 0.0))
            .count();
        assert!(wrong > 100, "{wrong}");
    }

    #[test]
    fn the_antialiased_edge_is_one_pixel_wide_at_any_zoom() {
        for zoom in [1.0, 4.0, 16.0] {
            let soft = drawn(false, zoom).into_iter().filter(|&(alpha, _)| alpha > 0.0 && alpha < 1.0).count();
            // The ramp is one pixel wide around a circle of 2 pi r zoom pixels.
            let perimeter = std::f32::consts::TAU * 10.0 * zoom;
            assert!((soft as f32) < 1.6 * perimeter && (soft as f32) > 0.6 * perimeter, "zoom {zoom}: {soft}");
        }
    }

    #[test]
    fn the_row_by_row_sampling_is_the_runtime_sample_bit_for_bit() {
        let (terrain, _, _) = disc();
        // Off-grid, zoomed, and reaching past every side of the field.
        let camera = Camera { origin: Vec2::new(-7.3, -5.1), zoom: 2.7, width: 131, height: 127 };
        let mut fast = Canvas::new(camera.width, camera.height);
        fast.par_bands().for_each(|mut band| draw(&mut band, &terrain, &camera));
        let zoom = camera.zoom * terrain.texel_size;
        let step = 1.0 / zoom;
        let start = terrain.to_texels(camera.to_world(Vec2::splat(0.5)));
        for y in 0..camera.height {
            for x in 0..camera.width {
                let mut expected = [0.0; 4];
                let point = Vec2::new(start.x + x as f32 * step, start.y + y as f32 * step);
                shade(&mut expected, terrain.field.sample(point), zoom);
                assert_eq!(fast.get(x, y), expected, "pixel ({x}, {y})");
            }
        }
    }

    #[test]
    fn the_surface_point_is_the_first_inside_texel_down_the_middle() {
        let (terrain, _, _) = disc();
        assert_eq!(surface_point(&terrain.field), Some(Vec2::new(16.5, 6.0)));
    }
}
