//! Distance-field terrain: bilinear sampling, the 4-sample normal, push-out, and the drawing
//! helpers the preview uses (docs/techniques.md §1.2-§1.4, §8.6).
//!
//! A field stores signed distances in texels of its own level, positive inside the terrain (see
//! [`crate::format::sdf`]). Texel (i, j) holds the distance at its centre (i + 0.5, j + 0.5).

use glam::Vec2;

/// Offset, in texels, of the 4 samples the normal is computed from (docs/techniques.md §1.4). One
/// texel keeps the A8 quantisation error of the difference at step / 2 per component while staying
/// local enough for curved terrain; see the resolution and accuracy measurements in the check.
pub const NORMAL_SAMPLE_OFFSET: f32 = 1.0;

/// A signed distance field in texel units, decoded from whatever the file stored.
#[derive(Debug, Clone, PartialEq)]
pub struct DistanceField {
    width: u32,
    height: u32,
    distances: Vec<f32>,
    /// Size of one quantisation step in texels when the field came from 8-bit texels.
    quantisation_step: Option<f32>,
    /// Largest difference between horizontally and between vertically adjacent texels: they bound
    /// the partial derivatives of the bilinear interpolant (see [`Self::slope_bound`]).
    steepest: [f32; 2],
}

impl DistanceField {
    /// A field from raw distances, top row first. Returns `None` when the sizes disagree or the
    /// field is empty; the loader has checked both before calling.
    pub fn from_distances(width: u32, height: u32, distances: Vec<f32>) -> Option<Self> {
        let expected = (width as usize).checked_mul(height as usize)?;
        (expected > 0 && distances.len() == expected).then(|| {
            let steepest = steepest_differences(width as usize, &distances);
            Self { width, height, distances, quantisation_step: None, steepest }
        })
    }

