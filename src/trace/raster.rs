//! Float RGBA rasters and the samplers tracing uses: bicubic (Keys, a = -0.5) and bilinear, with
//! pixel centres at integer + 0.5 and transparent black beyond the border.

use image::{DynamicImage, RgbaImage};

/// Premultiplied RGBA in [0, 1], row-major, top row first. Colour values are the stored (gamma
/// encoded) values of the source image: sprig resamples them as they are, like a GPU without
/// sRGB textures does.
#[derive(Debug, Clone, PartialEq)]
pub struct Raster {
    pub width: usize,
    pub height: usize,
    pub pixels: Vec<[f32; 4]>,
}

impl Raster {
    pub fn new(width: usize, height: usize) -> Self {
        Self { width, height, pixels: vec![[0.0; 4]; width * height] }
    }

    /// Premultiplies a decoded image.
    pub fn from_image(image: &DynamicImage) -> Self {
        let rgba = image.to_rgba32f();
        let pixels = rgba
            .pixels()
            .map(|pixel| {
                let [r, g, b, a] = pixel.0;
                let a = a.clamp(0.0, 1.0);
                [r.clamp(0.0, 1.0) * a, g.clamp(0.0, 1.0) * a, b.clamp(0.0, 1.0) * a, a]
            })
            .collect();
        Self { width: rgba.width() as usize, height: rgba.height() as usize, pixels }
    }

    pub fn get(&self, x: usize, y: usize) -> [f32; 4] {
        self.pixels[y * self.width + x]
    }

    pub fn set(&mut self, x: usize, y: usize, value: [f32; 4]) {
        self.pixels[y * self.width + x] = value;
    }

    /// Pixel (x, y) with transparent black outside the image.
    fn texel(&self, x: i64, y: i64) -> [f32; 4] {
        if x < 0 || y < 0 || x >= self.width as i64 || y >= self.height as i64 {
            [0.0; 4]
        } else {
            self.pixels[y as usize * self.width + x as usize]
        }
    }

    /// Alpha of pixel (x, y), 0 outside.
    pub fn alpha(&self, x: i64, y: i64) -> f32 {
        self.texel(x, y)[3]
    }

    /// Bicubic (Keys cubic convolution, a = -0.5) at image point (x, y), pixel centres at +0.5.
    pub fn bicubic(&self, x: f64, y: f64) -> [f32; 4] {
        let (fx, fy) = (x - 0.5, y - 0.5);
        let (ix, iy) = (fx.floor(), fy.floor());
        let (tx, ty) = (fx - ix, fy - iy);
        let (wx, wy) = (keys_weights(tx), keys_weights(ty));
        let (ix, iy) = (ix as i64, iy as i64);
        let mut sum = [0.0f64; 4];
        for (j, weight_y) in wy.iter().enumerate() {
            let mut row = [0.0f64; 4];
            for (i, weight_x) in wx.iter().enumerate() {
                let texel = self.texel(ix - 1 + i as i64, iy - 1 + j as i64);
                for channel in 0..4 {
                    row[channel] += weight_x * f64::from(texel[channel]);
                }
            }
            for channel in 0..4 {
                sum[channel] += weight_y * row[channel];
            }
        }
        sum.map(|value| value as f32)
    }

    /// Bilinear at image point (x, y), pixel centres at +0.5.
    pub fn bilinear(&self, x: f64, y: f64) -> [f32; 4] {
        let (fx, fy) = (x - 0.5, y - 0.5);
        let (ix, iy) = (fx.floor(), fy.floor());
        let (tx, ty) = ((fx - ix) as f32, (fy - iy) as f32);
        let (ix, iy) = (ix as i64, iy as i64);
        let (a, b, c, d) =
            (self.texel(ix, iy), self.texel(ix + 1, iy), self.texel(ix, iy + 1), self.texel(ix + 1, iy + 1));
        mix_bilinear([a, b, c, d], tx, ty)
    }

    /// Bilinear alpha only (the thickness measure and the ray casts use it).
    pub fn alpha_bilinear(&self, x: f64, y: f64) -> f64 {
        let (fx, fy) = (x - 0.5, y - 0.5);
        let (ix, iy) = (fx.floor(), fy.floor());
        let (tx, ty) = (fx - ix, fy - iy);
        let (ix, iy) = (ix as i64, iy as i64);
        let (a, b, c, d) = (
            f64::from(self.alpha(ix, iy)),
            f64::from(self.alpha(ix + 1, iy)),
            f64::from(self.alpha(ix, iy + 1)),
            f64::from(self.alpha(ix + 1, iy + 1)),
        );
        let top = a + (b - a) * tx;
        let bottom = c + (d - c) * tx;
        top + (bottom - top) * ty
    }

