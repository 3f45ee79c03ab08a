//! The standard masks the distance-field stage is measured on (`sprig sdf-report`, the benches,
//! the tests), defined as the peer timing script defines them (docs/perf/sdf.md), so that peers
//! and sprig see the same shapes: a filled circle off-centre by a fraction of a pixel, smooth
//! noise blobs thresholded at their median, 0.1 % isolated points, a 1 px line at 23.7 degrees,
//! and a plant silhouette with thin branches, leaves and holes. Each also exists as antialiased
//! coverage with a reference field against the true edge, for the coverage-aware transform.

use crate::mask::{Coverage, Mask};

/// A standard mask.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Shape {
    Circle,
    Blobs,
    Points,
    Line,
    Silhouette,
}

impl Shape {
    pub const ALL: [Shape; 5] = [Shape::Circle, Shape::Blobs, Shape::Points, Shape::Line, Shape::Silhouette];

    pub fn name(self) -> &'static str {
        match self {
            Self::Circle => "circle",
            Self::Blobs => "blobs",
            Self::Points => "points",
            Self::Line => "line",
            Self::Silhouette => "silhouette",
        }
    }

    /// The binary mask at `size x size`.
    pub fn mask(self, size: usize) -> Mask {
        match self {
            Self::Circle => {
                let (cx, cy, r) = circle_geometry(size);
                // As the peer script: pixel (x, y) is inside when its index point is in the disc.
                Mask::from_fn(size, size, |x, y| (x as f64 - cx).powi(2) + (y as f64 - cy).powi(2) <= r * r)
            }
            Self::Blobs => blobs(size),
            Self::Points => points(size),
            Self::Line => {
                let angle = 23.7f64.to_radians();
                let (sin, cos) = angle.sin_cos();
                let (cx, cy) = (size as f64 * 0.5, size as f64 * 0.47);
                Mask::from_fn(size, size, |x, y| ((x as f64 - cx) * -sin + (y as f64 - cy) * cos).abs() <= 0.5)
            }
            Self::Silhouette => {
                let plant = Plant::new();
                let scale = 1.0 / size as f64;
                Mask::from_fn(size, size, |x, y| {
                    plant.signed_distance((x as f64 + 0.5) * scale, (y as f64 + 0.5) * scale) >= 0.0
                })
            }
        }
    }
}

fn circle_geometry(size: usize) -> (f64, f64, f64) {
    let n = size as f64;
    (n / 2.0 + 0.3, n / 2.0 - 0.2, 0.3 * n)
}

/// xorshift64*, the generator the standard masks were first drawn with. Not the runtime's
/// SplitMix64 (`sprig_runtime::sim::rng`), which everything else uses: another stream would
/// change the blobs, the points and the silhouette's leaves, and with them the committed sample
/// masks and every figure measured on these shapes.
#[derive(Debug, Clone)]
struct Random(u64);

impl Random {
    fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }

    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    fn below(&mut self, bound: u64) -> u64 {
        self.next_u64() % bound
    }
}

/// Smooth noise: a coarse random grid, blurred, bilinearly magnified, thresholded at its median.
fn blobs(size: usize) -> Mask {
    let mut random = Random(0xb10b_5eed);
    let grid = (size / 8).max(4);
    let mut values: Vec<f64> = (0..grid * grid).map(|_| random.unit() - 0.5).collect();
    // Three wrapping box blurs of radius grid / 48 approximate the peers' Gaussian.
    let radius = (grid / 48).max(1);
    for _ in 0..3 {
        for horizontal in [true, false] {
            let source = values.clone();
            for y in 0..grid {
                for x in 0..grid {
                    let mut sum = 0.0;
                    for k in 0..=2 * radius {
                        let offset = (k + grid - radius) % grid;
                        sum += if horizontal {
                            source[y * grid + (x + offset) % grid]
                        } else {
                            source[((y + offset) % grid) * grid + x]
                        };
                    }
                    values[y * grid + x] = sum / (2 * radius + 1) as f64;
                }
            }
        }
    }
    let scale = grid as f64 / size as f64;
    let field: Vec<f64> = (0..size * size)
        .map(|i| {
            let (u, v) = (((i % size) as f64 + 0.5) * scale - 0.5, ((i / size) as f64 + 0.5) * scale - 0.5);
            let (x0, y0) = (u.floor(), v.floor());
            let (fx, fy) = (u - x0, v - y0);
            let at = |x: f64, y: f64| {
                let wrap = |t: f64| t.rem_euclid(grid as f64) as usize;
                values[wrap(y) * grid + wrap(x)]
            };
            let top = at(x0, y0) * (1.0 - fx) + at(x0 + 1.0, y0) * fx;
            let bottom = at(x0, y0 + 1.0) * (1.0 - fx) + at(x0 + 1.0, y0 + 1.0) * fx;
            top * (1.0 - fy) + bottom * fy
        })
        .collect();
    let mut sorted = field.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    Mask { width: size, height: size, inside: field.iter().map(|&value| value > median).collect() }
}

