//! Synthetic branch paintings with a known answer: a known straight texture f(s, n) bent along a
//! known curve with a known width, painted with antialiased (supersampled) coverage. The tests'
//! quality gates, the benchmarks and the sample generator all paint with this.
//!
//! The painter is independent of the code it checks: it maps each subsample to (s, n) by its
//! nearest point on a dense polyline of the analytic curve, not through [`super::spline`].

use sprig_runtime::sim::rng::SplitMix64;

use super::raster::Raster;
use super::spline::Vec2;

/// Uniform in [low, high), from the runtime's generator: the same textures on every machine.
fn uniform(random: &mut SplitMix64, low: f64, high: f64) -> f64 {
    low + (high - low) * random.next_f64()
}

/// One plane wave of the texture: cos(2 pi (fs s + fn n) + phase), per channel amplitude.
#[derive(Debug, Clone, Copy)]
struct Wave {
    frequency: [f64; 2],
    phase: f64,
    amplitude: [f64; 3],
}

/// A straight texture f(s, n) -> RGB in [0, 1]: a sum of random plane waves squashed by tanh,
/// around a base colour.
#[derive(Debug, Clone)]
pub struct StripTexture {
    base: [f64; 3],
    contrast: f64,
    waves: Vec<Wave>,
    /// One brightness pattern scaling the base colour (bark), rather than one per channel.
    brightness_only: bool,
}

impl StripTexture {
    /// 40 waves up to `max_frequency` cycles per pixel.
    pub fn waves(seed: u64, max_frequency: f64, base: [f64; 3], contrast: f64) -> Self {
        let mut random = SplitMix64::new(seed);
        let waves = (0..40)
            .map(|_| {
                let frequency = uniform(&mut random, 0.01, max_frequency);
                let direction = uniform(&mut random, 0.0, std::f64::consts::TAU);
                Wave {
                    frequency: [frequency * direction.cos(), frequency * direction.sin()],
                    phase: uniform(&mut random, 0.0, std::f64::consts::TAU),
                    // The sum of 40 waves then has a standard deviation near 0.5, where tanh only
                    // gently squashes it: soft content stays band-limited.
                    amplitude: [
                        uniform(&mut random, -0.19, 0.19),
                        uniform(&mut random, -0.19, 0.19),
                        uniform(&mut random, -0.19, 0.19),
                    ],
                }
            })
            .collect();
        Self { base, contrast, waves, brightness_only: false }
    }

    /// The "soft", painterly texture of the quality gates: up to 0.12 cycles per pixel.
    pub fn soft(seed: u64) -> Self {
        Self::waves(seed, 0.12, [0.5, 0.5, 0.5], 0.4)
    }

    /// Near-Nyquist detail: up to 0.35 cycles per pixel.
    pub fn detailed(seed: u64) -> Self {
        Self::waves(seed, 0.35, [0.5, 0.5, 0.5], 0.4)
    }

    /// Bark-like: brown, with grain running along the branch (low frequency across s, higher
    /// across n is avoided so it reads as bark from a distance).
    pub fn bark(seed: u64, base: [f64; 3]) -> Self {
        let mut texture = Self::waves(seed, 0.18, base, 0.45);
        for wave in &mut texture.waves {
            // Stretch along the branch: grain.
            wave.frequency[0] *= 0.35;
        }
        texture.brightness_only = true;
        texture
    }

    pub fn colour(&self, s: f64, n: f64) -> [f64; 3] {
        let mut sum = [0.0; 3];
        for wave in &self.waves {
            let value = (std::f64::consts::TAU * (wave.frequency[0] * s + wave.frequency[1] * n) + wave.phase).cos();
            for channel in 0..3 {
                sum[channel] += wave.amplitude[channel] * value;
            }
        }
        if self.brightness_only {
            // Brightness from the first channel's pattern, a slight warm shift from the second.
            let light = 1.0 + self.contrast * sum[0].tanh();
            let warm = 0.04 * sum[1].tanh();
            return [
                (self.base[0] * light + warm).clamp(0.0, 1.0),
                (self.base[1] * light).clamp(0.0, 1.0),
                (self.base[2] * light - warm).clamp(0.0, 1.0),
            ];
        }
        [0, 1, 2].map(|channel| (self.base[channel] + self.contrast * sum[channel].tanh()).clamp(0.0, 1.0))
    }
}

/// An analytic curve, sampled densely by arc length.
#[derive(Debug, Clone)]
pub struct KnownCurve {
    /// Points every [`KnownCurve::STEP`] px of arc length (the last may be closer).
    points: Vec<Vec2>,
    length: f64,
}

