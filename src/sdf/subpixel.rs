//! Coverage-aware signed distance (`--subpixel`), after Gustavson and Strand, "Anti-aliased
//! Euclidean distance transform", Pattern Recognition Letters 32:252-257, 2011.
//!
//! From a binary mask no method beats about 0.21 px mean error against the true edge; the
//! coverage of antialiased edge pixels says where the edge crosses them. Every edge pixel becomes
//! a seed holding a short piece of the edge:
//! - its outward normal from the 3x3 coverage gradient (weights 1, sqrt 2, 1, as G&S);
//! - its offset from the pixel centre along that normal from the coverage, by G&S's `edgedf`
//!   (the line across a unit square that leaves `a` of the area on the inside);
//! - a segment of that line, half as long as the pixel is wide along the edge.
//!
//! Partially covered pixels are seeds, and so are fully covered pixels next to empty ones (and
//! empty next to full, and full next to the frame beyond the border, which is outside): hard
//! 0/255 edges inside an antialiased image still produce seeds (memononen/SDF #2). A hard seed
//! puts its edge halfway to its neighbour's centre, as the binary convention does.
//!
//! Distances to the nearest segment are propagated like dead reckoning (3x3 neighbours plus
//! reverse row sweeps, forward then backward), each candidate scored by its true distance to the
//! pixel centre. The sign comes from the pixel's class (coverage >= 0.5 is inside), the value is
//! the distance from the pixel centre to the estimated edge, positive inside, in pixels.

use super::{Field, empty_mask_value};
use crate::mask::Coverage;

const NO_SEED: u32 = u32::MAX;

/// A piece of estimated edge: the foot point `c` of the edge line nearest the pixel centre, the
/// outward unit normal `n`, and the half length of the segment along the edge.
#[derive(Debug, Clone, Copy)]
struct Seed {
    cx: f32,
    cy: f32,
    nx: f32,
    ny: f32,
    half_length: f32,
}

impl Seed {
    /// Squared distance from (x, y) to the segment.
    #[inline]
    fn squared_distance(&self, x: f32, y: f32) -> f32 {
        let (vx, vy) = (x - self.cx, y - self.cy);
        let across = vx * self.nx + vy * self.ny;
        let along = (vy * self.nx - vx * self.ny).abs() - self.half_length;
        let beyond = along.max(0.0);
        across * across + beyond * beyond
    }
}

/// G&S's `edgedf`: the distance from a pixel centre to the edge line with gradient (gx, gy) that
/// leaves coverage `a` inside the unit square; positive when the centre is outside (a < 0.5).
pub fn edge_offset(gx: f32, gy: f32, a: f32) -> f32 {
    let length = gx.hypot(gy);
    if gx == 0.0 || gy == 0.0 || length == 0.0 {
        return 0.5 - a;
    }
    let (mut gx, mut gy) = ((gx / length).abs(), (gy / length).abs());
    if gx < gy {
        std::mem::swap(&mut gx, &mut gy);
    }
    let a1 = 0.5 * gy / gx;
    if a < a1 {
        0.5 * (gx + gy) - (2.0 * gx * gy * a).sqrt()
    } else if a < 1.0 - a1 {
        (0.5 - a) * gx
    } else {
        -0.5 * (gx + gy) + (2.0 * gx * gy * (1.0 - a)).sqrt()
    }
}

/// The coverage-aware signed field of `coverage`.
pub fn signed_field(coverage: &Coverage) -> Field {
    let (width, height) = (coverage.width, coverage.height);
    let seeds = find_seeds(coverage);
    if seeds.iter().all(|&seed| seed == NO_SEED) {
        // No seed means no inside pixel at all (a full image seeds along the frame).
        return Field { width, height, values: vec![empty_mask_value(width, height); width * height] };
    }
    let table = seed_table(coverage, &seeds);
    let mut best = seeds;
    let mut squared: Vec<f32> = best
        .iter()
        .enumerate()
        .map(|(i, &seed)| {
            if seed == NO_SEED {
                f32::INFINITY
            } else {
                table[seed as usize].squared_distance((i % width) as f32, (i / width) as f32)
            }
        })
        .collect();
    let mut sweep = |rows: &mut dyn Iterator<Item = usize>, row_step: isize| {
        for y in rows {
            let neighbour_row = y as isize + row_step;
            let fy = y as f32;
            let try_seed = |seed: u32, x: usize, best: &mut [u32], squared: &mut [f32]| {
                if seed == NO_SEED {
                    return;
                }
                let distance = table[seed as usize].squared_distance(x as f32, fy);
                let index = y * width + x;
                // Ties keep the smaller seed index, so the result is independent of visit order.
                if distance < squared[index] || (distance == squared[index] && seed < best[index]) {
                    squared[index] = distance;
                    best[index] = seed;
                }
            };
            if (0..height as isize).contains(&neighbour_row) {
                let neighbour_row = neighbour_row as usize;
                for x in 0..width {
                    for nx in x.saturating_sub(1)..(x + 2).min(width) {
                        let seed = best[neighbour_row * width + nx];
                        try_seed(seed, x, &mut best, &mut squared);
                    }
                }
            }
            for x in 1..width {
                let seed = best[y * width + x - 1];
                try_seed(seed, x, &mut best, &mut squared);
            }
            for x in (0..width.saturating_sub(1)).rev() {
                let seed = best[y * width + x + 1];
                try_seed(seed, x, &mut best, &mut squared);
            }
        }
    };
    sweep(&mut (0..height), -1);
    sweep(&mut (0..height).rev(), 1);
    let values = squared
        .iter()
        .zip(&coverage.values)
        .map(|(&squared, &a)| if a >= 0.5 { squared.sqrt() } else { -squared.sqrt() })
        .collect();
    Field { width, height, values }
}

