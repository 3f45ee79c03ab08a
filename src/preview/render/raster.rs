//! Rasterising into a band: textured triangles with exact fixed-point edge functions and the
//! top-left fill rule (a pixel on an edge two triangles share is drawn by exactly one of them, so
//! a strip neither cracks nor blends twice at its seams), and antialiased discs and polylines.

use glam::Vec2;

use super::canvas::{Band, over};
use crate::trace::raster::mix_bilinear;

/// Sub-pixel steps per pixel of the fixed-point vertex positions (8 bits, as GPUs snap).
const SUBPIXEL: f32 = 256.0;

/// A premultiplied float texture, sampled bilinearly with texel centres at +0.5 and clamped at the
/// border.
#[derive(Debug, Clone, PartialEq)]
pub struct Texture {
    pub width: u32,
    pub height: u32,
    pub texels: Vec<[f32; 4]>,
}

impl Texture {
    /// From 8-bit RGBA; straight alpha is premultiplied first, so that filtering never pulls in
    /// the colour of transparent texels.
    pub fn from_rgba8(width: u32, height: u32, rgba: &[u8], premultiplied: bool) -> Self {
        let texels = rgba
            .chunks_exact(4)
            .map(|texel| {
                let [r, g, b, a] = [0, 1, 2, 3].map(|c| f32::from(texel[c]) / 255.0);
                if premultiplied { [r, g, b, a] } else { [r * a, g * a, b * a, a] }
            })
            .collect();
        Self { width, height, texels }
    }

    /// Bilinear sample at texel coordinates (texel centres at +0.5).
    #[inline]
    pub fn sample(&self, u: f32, v: f32) -> [f32; 4] {
        let (x, y) = (u - 0.5, v - 0.5);
        let (fx, fy) = (x.floor(), y.floor());
        let (tx, ty) = (x - fx, y - fy);
        let (last_x, last_y) = (self.width as i64 - 1, self.height as i64 - 1);
        let (x0, y0) = (fx as i64, fy as i64);
        let column = |x: i64| x.clamp(0, last_x) as usize;
        let row = |y: i64| y.clamp(0, last_y) as usize * self.width as usize;
        let (c0, c1, r0, r1) = (column(x0), column(x0 + 1), row(y0), row(y0 + 1));
        let texels = [self.texels[r0 + c0], self.texels[r0 + c1], self.texels[r1 + c0], self.texels[r1 + c1]];
        mix_bilinear(texels, tx, ty)
    }
}

/// One vertex of a textured triangle: canvas pixel position and texel coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Vertex {
    pub position: Vec2,
    pub uv: Vec2,
}

fn snap(point: Vec2) -> [i64; 2] {
    [(point.x * SUBPIXEL).round() as i64, (point.y * SUBPIXEL).round() as i64]
}