    /// A field from A8 bytes with the sidecar's spread (in this level's texels).
    pub fn from_a8(width: u32, height: u32, bytes: &[u8], spread: f32) -> Option<Self> {
        let distances = bytes.iter().map(|&byte| crate::format::sdf::decode_a8(byte, spread)).collect();
        let mut field = Self::from_distances(width, height, distances)?;
        field.quantisation_step = Some(crate::format::sdf::a8_step(spread));
        Some(field)
    }

    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }

    pub fn distances(&self) -> &[f32] {
        &self.distances
    }

    /// The A8 step in texels, `None` for a float field.
    pub fn quantisation_step(&self) -> Option<f32> {
        self.quantisation_step
    }

    /// Bilinear distance at a point in texel coordinates. Beyond the outermost texel centres the
    /// field continues as the border value minus the distance past it, so that beyond the image is
    /// outside, as the sign convention says, and the value stays continuous.
    pub fn sample(&self, point: Vec2) -> f32 {
        let (last_column, last_row) = (self.width - 1, self.height - 1);
        let low = Vec2::splat(0.5);
        let high = Vec2::new(self.width as f32 - 0.5, self.height as f32 - 0.5);
        let clamped = point.clamp(low, high);
        let beyond = point - clamped;
        let outside = if beyond == Vec2::ZERO { 0.0 } else { beyond.length() };
        let x = clamped.x - 0.5;
        let y = clamped.y - 0.5;
        // Both are in [0, last] after the clamp, so truncation is floor (and avoids a libm call on
        // targets without SSE4.1); u32 rather than usize converts in fewer instructions.
        let (i, j) = ((x as u32).min(last_column), (y as u32).min(last_row));
        let (fx, fy) = (x - i as f32, y - j as f32);
        let (i1, j1) = ((i + 1).min(last_column) as usize, (j + 1).min(last_row) as usize);
        let (i, j, width) = (i as usize, j as usize, self.width as usize);
        // Whole rows, so that the four lookups need no bounds checks of their own.
        let (row, row1) = (&self.distances[j * width..][..width], &self.distances[j1 * width..][..width]);
        let top = row[i] * (1.0 - fx) + row[i1] * fx;
        let bottom = row1[i] * (1.0 - fx) + row1[i1] * fx;
        top * (1.0 - fy) + bottom * fy - outside
    }

    /// Central-difference gradient from 4 samples at `offset` texels around the point
    /// (docs/techniques.md §1.4). Points into the terrain (distances grow inwards).
    pub fn gradient(&self, point: Vec2, offset: f32) -> Vec2 {
        let dx = Vec2::new(offset, 0.0);
        let dy = Vec2::new(0.0, offset);
        Vec2::new(self.sample(point + dx) - self.sample(point - dx), self.sample(point + dy) - self.sample(point - dy))
            / (2.0 * offset)
    }

    /// Unit normal pointing out of the terrain, from [`Self::gradient`] with
    /// [`NORMAL_SAMPLE_OFFSET`]. Where the field is flat (a medial ridge, a constant region) the
    /// direction is undefined and this returns `-y` (up on screen), a deterministic fallback.
    pub fn outward_normal(&self, point: Vec2) -> Vec2 {
        let gradient = -self.gradient(point, NORMAL_SAMPLE_OFFSET);
        gradient.try_normalize().unwrap_or(Vec2::NEG_Y)
    }

    /// One projection of a point out of the terrain: moves it along the outward normal by its
    /// depth, so that it lands on the zero level set to first order. Points outside are returned
    /// unchanged.
    pub fn project_out(&self, point: Vec2) -> Vec2 {
        let depth = self.sample(point);
        if depth <= 0.0 { point } else { point + depth * self.outward_normal(point) }
    }

    /// The same distance function sampled `factor` times more coarsely, in coarse texels: what a
    /// field of lower resolution would store (docs/techniques.md §8.6). A factor of 1 returns a
    /// copy.
    pub fn decimate(&self, factor: u32) -> DistanceField {
        let factor = factor.max(1);
        let width = self.width.div_ceil(factor);
        let height = self.height.div_ceil(factor);
        let scale = factor as f32;
        let mut distances = Vec::with_capacity(width as usize * height as usize);
        for j in 0..height {
            for i in 0..width {
                let centre = Vec2::new(i as f32 + 0.5, j as f32 + 0.5) * scale;
                distances.push(self.sample(centre) / scale);
            }
        }
        let steepest = steepest_differences(width as usize, &distances);
        DistanceField {
            width,
            height,
            distances,
            quantisation_step: self.quantisation_step.map(|step| step / scale),
            steepest,
        }
    }

    /// A Lipschitz constant of [`Self::sample`]: `|sample(p) - sample(q)| <= bound * |p - q|` for
    /// any two points, in texels per texel (so also in world units per world unit). Inside the box
    /// of texel centres, the bilinear interpolant's partial derivatives are bounded by the largest
    /// differences between adjacent texels, `Lx` and `Ly`, so its gradient by `sqrt(Lx^2 + Ly^2)`
    /// ([`Self::slope_bound_inside`]); beyond the box the clamped lookup moves less than the point
    /// and the distance past the box is 1-Lipschitz, which adds at most 1. A true distance field
    /// has `Lx, Ly <= 1`. Infinite when the field holds a non-finite value.
    pub fn slope_bound(&self) -> f32 {
        self.slope_bound_inside() + 1.0
    }

    /// The same bound for two points that both lie inside the box of texel centres,
    /// `[0.5, width - 0.5] x [0.5, height - 0.5]`: the segment between them stays inside, where
    /// only the interpolant changes.
    pub fn slope_bound_inside(&self) -> f32 {
        let [x, y] = self.steepest;
        x.hypot(y)
    }

    /// Memory of this field's texels at 8 bits each (the A8 payload of level 0).
    pub fn a8_bytes(&self) -> u64 {
        u64::from(self.width) * u64::from(self.height)
    }
}

/// Largest `|d[i + 1] - d[i]|` along rows and `|d[i + width] - d[i]|` along columns; infinite
/// when any distance is not finite, so that a bound built on it never claims anything.
fn steepest_differences(width: usize, distances: &[f32]) -> [f32; 2] {
    if distances.iter().any(|d| !d.is_finite()) {
        return [f32::INFINITY; 2];
    }
    let along_rows =
        distances.chunks_exact(width).flat_map(|row| row.windows(2).map(|w| (w[1] - w[0]).abs())).fold(0.0, f32::max);
    let along_columns = distances
        .chunks_exact(width)
        .zip(distances.chunks_exact(width).skip(1))
        .flat_map(|(row, next)| row.iter().zip(next).map(|(a, b)| (b - a).abs()))
        .fold(0.0, f32::max);
    [along_rows, along_columns]
}

/// A field placed in the world: `texel_size` world units per texel, texel (0, 0)'s corner at
/// `origin`.
#[derive(Debug, Clone, PartialEq)]
pub struct Terrain {
    pub field: DistanceField,
    pub texel_size: f32,
    pub origin: Vec2,
}

impl Terrain {
    pub fn new(field: DistanceField, texel_size: f32, origin: Vec2) -> Self {
        Self { field, texel_size, origin }
    }

    pub fn to_texels(&self, world: Vec2) -> Vec2 {
        (world - self.origin) / self.texel_size
    }

    pub fn to_world(&self, texels: Vec2) -> Vec2 {
        texels * self.texel_size + self.origin
    }

    /// How far `world` lies inside the terrain, in world units (negative outside).
    pub fn depth(&self, world: Vec2) -> f32 {
        self.field.sample(self.to_texels(world)) * self.texel_size
    }