    /// Rounds to 8-bit straight (un-premultiplied) RGBA.
    pub fn to_straight_rgba8(&self) -> RgbaImage {
        RgbaImage::from_fn(self.width as u32, self.height as u32, |x, y| {
            image::Rgba(straight_rgba8(self.get(x as usize, y as usize)))
        })
    }
}

/// Cubic B-spline interpolation coefficients of a raster (Unser, Aldroubi and Eden, "B-spline
/// signal processing", IEEE Trans. Signal Processing 41(2), 1993): the raster is prefiltered once
/// so that the cubic B-spline through the coefficients interpolates every pixel exactly. Its
/// frequency response is far flatter than cubic convolution's, which matters where a bend
/// compresses the painted texture towards the inner edge.
#[derive(Debug, Clone)]
pub struct BSplineImage {
    width: usize,
    height: usize,
    /// Zero (transparent) border added around the raster before prefiltering.
    pad: usize,
    coefficients: Vec<[f32; 4]>,
}

impl BSplineImage {
    pub fn new(raster: &Raster) -> Self {
        let pad = 8;
        let (width, height) = (raster.width + 2 * pad, raster.height + 2 * pad);
        let mut data = vec![[0.0f64; 4]; width * height];
        for y in 0..raster.height {
            for x in 0..raster.width {
                data[(y + pad) * width + x + pad] = raster.get(x, y).map(f64::from);
            }
        }
        let mut line = Vec::new();
        for y in 0..height {
            line.clear();
            line.extend_from_slice(&data[y * width..(y + 1) * width]);
            prefilter(&mut line);
            data[y * width..(y + 1) * width].copy_from_slice(&line);
        }
        for x in 0..width {
            line.clear();
            line.extend((0..height).map(|y| data[y * width + x]));
            prefilter(&mut line);
            for (y, value) in line.iter().enumerate() {
                data[y * width + x] = *value;
            }
        }
        let coefficients = data.iter().map(|value| value.map(|channel| channel as f32)).collect();
        Self { width, height, pad, coefficients }
    }

    /// The interpolated premultiplied value at image point (x, y), pixel centres at +0.5.
    pub fn sample(&self, x: f64, y: f64) -> [f32; 4] {
        let (fx, fy) = (x - 0.5 + self.pad as f64, y - 0.5 + self.pad as f64);
        let (ix, iy) = (fx.floor(), fy.floor());
        let (wx, wy) = (bspline_weights(fx - ix), bspline_weights(fy - iy));
        let (ix, iy) = (ix as i64, iy as i64);
        let mut sum = [0.0f64; 4];
        for (j, weight_y) in wy.iter().enumerate() {
            let row = (iy - 1 + j as i64).clamp(0, self.height as i64 - 1) as usize;
            let mut partial = [0.0f64; 4];
            for (i, weight_x) in wx.iter().enumerate() {
                let column = (ix - 1 + i as i64).clamp(0, self.width as i64 - 1) as usize;
                let value = self.coefficients[row * self.width + column];
                for channel in 0..4 {
                    partial[channel] += weight_x * f64::from(value[channel]);
                }
            }
            for channel in 0..4 {
                sum[channel] += weight_y * partial[channel];
            }
        }
        sum.map(|value| value as f32)
    }
}

/// In-place cubic B-spline prefilter of one line, mirror boundaries (pole sqrt(3) - 2).
fn prefilter(line: &mut [[f64; 4]]) {
    let n = line.len();
    if n < 2 {
        return;
    }
    let z = 3f64.sqrt() - 2.0;
    let gain = 6.0;
    for value in line.iter_mut() {
        for channel in value.iter_mut() {
            *channel *= gain;
        }
    }
    // Causal initialisation: the mirrored sum, truncated where z^k is negligible.
    let horizon = n.min(30);
    let mut initial = [0.0f64; 4];
    let mut power = 1.0;
    for value in line.iter().take(horizon) {
        for channel in 0..4 {
            initial[channel] += power * value[channel];
        }
        power *= z;
    }
    line[0] = initial;
    for k in 1..n {
        for channel in 0..4 {
            line[k][channel] += z * line[k - 1][channel];
        }
    }
    let last = line[n - 1];
    let before = line[n - 2];
    for channel in 0..4 {
        line[n - 1][channel] = (z / (z * z - 1.0)) * (last[channel] + z * before[channel]);
    }
    for k in (0..n - 1).rev() {
        for channel in 0..4 {
            line[k][channel] = z * (line[k + 1][channel] - line[k][channel]);
        }
    }
}

/// Cubic B-spline weights for taps at -1, 0, 1, 2 around a fraction t.
fn bspline_weights(t: f64) -> [f64; 4] {
    let u = 1.0 - t;
    [
        u * u * u / 6.0,
        (4.0 - 6.0 * t * t + 3.0 * t * t * t) / 6.0,
        (4.0 - 6.0 * u * u + 3.0 * u * u * u) / 6.0,
        t * t * t / 6.0,
    ]
}