/// (b - a) x (p - a) in fixed point: positive on the inner side of a positively wound triangle.
#[inline]
fn edge(a: [i64; 2], b: [i64; 2], p: [i64; 2]) -> i64 {
    (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
}

/// With y down and the interior on the positive side, a top edge runs along +x and a left edge
/// runs up (-y). Pixels exactly on such an edge belong to the triangle; on others they do not.
fn is_top_left(a: [i64; 2], b: [i64; 2]) -> bool {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    (dy == 0 && dx > 0) || dy < 0
}

/// Draws a textured triangle over the band, source-over, either winding.
pub fn textured_triangle(band: &mut Band, vertices: [Vertex; 3], texture: &Texture) {
    let mut points = vertices.map(|vertex| snap(vertex.position));
    let mut vertices = vertices;
    let mut area = edge(points[0], points[1], points[2]);
    if area == 0 {
        return;
    }
    if area < 0 {
        points.swap(1, 2);
        vertices.swap(1, 2);
        area = -area;
    }
    let band_top = i64::from(band.top);
    let band_bottom = band_top + i64::from(band.rows());
    let sub = SUBPIXEL as i64;
    let min_x = (points.iter().map(|p| p[0]).min().unwrap_or(0) / sub - 1).max(0);
    let max_x = (points.iter().map(|p| p[0]).max().unwrap_or(0) / sub + 1).min(i64::from(band.width) - 1);
    let min_y = (points.iter().map(|p| p[1]).min().unwrap_or(0) / sub - 1).max(band_top);
    let max_y = (points.iter().map(|p| p[1]).max().unwrap_or(0) / sub + 1).min(band_bottom - 1);
    if min_x > max_x || min_y > max_y {
        return;
    }
    // Edge k is opposite vertex k; a pixel on a non-top-left edge is biased out by one.
    let edges = [(1, 2), (2, 0), (0, 1)];
    let bias = edges.map(|(a, b)| i64::from(!is_top_left(points[a], points[b])));
    let inverse_area = 1.0 / area as f32;
    let [uv0, uv1, uv2] = vertices.map(|vertex| vertex.uv);
    let width = band.width as usize;
    for y in min_y..=max_y {
        let row = (y - band_top) as usize * width;
        let centre_y = y * sub + sub / 2;
        let start = [min_x * sub + sub / 2, centre_y];
        let mut weights = edges.map(|(a, b)| edge(points[a], points[b], start));
        let steps = edges.map(|(a, b)| -(points[b][1] - points[a][1]) * sub);
        for x in min_x..=max_x {
            if weights[0] - bias[0] >= 0 && weights[1] - bias[1] >= 0 && weights[2] - bias[2] >= 0 {
                let (l0, l1) = (weights[0] as f32 * inverse_area, weights[1] as f32 * inverse_area);
                let uv = uv0 * l0 + uv1 * l1 + uv2 * (1.0 - l0 - l1);
                let colour = texture.sample(uv.x, uv.y);
                over(&mut band.pixels[row + x as usize], colour, 1.0);
            }
            for k in 0..3 {
                weights[k] += steps[k];
            }
        }
    }
}

/// Pixel coverage of a shape whose edge is `distance` pixels away (positive inside): a one-pixel
/// linear ramp, the box filter's answer for a straight edge.
#[inline]
fn ramp(distance: f32) -> f32 {
    (distance + 0.5).clamp(0.0, 1.0)
}

/// An antialiased disc, centre and radius in canvas pixels.
pub fn disc(band: &mut Band, centre: Vec2, radius: f32, colour: [f32; 4]) {
    let reach = radius + 1.0;
    let rows = band_rows(band, centre.y - reach, centre.y + reach);
    let columns =
        (((centre.x - reach).floor() as i64).max(0), ((centre.x + reach).ceil() as i64).min(band.width as i64 - 1));
    for y in rows.0..=rows.1 {
        for x in columns.0..=columns.1 {
            let distance = radius - (Vec2::new(x as f32 + 0.5, y as f32 + 0.5) - centre).length();
            let coverage = ramp(distance);
            if coverage > 0.0 {
                band.blend(x, y, colour, coverage);
            }
        }
    }
}

/// An antialiased polyline `width` pixels wide with round joins. Each pixel takes the coverage of
/// its nearest link, so joints are not blended twice.
pub fn polyline(band: &mut Band, points: &[Vec2], width: f32, colour: [f32; 4]) {
    if points.is_empty() {
        return;
    }
    let half = 0.5 * width;
    let (low, high) = points.iter().fold((points[0], points[0]), |(low, high), &p| (low.min(p), high.max(p)));
    let reach = half + 1.0;
    let rows = band_rows(band, low.y - reach, high.y + reach);
    let columns =
        (((low.x - reach).floor() as i64).max(0), ((high.x + reach).ceil() as i64).min(band.width as i64 - 1));
    if columns.0 > columns.1 {
        return;
    }
    for y in rows.0..=rows.1 {
        let centre_y = y as f32 + 0.5;
        for x in columns.0..=columns.1 {
            let p = Vec2::new(x as f32 + 0.5, centre_y);
            let nearest = if points.len() == 1 {
                (p - points[0]).length()
            } else {
                points.windows(2).map(|link| distance_to_segment(p, link[0], link[1])).fold(f32::INFINITY, f32::min)
            };
            let coverage = ramp(half - nearest);
            if coverage > 0.0 {
                band.blend(x, y, colour, coverage);
            }
        }
    }
}

fn distance_to_segment(p: Vec2, a: Vec2, b: Vec2) -> f32 {
    let along = b - a;
    let length_squared = along.length_squared();
    let t = if length_squared > 0.0 { ((p - a).dot(along) / length_squared).clamp(0.0, 1.0) } else { 0.0 };
    (p - (a + along * t)).length()
}

/// The band's rows (inclusive) that the canvas span `top..bottom` touches; empty as (1, 0).
fn band_rows(band: &Band, top: f32, bottom: f32) -> (i64, i64) {
    let first = (top.floor() as i64).max(i64::from(band.top));
    let last = (bottom.ceil() as i64).min(i64::from(band.top) + i64::from(band.rows()) - 1);
    if first > last { (1, 0) } else { (first, last) }
}

/// An axis-aligned rectangle outline one pixel wide, corners in canvas pixels.
pub fn rectangle_outline(band: &mut Band, min: Vec2, max: Vec2, colour: [f32; 4]) {
    let corners = [min, Vec2::new(max.x, min.y), max, Vec2::new(min.x, max.y), min];
    polyline(band, &corners, 1.0, colour);
}

/// ASCII text in the 8x8 public-domain font of `font8x8`, `scale` canvas pixels per font pixel;
/// other characters show as '?'.
pub fn text(band: &mut Band, x: i64, y: i64, string: &str, scale: u32, colour: [f32; 4]) {
    let scale = i64::from(scale.max(1));
    for (index, character) in string.chars().enumerate() {
        let code = if character.is_ascii() { character as usize } else { '?' as usize };
        let glyph = font8x8::legacy::BASIC_LEGACY[code];
        let left = x + 8 * scale * index as i64;
        for (row, bits) in glyph.iter().enumerate() {
            for column in 0..8 {
                if bits & (1 << column) != 0 {
                    for dy in 0..scale {
                        for dx in 0..scale {
                            band.blend(left + column * scale + dx, y + row as i64 * scale + dy, colour, 1.0);
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::preview::render::canvas::Canvas;
    use rayon::prelude::*;

    fn flat(alpha: f32) -> Texture {
        Texture { width: 1, height: 1, texels: vec![[alpha, alpha, alpha, alpha]] }
    }

    /// Draws triangles at half opacity: a pixel covered once has alpha 0.5, twice 0.75, never 0.
    fn coverage_of(triangles: &[[Vec2; 3]], size: u32) -> Canvas {
        let mut canvas = Canvas::new(size, size);
        let texture = flat(0.5);
        canvas.par_bands().for_each(|mut band| {
            for triangle in triangles {
                let vertices = triangle.map(|position| Vertex { position, uv: Vec2::splat(0.5) });
                textured_triangle(&mut band, vertices, &texture);
            }
        });
        canvas
    }

    #[test]
    fn a_fan_of_triangles_covers_every_pixel_of_its_polygon_exactly_once() {
        // A fan around an off-grid centre, with vertices on pixel centres, edges and corners (the
        // cases the fill rule decides), wound both ways.
        let centre = Vec2::new(20.5, 19.25);
        let rim: Vec<Vec2> =
            [(4.5, 4.5), (20.0, 2.0), (36.5, 4.0), (38.0, 20.5), (36.0, 36.0), (20.5, 38.5), (3.0, 36.5), (2.0, 20.0)]
                .iter()
                .map(|&(x, y)| Vec2::new(x, y))
                .collect();
        let triangles: Vec<[Vec2; 3]> = (0..rim.len())
            .map(|k| {
                let (a, b) = (rim[k], rim[(k + 1) % rim.len()]);
                if k % 2 == 0 { [centre, a, b] } else { [b, a, centre] }
            })
            .collect();
        let canvas = coverage_of(&triangles, 40);
        let inside = |p: Vec2| {
            (0..rim.len()).all(|k| {
                let (a, b) = (rim[k], rim[(k + 1) % rim.len()]);
                (b - a).perp_dot(p - a) > 1e-3
            })
        };
        let mut interior = 0;
        for y in 0..40 {
            for x in 0..40 {
                let alpha = canvas.get(x, y)[3];
                assert!(alpha == 0.0 || alpha == 0.5, "pixel ({x}, {y}) blended twice: {alpha}");
                if inside(Vec2::new(x as f32 + 0.5, y as f32 + 0.5)) {
                    assert_eq!(alpha, 0.5, "pixel ({x}, {y}) inside the polygon is a crack");
                    interior += 1;
                }
            }
        }
        assert!(interior > 900, "{interior}");
    }

    #[test]
    fn a_quad_split_along_a_diagonal_through_pixel_centres_has_no_seam() {
        // The diagonal passes exactly through the centres of the pixels (k, k).
        let (a, b, c, d) = (Vec2::new(0.0, 0.0), Vec2::new(16.0, 0.0), Vec2::new(16.0, 16.0), Vec2::new(0.0, 16.0));
        let canvas = coverage_of(&[[a, b, c], [a, c, d]], 16);
        assert!(canvas.pixels.iter().all(|pixel| pixel[3] == 0.5));
    }

    #[test]
    fn bilinear_sampling_hits_texel_centres_and_interpolates_between_them() {
        let texture = Texture { width: 2, height: 1, texels: vec![[0.0; 4], [1.0; 4]] };
        assert_eq!(texture.sample(0.5, 0.5), [0.0; 4]);
        assert_eq!(texture.sample(1.5, 0.5), [1.0; 4]);
        assert_eq!(texture.sample(1.0, 0.5), [0.5; 4]);
        // Clamped beyond the outer centres.
        assert_eq!(texture.sample(-3.0, 0.5), [0.0; 4]);
        let straight = Texture::from_rgba8(1, 1, &[255, 0, 0, 128], false);
        let alpha = 128.0 / 255.0;
        assert_eq!(straight.texels[0], [alpha, 0.0, 0.0, alpha]);
    }

    #[test]
    fn an_antialiased_disc_covers_its_area() {
        let mut canvas = Canvas::new(32, 32);
        canvas.par_bands().for_each(|mut band| disc(&mut band, Vec2::new(16.3, 15.8), 7.0, [1.0; 4]));
        let area: f32 = canvas.pixels.iter().map(|pixel| pixel[3]).sum();
        let exact = std::f32::consts::PI * 49.0;
        assert!((area - exact).abs() < 0.01 * exact, "{area} vs {exact}");
    }
}