impl KnownCurve {
    pub const STEP: f64 = 0.05;

    /// Samples a parametric curve given as position(t) over [0, 1] by arc length.
    pub fn parametric(position: impl Fn(f64) -> Vec2) -> Self {
        const FINE: usize = 200_000;
        let mut fine = Vec::with_capacity(FINE + 1);
        let mut arc = Vec::with_capacity(FINE + 1);
        let mut s = 0.0;
        let mut previous = position(0.0);
        for i in 0..=FINE {
            let point = position(i as f64 / FINE as f64);
            s += (point[0] - previous[0]).hypot(point[1] - previous[1]);
            fine.push(point);
            arc.push(s);
            previous = point;
        }
        let length = s;
        let count = (length / Self::STEP).floor() as usize;
        let mut points = Vec::with_capacity(count + 2);
        let mut cursor = 0;
        for i in 0..=count {
            let target = i as f64 * Self::STEP;
            while cursor + 1 < FINE && arc[cursor + 1] < target {
                cursor += 1;
            }
            let span = arc[cursor + 1] - arc[cursor];
            let u = if span > 0.0 { (target - arc[cursor]) / span } else { 0.0 };
            points.push(lerp(fine[cursor], fine[cursor + 1], u));
        }
        if length > count as f64 * Self::STEP + 1e-9 {
            points.push(fine[FINE]);
        }
        Self { points, length }
    }

    /// A circular arc of `radius` starting at `start` with initial direction `angle` (radians
    /// from +x towards +y), turning towards +angle when `turn` is positive, of arc `length`.
    pub fn arc(start: Vec2, angle: f64, radius: f64, length: f64, turn: f64) -> Self {
        let sign = turn.signum();
        // Centre on the +normal side for a positive turn (normal = tangent turned by +90 deg).
        let normal = [-(angle.sin()) * sign, angle.cos() * sign];
        let centre = [start[0] + radius * normal[0], start[1] + radius * normal[1]];
        let start_polar = (start[1] - centre[1]).atan2(start[0] - centre[0]);
        Self::parametric(|t| {
            let polar = start_polar + sign * t * length / radius;
            [centre[0] + radius * polar.cos(), centre[1] + radius * polar.sin()]
        })
    }

    /// A straight line from `start` along `angle` of `length`.
    pub fn line(start: Vec2, angle: f64, length: f64) -> Self {
        Self::parametric(|t| [start[0] + t * length * angle.cos(), start[1] + t * length * angle.sin()])
    }

    pub fn length(&self) -> f64 {
        self.length
    }

    /// The same curve moved by (dx, dy).
    pub fn translated(&self, dx: f64, dy: f64) -> Self {
        Self { points: self.points.iter().map(|p| [p[0] + dx, p[1] + dy]).collect(), length: self.length }
    }

    /// Bounding box of the curve: [min x, min y, max x, max y].
    pub fn bounds(&self) -> [f64; 4] {
        self.points.iter().fold([f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY], |b, p| {
            [b[0].min(p[0]), b[1].min(p[1]), b[2].max(p[0]), b[3].max(p[1])]
        })
    }

    /// The point at arc length `s` (clamped to the curve).
    pub fn point(&self, s: f64) -> Vec2 {
        let s = s.clamp(0.0, self.length);
        let index = ((s / Self::STEP).floor() as usize).min(self.points.len() - 2);
        let s_index = index as f64 * Self::STEP;
        let span = if index + 2 == self.points.len() { self.length - s_index } else { Self::STEP };
        lerp(self.points[index], self.points[index + 1], ((s - s_index) / span).clamp(0.0, 1.0))
    }

    /// Unit tangent at arc length `s`.
    pub fn tangent(&self, s: f64) -> Vec2 {
        let (a, b) = (self.point((s - 0.5 * Self::STEP).max(0.0)), self.point((s + 0.5 * Self::STEP).min(self.length)));
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let norm = dx.hypot(dy);
        [dx / norm, dy / norm]
    }

    /// Points every `spacing` px along the curve, both ends included (a hand trace).
    pub fn control_points(&self, spacing: f64) -> Vec<Vec2> {
        let count = (self.length / spacing).round().max(1.0) as usize;
        (0..=count).map(|i| self.point(self.length * i as f64 / count as f64)).collect()
    }

    pub fn points(&self) -> &[Vec2] {
        &self.points
    }
}