/// Coverage with the frame beyond the border (outside, 0).
fn coverage_at(coverage: &Coverage, x: isize, y: isize) -> f32 {
    if x < 0 || y < 0 || x >= coverage.width as isize || y >= coverage.height as isize {
        0.0
    } else {
        coverage.values[y as usize * coverage.width + x as usize]
    }
}

/// Marks the seed pixels with their own index (others [`NO_SEED`]), densely renumbered.
fn find_seeds(coverage: &Coverage) -> Vec<u32> {
    let (width, height) = (coverage.width, coverage.height);
    let mut next = 0u32;
    let mut seeds = vec![NO_SEED; width * height];
    for y in 0..height {
        for x in 0..width {
            let a = coverage.values[y * width + x];
            let (xi, yi) = (x as isize, y as isize);
            let is_seed = if a > 0.0 && a < 1.0 {
                true
            } else {
                // A hard edge: full against empty (the frame counts as empty).
                let opposite = if a >= 1.0 { 0.0 } else { 1.0 };
                [(xi, yi - 1), (xi - 1, yi), (xi + 1, yi), (xi, yi + 1)]
                    .iter()
                    .any(|&(nx, ny)| coverage_at(coverage, nx, ny) == opposite)
            };
            if is_seed {
                seeds[y * width + x] = next;
                next += 1;
            }
        }
    }
    seeds
}

/// The edge piece of every seed, in seed order.
fn seed_table(coverage: &Coverage, seeds: &[u32]) -> Vec<Seed> {
    let width = coverage.width;
    let mut table = Vec::new();
    for (index, &seed) in seeds.iter().enumerate() {
        if seed == NO_SEED {
            continue;
        }
        let (x, y) = ((index % width) as isize, (index / width) as isize);
        let at = |dx: isize, dy: isize| coverage_at(coverage, x + dx, y + dy);
        let root2 = std::f32::consts::SQRT_2;
        let gx = at(1, -1) + root2 * at(1, 0) + at(1, 1) - at(-1, -1) - root2 * at(-1, 0) - at(-1, 1);
        let gy = at(-1, 1) + root2 * at(0, 1) + at(1, 1) - at(-1, -1) - root2 * at(0, -1) - at(1, -1);
        let length = gx.hypot(gy);
        // The gradient points inwards; the normal outwards. A seed without gradient (a lone
        // partial pixel in a flat neighbourhood) gets an arbitrary but fixed direction.
        let (nx, ny) = if length > 0.0 { (-gx / length, -gy / length) } else { (1.0, 0.0) };
        let a = at(0, 0);
        let inside_offset = if a > 0.0 && a < 1.0 {
            -edge_offset(gx, gy, a)
        } else {
            let half_step = 0.5 * nx.abs().max(ny.abs());
            if a >= 1.0 { half_step } else { -half_step }
        };
        table.push(Seed {
            cx: x as f32 + inside_offset * nx,
            cy: y as f32 + inside_offset * ny,
            nx,
            ny,
            half_length: 0.5 * (nx.abs() + ny.abs()),
        });
        debug_assert_eq!(table.len() - 1, seed as usize);
    }
    table
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edge_offset_leaves_the_covered_area_inside() {
        // Axis-aligned: a 30 % covered pixel has its centre 0.2 outside the edge.
        assert!((edge_offset(1.0, 0.0, 0.3) - 0.2).abs() < 1e-6);
        // Diagonal, half covered: the edge passes through the centre.
        assert!(edge_offset(1.0, 1.0, 0.5).abs() < 1e-6);
        // Diagonal, a corner triangle of area a: legs sqrt(2a), the centre sqrt(2)/2 - sqrt(a) away.
        let a = 0.08f32;
        let expected = std::f32::consts::FRAC_1_SQRT_2 - a.sqrt();
        assert!((edge_offset(1.0, 1.0, a) - expected).abs() < 1e-5);
        // Symmetric in coverage.
        assert!((edge_offset(0.3, 0.9, 0.2) + edge_offset(0.3, 0.9, 0.8)).abs() < 1e-6);
    }
}
