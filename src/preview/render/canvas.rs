//! The canvas (premultiplied float RGBA) and the camera that maps world units to its pixels.

use glam::Vec2;
use rayon::prelude::*;

/// Rows per band of parallel work: every band draws every primitive clipped to itself, in the same
/// order, so the pixels do not depend on how bands are spread over threads.
pub const BAND_ROWS: u32 = 32;

/// Premultiplied RGBA in [0, 1], row-major, top row first. Colours are the stored (gamma encoded)
/// values, blended as they are, as a GPU without sRGB targets does.
#[derive(Debug, Clone, PartialEq)]
pub struct Canvas {
    pub width: u32,
    pub height: u32,
    pub pixels: Vec<[f32; 4]>,
}

impl Canvas {
    /// A transparent canvas.
    pub fn new(width: u32, height: u32) -> Self {
        Self { width, height, pixels: vec![[0.0; 4]; width as usize * height as usize] }
    }

    pub fn get(&self, x: u32, y: u32) -> [f32; 4] {
        self.pixels[(y * self.width + x) as usize]
    }

    /// The canvas cut into bands of `BAND_ROWS` rows, each with its first row, in parallel.
    pub fn par_bands(&mut self) -> impl IndexedParallelIterator<Item = Band<'_>> {
        let width = self.width;
        self.pixels.par_chunks_mut((width * BAND_ROWS) as usize).enumerate().map(move |(index, pixels)| Band {
            width,
            top: index as u32 * BAND_ROWS,
            pixels,
        })
    }

    /// Straight-alpha RGBA8, the form PNG stores.
    pub fn to_rgba8(&self) -> Vec<u8> {
        self.pixels.iter().flat_map(|&pixel| straight_rgba8(pixel)).collect()
    }

    /// RGB8 over black (for opaque canvases).
    pub fn to_rgb8(&self) -> Vec<u8> {
        self.pixels.iter().flat_map(|pixel| [0, 1, 2].map(|c| unit_byte(pixel[c]))).collect()
    }
}

/// A run of whole rows of a [`Canvas`].
#[derive(Debug)]
pub struct Band<'a> {
    pub width: u32,
    /// Canvas row of the band's first row.
    pub top: u32,
    pub pixels: &'a mut [[f32; 4]],
}

impl Band<'_> {
    pub fn rows(&self) -> u32 {
        self.pixels.len() as u32 / self.width.max(1)
    }

    /// Source-over of a premultiplied colour at canvas pixel (x, y) with extra coverage `alpha`;
    /// pixels outside the band are ignored.
    #[inline]
    pub fn blend(&mut self, x: i64, y: i64, colour: [f32; 4], alpha: f32) {
        let row = y - i64::from(self.top);
        if x < 0 || row < 0 || x >= i64::from(self.width) || row >= i64::from(self.rows()) {
            return;
        }
        let pixel = &mut self.pixels[row as usize * self.width as usize + x as usize];
        over(pixel, colour, alpha);
    }
}

/// Source-over: `pixel = colour * alpha + pixel * (1 - colour.a * alpha)`, premultiplied.
#[inline]
pub fn over(pixel: &mut [f32; 4], colour: [f32; 4], alpha: f32) {
    let keep = 1.0 - colour[3] * alpha;
    for channel in 0..4 {
        pixel[channel] = colour[channel] * alpha + pixel[channel] * keep;
    }
}

#[inline]
fn unit_byte(value: f32) -> u8 {
    (value.clamp(0.0, 1.0) * 255.0).round() as u8
}

/// Premultiplied float RGBA to straight 8-bit RGBA (a transparent pixel is transparent black).
pub fn straight_rgba8(pixel: [f32; 4]) -> [u8; 4] {
    let alpha = pixel[3].clamp(0.0, 1.0);
    let colour = |value: f32| if alpha > 0.0 { value / alpha } else { 0.0 };
    [unit_byte(colour(pixel[0])), unit_byte(colour(pixel[1])), unit_byte(colour(pixel[2])), unit_byte(alpha)]
}

/// An opaque colour from 8-bit sRGB values, premultiplied (alpha 1).
pub const fn rgb(r: u8, g: u8, b: u8) -> [f32; 4] {
    [r as f32 / 255.0, g as f32 / 255.0, b as f32 / 255.0, 1.0]
}

/// World to canvas: `pixel = (world - origin) * zoom`. Both have y down (the runtime's convention,
/// see `sprig_runtime::format`), so nothing flips.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    /// World position of the canvas's top-left corner.
    pub origin: Vec2,
    /// Canvas pixels per world unit.
    pub zoom: f32,
    pub width: u32,
    pub height: u32,
}

impl Camera {
    /// The camera that shows the world box `min..max` whole and centred on a `width` x `height`
    /// canvas, with `margin` pixels kept free on every side.
    pub fn fit(min: Vec2, max: Vec2, width: u32, height: u32, margin: f32) -> Self {
        let size = (max - min).max(Vec2::splat(1e-3));
        let room = (Vec2::new(width as f32, height as f32) - 2.0 * margin).max(Vec2::ONE);
        let zoom = (room / size).min_element();
        let centre = 0.5 * (min + max);
        let origin = centre - 0.5 * Vec2::new(width as f32, height as f32) / zoom;
        Self { origin, zoom, width, height }
    }

    pub fn to_pixels(&self, world: Vec2) -> Vec2 {
        (world - self.origin) * self.zoom
    }

    pub fn to_world(&self, pixels: Vec2) -> Vec2 {
        pixels / self.zoom + self.origin
    }
}