/// A branch to paint: a curve, a width profile and a texture. Ends are square (cut along the
/// normal), like a part cut out of a painting.
#[derive(Debug, Clone)]
pub struct PaintedBranch {
    pub curve: KnownCurve,
    /// Full width (diameter) at the base and at the tip, pixels; linear in between.
    pub width_base: f64,
    pub width_tip: f64,
    pub texture: StripTexture,
}

impl PaintedBranch {
    pub fn width_at(&self, s: f64) -> f64 {
        let t = (s / self.curve.length()).clamp(0.0, 1.0);
        self.width_base + (self.width_tip - self.width_base) * t
    }
}

/// Every COARSE-th dense point (1 px apart) goes into the index; the exact nearest point is then
/// searched among the dense segments around the nearest coarse one.
const COARSE: usize = 20;

/// Spatial index over the dense points of each branch, to find nearest points quickly.
struct Index {
    columns: usize,
    rows: usize,
    /// Per cell: (branch, point index).
    cells: Vec<Vec<(u32, u32)>>,
}

impl Index {
    fn build(branches: &[PaintedBranch], width: usize, height: usize, cell: f64) -> Self {
        let columns = (width as f64 / cell).ceil() as usize + 1;
        let rows = (height as f64 / cell).ceil() as usize + 1;
        let mut cells = vec![Vec::new(); columns * rows];
        for (branch_index, branch) in branches.iter().enumerate() {
            for (point_index, point) in branch.curve.points.iter().enumerate().step_by(COARSE) {
                let (cx, cy) = ((point[0] / cell).floor(), (point[1] / cell).floor());
                if cx >= 0.0 && cy >= 0.0 && (cx as usize) < columns && (cy as usize) < rows {
                    cells[cy as usize * columns + cx as usize].push((branch_index as u32, point_index as u32));
                }
            }
        }
        Self { columns, rows, cells }
    }
}

/// Where a subsample falls on a branch: (s, n) with n along the normal (tangent turned by +90
/// degrees), or `None` when it is not on the branch.
fn locate(branch: &PaintedBranch, candidates: &[u32], point: Vec2) -> Option<(f64, f64)> {
    let points = &branch.curve.points;
    let nearest_coarse = candidates
        .iter()
        .map(|&index| index as usize)
        .min_by(|&a, &b| squared(points[a], point).total_cmp(&squared(points[b], point)))?;
    let mut best: Option<(f64, f64, f64)> = None; // (distance, s, n)
    {
        let first = nearest_coarse.saturating_sub(2 * COARSE);
        let last = (nearest_coarse + 2 * COARSE).min(points.len() - 2);
        for segment in first..=last {
            let (a, b) = (points[segment], points[segment + 1]);
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            let span = dx.hypot(dy);
            let (tx, ty) = (dx / span, dy / span);
            let along = (point[0] - a[0]) * tx + (point[1] - a[1]) * ty;
            let is_first = segment == 0;
            let is_last = segment + 2 == points.len();
            // The end segments extend past the ends, so a point beyond an end finds its foot there
            // (s < 0 or s > length) and is refused below: the ends are cut square.
            let clamped =
                along.clamp(if is_first { f64::NEG_INFINITY } else { 0.0 }, if is_last { f64::INFINITY } else { span });
            let s = segment as f64 * KnownCurve::STEP + clamped;
            let across = -(point[0] - a[0]) * ty + (point[1] - a[1]) * tx;
            // Distance to the segment (the foot may fall just past a joint on the convex side).
            let distance = (along - clamped).hypot(across);
            if best.is_none_or(|(d, _, _)| distance < d) {
                best = Some((distance, s, across.signum() * distance));
            }
        }
    }
    let (_, s, n) = best?;
    (s >= 0.0 && s <= branch.curve.length() && n.abs() <= branch.width_at(s) / 2.0).then_some((s, n))
}