    /// Outward unit normal at `world`.
    pub fn outward_normal(&self, world: Vec2) -> Vec2 {
        self.field.outward_normal(self.to_texels(world))
    }

    /// True when the disc of `radius` around `world` lies inside the box of texel centres, where
    /// [`DistanceField::slope_bound_inside`] holds.
    pub fn contains_disc(&self, world: Vec2, radius: f32) -> bool {
        let low = self.to_world(Vec2::splat(0.5));
        let high = self.to_world(Vec2::new(self.field.width as f32 - 0.5, self.field.height as f32 - 0.5));
        let (near, far) = (low.min(high), low.max(high));
        (world - radius).cmpge(near).all() && (world + radius).cmple(far).all()
    }
}

/// Half-width, in texels, of the anti-aliasing ramp for a field drawn at `zoom` screen pixels per
/// texel (docs/techniques.md §1.3): one screen pixel of ramp, so magnified edges stay one pixel
/// soft and minified ones do not shimmer.
pub fn antialias_half_width(zoom: f32) -> f32 {
    0.5 / zoom.max(1e-6)
}

/// The same half-width in the normalised units of an A8 texel (0..1, edge at 0.5), what a shader
/// compares the raw sample against.
pub fn antialias_half_width_normalised(zoom: f32, spread: f32) -> f32 {
    antialias_half_width(zoom) * 0.5 / spread
}