fn points(size: usize) -> Mask {
    let mut random = Random(0x9017_5eed);
    let mut inside = vec![false; size * size];
    for _ in 0..((size * size) / 1000).max(1) {
        let (x, y) = (random.below(size as u64) as usize, random.below(size as u64) as usize);
        inside[y * size + x] = true;
    }
    Mask { width: size, height: size, inside }
}

/// An antialiased shape: box-filtered coverage, and the true signed distance from every pixel
/// centre to its edge (positive inside), in pixels.
#[derive(Debug, Clone)]
pub struct Antialiased {
    pub coverage: Coverage,
    pub true_distance: Vec<f32>,
}

/// An antialiased disc of radius `0.3 size`, off-centre by a fraction of a pixel; coverage from
/// 16 x 16 supersampling, reference analytic.
pub fn antialiased_circle(size: usize) -> Antialiased {
    let (cx, cy, r) = circle_geometry(size);
    let (cx, cy) = (cx + 0.5, cy + 0.5);
    let inside = |x: f64, y: f64| (x - cx).hypot(y - cy) <= r;
    let mut coverage = supersampled_coverage(size, size, 1, inside);
    // Only pixels within a pixel of the edge are partly covered: supersample just those.
    for (i, value) in coverage.values.iter_mut().enumerate() {
        let (x, y) = ((i % size) as f64, (i / size) as f64);
        if (r - (x + 0.5 - cx).hypot(y + 0.5 - cy)).abs() <= 1.0 {
            *value = pixel_coverage(x, y, 16, inside);
        }
    }
    let true_distance = (0..size * size)
        .map(|i| (r - ((i % size) as f64 + 0.5 - cx).hypot((i / size) as f64 + 0.5 - cy)) as f32)
        .collect();
    Antialiased { coverage, true_distance }
}

/// Coverage of `inside` (a predicate on continuous pixel coordinates) by `samples x samples`
/// supersampling of every pixel.
pub fn supersampled_coverage(
    width: usize,
    height: usize,
    samples: usize,
    inside: impl Fn(f64, f64) -> bool,
) -> Coverage {
    let values =
        (0..width * height).map(|i| pixel_coverage((i % width) as f64, (i / width) as f64, samples, &inside)).collect();
    Coverage { width, height, values }
}

/// The covered fraction of pixel (x, y) (its top-left corner) by `samples x samples` point
/// samples of `inside`.
fn pixel_coverage(x: f64, y: f64, samples: usize, inside: impl Fn(f64, f64) -> bool) -> f32 {
    let step = 1.0 / samples as f64;
    let mut hits = 0;
    for sy in 0..samples {
        for sx in 0..samples {
            hits += usize::from(inside(x + (sx as f64 + 0.5) * step, y + (sy as f64 + 0.5) * step));
        }
    }
    (hits as f64 / (samples * samples) as f64) as f32
}

/// A procedural plant in the unit square (y down): a curved trunk, branches that thin to their
/// tips, leaves, and a ring-shaped fruit with a hole; a union of primitives whose exact signed
/// distance is known outside and bounded inside (see [`Plant::signed_distance`]).
#[derive(Debug, Clone)]
pub struct Plant {
    /// Tapered capsules: (start, end, radius at start, radius at end).
    branches: Vec<([f64; 2], [f64; 2], f64, f64)>,
    /// Leaves as ellipses: (centre, half axes, angle).
    leaves: Vec<([f64; 2], [f64; 2], f64)>,
    /// Rings: (centre, outer radius, inner radius).
    rings: Vec<([f64; 2], f64, f64)>,
}

impl Default for Plant {
    fn default() -> Self {
        Self::new()
    }
}

impl Plant {
    pub fn new() -> Self {
        let mut branches = Vec::new();
        let mut leaves = Vec::new();
        // A trunk in five bends from the ground up.
        let trunk = [[0.50, 0.98], [0.49, 0.80], [0.53, 0.62], [0.50, 0.45], [0.52, 0.30], [0.50, 0.16]];
        let trunk_radius = [0.035, 0.028, 0.022, 0.016, 0.011, 0.006];
        for i in 0..trunk.len() - 1 {
            branches.push((trunk[i], trunk[i + 1], trunk_radius[i], trunk_radius[i + 1]));
        }
        // Branches alternate sides and shorten towards the top; each carries leaves.
        let mut random = Random(0x91a0_75ee);
        for (k, &(at, length, angle)) in [
            (1usize, 0.30, -2.6f64),
            (2, 0.28, -0.45),
            (2, 0.22, -2.8),
            (3, 0.22, -0.35),
            (4, 0.15, -2.5),
            (4, 0.14, -0.6),
        ]
        .iter()
        .enumerate()
        {
            let start = trunk[at];
            let end = [start[0] + length * angle.cos(), start[1] + length * angle.sin()];
            branches.push((start, end, trunk_radius[at] * 0.6, 0.0025));
            for leaf in 0..4 {
                let t = 0.35 + 0.2 * leaf as f64;
                let base = [start[0] + (end[0] - start[0]) * t, start[1] + (end[1] - start[1]) * t];
                let side = if (leaf + k) % 2 == 0 { 1.0 } else { -1.0 };
                let leaf_angle = angle + side * (0.9 + 0.3 * random.unit());
                let half = [0.035 + 0.01 * random.unit(), 0.012 + 0.004 * random.unit()];
                let centre = [base[0] + half[0] * leaf_angle.cos(), base[1] + half[0] * leaf_angle.sin()];
                leaves.push((centre, half, leaf_angle));
                // A stalk one hair wide: a thin feature.
                branches.push((base, centre, 0.0015, 0.0015));
            }
        }
        let rings = vec![([0.33, 0.70], 0.045, 0.022), ([0.70, 0.55], 0.03, 0.018)];
        // Hang the rings from the branches on thin stems.
        branches.push(([0.33, 0.655], [0.36, 0.58], 0.002, 0.002));
        branches.push(([0.70, 0.52], [0.66, 0.47], 0.002, 0.002));
        Self { branches, leaves, rings }
    }