/// Paints branches into a `width` x `height` raster with `supersample` x `supersample` samples per
/// pixel: alpha is the covered fraction, colour the mean of the covered samples (premultiplied).
/// Where branches overlap, the earlier one is on top.
pub fn paint(branches: &[PaintedBranch], width: usize, height: usize, supersample: usize) -> Raster {
    let max_half_width = branches.iter().map(|b| b.width_base.max(b.width_tip) / 2.0).fold(0.0, f64::max);
    let cell = (max_half_width + 1.0).max(2.0);
    let index = Index::build(branches, width, height, cell);
    let mut raster = Raster::new(width, height);
    let mut candidates: Vec<Vec<u32>> = vec![Vec::new(); branches.len()];
    for y in 0..height {
        for x in 0..width {
            // Candidates of the pixel: points in the 3x3 cells around it.
            for list in &mut candidates {
                list.clear();
            }
            let (cx, cy) = (((x as f64 + 0.5) / cell).floor() as i64, ((y as f64 + 0.5) / cell).floor() as i64);
            for ny in cy - 1..=cy + 1 {
                for nx in cx - 1..=cx + 1 {
                    if nx < 0 || ny < 0 || nx as usize >= index.columns || ny as usize >= index.rows {
                        continue;
                    }
                    for &(branch, point) in &index.cells[ny as usize * index.columns + nx as usize] {
                        candidates[branch as usize].push(point);
                    }
                }
            }
            if candidates.iter().all(Vec::is_empty) {
                continue;
            }
            let mut sum = [0.0f64; 3];
            let mut covered = 0usize;
            for j in 0..supersample {
                for i in 0..supersample {
                    let point = [
                        x as f64 + (i as f64 + 0.5) / supersample as f64,
                        y as f64 + (j as f64 + 0.5) / supersample as f64,
                    ];
                    for (branch, list) in branches.iter().zip(&candidates) {
                        if list.is_empty() {
                            continue;
                        }
                        if let Some((s, n)) = locate(branch, list, point) {
                            let colour = branch.texture.colour(s, n);
                            for channel in 0..3 {
                                sum[channel] += colour[channel];
                            }
                            covered += 1;
                            break;
                        }
                    }
                }
            }
            if covered > 0 {
                let total = (supersample * supersample) as f64;
                raster.set(
                    x,
                    y,
                    [
                        (sum[0] / total) as f32,
                        (sum[1] / total) as f32,
                        (sum[2] / total) as f32,
                        (covered as f64 / total) as f32,
                    ],
                );
            }
        }
    }
    raster
}

/// The ground-truth straight strip of a texture: pixel (i, k) is f box-filtered over
/// [i, i + 1] x [n_k - 0.5, n_k + 0.5] with n_k = k + 0.5 - rows / 2, as RGB.
pub fn truth_strip(texture: &StripTexture, columns: usize, rows: usize, supersample: usize) -> Vec<[f32; 3]> {
    let mut out = Vec::with_capacity(columns * rows);
    for k in 0..rows {
        for i in 0..columns {
            let mut sum = [0.0f64; 3];
            for b in 0..supersample {
                for a in 0..supersample {
                    let s = i as f64 + (a as f64 + 0.5) / supersample as f64;
                    let n = k as f64 + (b as f64 + 0.5) / supersample as f64 - rows as f64 / 2.0;
                    let colour = texture.colour(s, n);
                    for channel in 0..3 {
                        sum[channel] += colour[channel];
                    }
                }
            }
            let total = (supersample * supersample) as f64;
            out.push([(sum[0] / total) as f32, (sum[1] / total) as f32, (sum[2] / total) as f32]);
        }
    }
    out
}

fn squared(a: Vec2, b: Vec2) -> f64 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)
}

fn lerp(a: Vec2, b: Vec2, t: f64) -> Vec2 {
    [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_arc_has_its_length_and_radius() {
        let curve = KnownCurve::arc([50.0, 50.0], 0.0, 30.0, 40.0, 1.0);
        assert!((curve.length() - 40.0).abs() < 1e-3);
        // Turning towards +angle from +x means turning towards +y: the centre is at (50, 80).
        let end = curve.point(40.0);
        assert!(((end[0] - 50.0).hypot(end[1] - 80.0) - 30.0).abs() < 1e-6);
        assert!(end[1] > 50.0);
    }

    #[test]
    fn a_painted_straight_strip_covers_its_width_exactly() {
        let branch = PaintedBranch {
            curve: KnownCurve::line([4.0, 10.0], 0.0, 20.0),
            width_base: 6.0,
            width_tip: 6.0,
            texture: StripTexture::soft(1),
        };
        let raster = paint(&[branch], 30, 20, 4);
        // Rows 7..13 are covered, columns 4..24.
        let column_alpha: f32 = (0..20).map(|y| raster.get(10, y)[3]).sum();
        assert!((column_alpha - 6.0).abs() < 1e-6, "{column_alpha}");
        let row_alpha: f32 = (0..30).map(|x| raster.get(x, 10)[3]).sum();
        assert!((row_alpha - 20.0).abs() < 1e-6, "{row_alpha}");
    }
}