/// Coverage in [0, 1] of a pixel whose centre has signed distance `distance` texels, drawn at
/// `zoom`: a smoothstep across the anti-aliasing ramp.
pub fn coverage(distance: f32, zoom: f32) -> f32 {
    let half = antialias_half_width(zoom);
    let t = ((distance + half) / (2.0 * half)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Alpha-tested magnification (docs/techniques.md §1.2, Green 2007): sample the field bilinearly at
/// the centre of each pixel of an image `factor` times larger and keep the pixels whose distance is
/// at least 0. Returns one byte per magnified pixel, 255 inside, 0 outside, top row first.
pub fn magnify_alpha_tested(field: &DistanceField, factor: u32) -> Vec<u8> {
    let factor = factor.max(1);
    let width = field.width() * factor;
    let height = field.height() * factor;
    let scale = 1.0 / factor as f32;
    let mut pixels = Vec::with_capacity(width as usize * height as usize);
    for y in 0..height {
        for x in 0..width {
            let point = Vec2::new(x as f32 + 0.5, y as f32 + 0.5) * scale;
            pixels.push(if field.sample(point) >= 0.0 { 255 } else { 0 });
        }
    }
    pixels
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A disc of `radius` texels centred in a `size`-texel square, sampled at texel centres.
    fn disc_field(size: u32, radius: f32) -> (DistanceField, Vec2) {
        let centre = Vec2::splat(size as f32 / 2.0);
        let distances = (0..size * size)
            .map(|k| {
                let p = Vec2::new((k % size) as f32 + 0.5, (k / size) as f32 + 0.5);
                radius - (p - centre).length()
            })
            .collect();
        (DistanceField::from_distances(size, size, distances).expect("sizes agree"), centre)
    }

    #[test]
    fn sampling_at_texel_centres_returns_the_stored_values() {
        let field = DistanceField::from_distances(3, 2, vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0]).expect("field");
        assert_eq!(field.sample(Vec2::new(0.5, 0.5)), 0.0);
        assert_eq!(field.sample(Vec2::new(2.5, 1.5)), 5.0);
        assert_eq!(field.sample(Vec2::new(1.0, 1.0)), (0.0 + 1.0 + 3.0 + 4.0) / 4.0);
    }

    #[test]
    fn beyond_the_border_counts_as_outside() {
        // One inside texel: 0.5 at its centre, the edge on the image border.
        let field = DistanceField::from_distances(1, 1, vec![0.5]).expect("field");
        assert!((field.sample(Vec2::new(1.0, 0.5))).abs() < 1e-6);
        assert!((field.sample(Vec2::new(3.0, 0.5)) + 2.0).abs() < 1e-6);
    }

    #[test]
    fn mismatched_sizes_are_refused() {
        assert!(DistanceField::from_distances(2, 2, vec![0.0; 3]).is_none());
        assert!(DistanceField::from_distances(0, 0, vec![]).is_none());
    }

    #[test]
    fn normal_of_a_disc_points_away_from_its_centre() {
        let (field, centre) = disc_field(64, 20.0);
        for k in 0..32 {
            let angle = k as f32 * std::f32::consts::TAU / 32.0;
            let radial = Vec2::from_angle(angle);
            let point = centre + radial * 19.7;
            let normal = field.outward_normal(point);
            assert!(normal.dot(radial) > 0.9999, "angle {angle}: {normal:?}");
        }
    }

    #[test]
    fn one_projection_lands_on_the_surface_of_a_smooth_disc() {
        let (field, centre) = disc_field(64, 20.0);
        for k in 0..64 {
            let radial = Vec2::from_angle(k as f32 * 0.37);
            let projected = field.project_out(centre + radial * 19.2);
            let residual = 20.0 - (projected - centre).length();
            assert!(residual.abs() < 0.01, "residual {residual}");
        }
    }

    #[test]
    fn decimated_field_keeps_the_surface_of_a_large_disc() {
        let (field, centre) = disc_field(64, 20.0);
        let coarse = field.decimate(4);
        assert_eq!((coarse.width(), coarse.height()), (16, 16));
        // Bilinear interpolation of a distance with curvature 1/r is off by at most h^2 / (8 r)
        // per axis: 1 / 40 coarse texel for r = 5 coarse texels.
        let on_surface = (centre + Vec2::X * 20.0) / 4.0;
        assert!(coarse.sample(on_surface).abs() < 0.05, "{}", coarse.sample(on_surface));
    }

    #[test]
    fn alpha_tested_magnification_matches_the_disc_up_to_one_magnified_pixel() {
        let (field, centre) = disc_field(32, 10.0);
        let factor = 8;
        let mask = magnify_alpha_tested(&field, factor);
        let size = 32 * factor;
        for y in 0..size {
            for x in 0..size {
                let p = Vec2::new(x as f32 + 0.5, y as f32 + 0.5) / factor as f32;
                let true_distance = 10.0 - (p - centre).length();
                let inside = mask[(y * size + x) as usize] == 255;
                if true_distance.abs() * factor as f32 > 1.0 {
                    assert_eq!(inside, true_distance > 0.0, "pixel ({x}, {y})");
                }
            }
        }
    }

    proptest::proptest! {
        #[test]
        fn the_slope_bound_bounds_every_change_of_the_sampled_field(
            values in proptest::collection::vec(-6.0f32..6.0, 20),
            p in (-4.0f32..9.0, -4.0f32..8.0),
            q in (-4.0f32..9.0, -4.0f32..8.0),
        ) {
            let field = DistanceField::from_distances(5, 4, values).expect("field");
            let (p, q) = (Vec2::from(p), Vec2::from(q));
            let change = (field.sample(p) - field.sample(q)).abs();
            proptest::prop_assert!(change <= field.slope_bound() * p.distance(q) + 1e-4, "{change}");
            let inside = |v: Vec2| v.clamp(Vec2::splat(0.5), Vec2::new(4.5, 3.5));
            let (p, q) = (inside(p), inside(q));
            let change = (field.sample(p) - field.sample(q)).abs();
            proptest::prop_assert!(change <= field.slope_bound_inside() * p.distance(q) + 1e-4, "{change}");
        }
    }

    #[test]
    fn the_slope_bound_of_a_distance_field_is_about_one_and_never_claims_on_nan() {
        let (field, _) = disc_field(64, 20.0);
        assert!(field.slope_bound_inside() <= 2f32.sqrt() + 1e-5 && field.slope_bound_inside() > 0.99);
        assert_eq!(field.slope_bound(), field.slope_bound_inside() + 1.0);
        assert!((field.decimate(4).slope_bound_inside() - field.slope_bound_inside()).abs() < 0.1);
        let broken = DistanceField::from_distances(2, 1, vec![0.0, f32::NAN]).expect("field");
        assert_eq!(broken.slope_bound(), f32::INFINITY);
    }

    #[test]
    fn a_disc_inside_the_texel_centres_is_contained_and_one_crossing_them_is_not() {
        let terrain = Terrain::new(DistanceField::from_distances(10, 4, vec![0.0; 40]).expect("field"), 2.0, Vec2::X);
        // Texel centres span x in [2, 20] and y in [1, 7] in the world.
        assert!(terrain.contains_disc(Vec2::new(10.0, 4.0), 3.0));
        assert!(!terrain.contains_disc(Vec2::new(10.0, 4.0), 3.5));
        assert!(!terrain.contains_disc(Vec2::new(3.0, 4.0), 1.5));
    }

    #[test]
    fn antialias_ramp_narrows_as_the_zoom_grows() {
        assert!((antialias_half_width(1.0) - 0.5).abs() < 1e-6);
        assert!((antialias_half_width(4.0) - 0.125).abs() < 1e-6);
        assert_eq!(coverage(1.0, 4.0), 1.0);
        assert_eq!(coverage(-1.0, 4.0), 0.0);
        assert!((coverage(0.0, 4.0) - 0.5).abs() < 1e-6);
        // At spread 8, half a texel is 1/32 of the normalised range.
        assert!((antialias_half_width_normalised(1.0, 8.0) - 1.0 / 32.0).abs() < 1e-7);
    }
}