    /// Signed distance (positive inside) in unit-square units: the maximum over primitives of each
    /// primitive's signed distance. Exact outside the union up to the leaves' ellipse
    /// approximation; inside it only bounds the distance, so measurements use an exact transform
    /// of a supersampled mask as reference.
    pub fn signed_distance(&self, x: f64, y: f64) -> f64 {
        let mut best = f64::NEG_INFINITY;
        for &(a, b, ra, rb) in &self.branches {
            let (abx, aby) = (b[0] - a[0], b[1] - a[1]);
            let t = (((x - a[0]) * abx + (y - a[1]) * aby) / (abx * abx + aby * aby)).clamp(0.0, 1.0);
            let distance = (x - a[0] - abx * t).hypot(y - a[1] - aby * t);
            best = best.max(ra + (rb - ra) * t - distance);
        }
        for &(centre, half, angle) in &self.leaves {
            let (sin, cos) = angle.sin_cos();
            let (dx, dy) = (x - centre[0], y - centre[1]);
            let (u, v) = (dx * cos + dy * sin, -dx * sin + dy * cos);
            // Scaled-circle approximation of an ellipse's distance.
            let k = (u / half[0]).hypot(v / half[1]);
            best = best.max((1.0 - k) * half[1].min(half[0]));
        }
        for &(centre, outer, inner) in &self.rings {
            let radius = (x - centre[0]).hypot(y - centre[1]);
            best = best.max((outer - radius).min(radius - inner));
        }
        best
    }
}

/// The plant's coverage at `size x size` by `samples x samples` supersampling of the pixels near
/// its edge, and the plant's distance (pixels) at every pixel centre.
pub fn silhouette_coverage(size: usize, samples: usize) -> (Coverage, Vec<f64>) {
    let plant = Plant::new();
    let scale = 1.0 / size as f64;
    // The plant's distance never overstates the true one, so a pixel whose centre is more than
    // one pixel from the edge is uniform: only pixels near the edge are supersampled.
    let centre: Vec<f64> = (0..size * size)
        .map(|i| {
            plant.signed_distance(((i % size) as f64 + 0.5) * scale, ((i / size) as f64 + 0.5) * scale) * size as f64
        })
        .collect();
    let values = (0..size * size)
        .map(|i| {
            if centre[i].abs() > 1.0 {
                return if centre[i] > 0.0 { 1.0 } else { 0.0 };
            }
            pixel_coverage((i % size) as f64, (i / size) as f64, samples, |u, v| {
                plant.signed_distance(u * scale, v * scale) >= 0.0
            })
        })
        .collect();
    (Coverage { width: size, height: size, values }, centre)
}

/// The plant, antialiased at `size x size`: coverage by `samples x samples` supersampling, and
/// the reference distance from an exact transform of a mask `reference_factor` times finer,
/// sampled at each pixel centre (its own error is about 0.5 / `reference_factor` px).
pub fn antialiased_silhouette(size: usize, samples: usize, reference_factor: usize) -> Antialiased {
    let plant = Plant::new();
    let (coverage, centre) = silhouette_coverage(size, samples);
    let factor = reference_factor;
    let fine_size = size * factor;
    let fine_scale = 1.0 / fine_size as f64;
    let fine = Mask::from_fn(fine_size, fine_size, |x, y| {
        let coarse = centre[(y / factor) * size + x / factor];
        if coarse.abs() > 1.0 {
            coarse > 0.0
        } else {
            plant.signed_distance((x as f64 + 0.5) * fine_scale, (y as f64 + 0.5) * fine_scale) >= 0.0
        }
    });
    let fine_field = super::exact::signed_field(&fine);
    drop(fine);
    // Sample the fine field at each pixel centre, in pixels.
    let true_distance = (0..size * size)
        .map(|i| {
            let (x, y) = (i % size, i / size);
            let (u, v) = ((x as f64 + 0.5) * factor as f64 - 0.5, (y as f64 + 0.5) * factor as f64 - 0.5);
            super::resample::sample_bilinear(&fine_field, u, v) / factor as f32
        })
        .collect();
    Antialiased { coverage, true_distance }
}