/// Premultiplied float RGBA to straight 8-bit RGBA (colour of a transparent pixel is black).
pub fn straight_rgba8(pixel: [f32; 4]) -> [u8; 4] {
    let alpha = pixel[3].clamp(0.0, 1.0);
    let colour = |value: f32| if alpha > 0.0 { (value / alpha).clamp(0.0, 1.0) } else { 0.0 };
    let byte = |value: f32| (value * 255.0).round() as u8;
    [byte(colour(pixel[0])), byte(colour(pixel[1])), byte(colour(pixel[2])), byte(alpha)]
}

/// The four Keys (1981) cubic convolution weights for taps at -1, 0, 1, 2 around a fraction t.
fn keys_weights(t: f64) -> [f64; 4] {
    const A: f64 = -0.5;
    let near = |x: f64| ((A + 2.0) * x - (A + 3.0)) * x * x + 1.0;
    let far = |x: f64| ((A * x - 5.0 * A) * x + 8.0 * A) * x - 4.0 * A;
    [far(1.0 + t), near(t), near(1.0 - t), far(2.0 - t)]
}

/// PSNR in dB of two equally long sample sets with values in [0, 1]; infinite when identical.
pub fn psnr(mean_squared_error: f64) -> f64 {
    if mean_squared_error <= 0.0 { f64::INFINITY } else { 10.0 * (1.0 / mean_squared_error).log10() }
}

/// The bilinear blend of four RGBA texels (top left, top right, bottom left, bottom right) at
/// fractions `tx` across and `ty` down.
#[inline]
pub fn mix_bilinear([a, b, c, d]: [[f32; 4]; 4], tx: f32, ty: f32) -> [f32; 4] {
    let mut out = [0.0; 4];
    for channel in 0..4 {
        let top = a[channel] + (b[channel] - a[channel]) * tx;
        let bottom = c[channel] + (d[channel] - c[channel]) * tx;
        out[channel] = top + (bottom - top) * ty;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ramp() -> Raster {
        let mut raster = Raster::new(8, 8);
        for y in 0..8 {
            for x in 0..8 {
                let value = (x as f32 + 2.0 * y as f32) / 32.0;
                raster.set(x, y, [value, value, value, 1.0]);
            }
        }
        raster
    }

    #[test]
    fn samplers_return_the_pixel_at_its_centre() {
        let raster = ramp();
        assert_eq!(raster.bicubic(3.5, 4.5), raster.get(3, 4));
        assert_eq!(raster.bilinear(3.5, 4.5), raster.get(3, 4));
    }

    #[test]
    fn bicubic_reproduces_a_linear_ramp_between_centres() {
        let raster = ramp();
        let sample = raster.bicubic(3.75, 4.25);
        let expected = ((3.75 - 0.5) + 2.0 * (4.25 - 0.5)) / 32.0;
        assert!((f64::from(sample[0]) - expected).abs() < 1e-6, "{sample:?} vs {expected}");
    }

    #[test]
    fn keys_weights_sum_to_one() {
        for step in 0..=10 {
            let sum: f64 = keys_weights(step as f64 / 10.0).iter().sum();
            assert!((sum - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn the_b_spline_interpolates_every_pixel_and_a_linear_ramp() {
        let raster = ramp();
        let spline = BSplineImage::new(&raster);
        for (x, y) in [(3, 4), (0, 0), (7, 7)] {
            let value = spline.sample(x as f64 + 0.5, y as f64 + 0.5);
            for channel in 0..4 {
                assert!((value[channel] - raster.get(x, y)[channel]).abs() < 1e-5, "({x}, {y}): {value:?}");
            }
        }
        // Away from the transparent border a linear ramp is reproduced between the centres.
        let mut wide = Raster::new(64, 64);
        for y in 0..64 {
            for x in 0..64 {
                let value = (x as f32 + 2.0 * y as f32) / 256.0;
                wide.set(x, y, [value, value, value, 1.0]);
            }
        }
        let sample = BSplineImage::new(&wide).sample(30.75, 31.25);
        let expected = ((30.75 - 0.5) + 2.0 * (31.25 - 0.5)) / 256.0;
        assert!((f64::from(sample[0]) - expected).abs() < 1e-5, "{sample:?} vs {expected}");
    }

    #[test]
    fn beyond_the_border_is_transparent() {
        let raster = ramp();
        assert_eq!(raster.bilinear(-3.0, 2.0), [0.0; 4]);
        assert_eq!(raster.alpha_bilinear(0.0, 4.5), 0.5);
    }
}
