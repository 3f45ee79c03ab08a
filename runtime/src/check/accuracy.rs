//! What a distance-field encoding and resolution cost in collision accuracy (docs/techniques.md
//! §1.4, §8.6): residual penetration after one projection, normal error, and the resolution
//! trade-off.

use glam::Vec2;
use serde::Serialize;

use crate::format::sdf;
use crate::sim::terrain::DistanceField;

/// Errors of one field against the truth over a set of probe points.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ProjectionStats {
    pub probes: usize,
    /// Depth left after one projection, texels of the truth's level 0.
    pub residual_max: f32,
    pub residual_p99: f32,
    /// Angle between the field's 4-sample normal and the true normal at the probe, degrees.
    pub normal_max_deg: f32,
    pub normal_p99_deg: f32,
}

/// The truth at a point: depth (texels, positive inside) and outward unit normal.
pub type Truth<'a> = &'a dyn Fn(Vec2) -> (f32, Vec2);

/// Projects every probe (inside the terrain) out once with `field`'s own depth and normal, and
/// measures the depth left by the truth, and the normal's angle to the true one.
pub fn measure_projection(field: &DistanceField, truth: Truth<'_>, probes: &[Vec2]) -> ProjectionStats {
    let mut residuals = Vec::with_capacity(probes.len());
    let mut angles = Vec::with_capacity(probes.len());
    for &probe in probes {
        let projected = field.project_out(probe);
        residuals.push(truth(projected).0.max(0.0));
        angles.push(angle_between(field.outward_normal(probe), truth(probe).1));
    }
    ProjectionStats {
        probes: probes.len(),
        residual_max: max(&residuals),
        residual_p99: percentile(&mut residuals, 0.99),
        normal_max_deg: max(&angles),
        normal_p99_deg: percentile(&mut angles, 0.99),
    }
}

/// The angle between two unit vectors in degrees.
pub fn angle_between(a: Vec2, b: Vec2) -> f32 {
    a.perp_dot(b).atan2(a.dot(b)).abs().to_degrees()
}

fn max(values: &[f32]) -> f32 {
    values.iter().copied().fold(0.0, f32::max)
}

/// The `fraction` quantile (nearest rank); 0 for no values.
pub fn percentile(values: &mut [f32], fraction: f64) -> f32 {
    if values.is_empty() {
        return 0.0;
    }
    values.sort_by(f32::total_cmp);
    let rank = ((values.len() as f64 * fraction).ceil() as usize).clamp(1, values.len());
    values[rank - 1]
}

/// The smooth-terrain measurement, built in so that every check reports it: a disc of
/// radius 64 texels sampled exactly at texel centres (the float field) and its A8 encoding at
/// `spread`, probed from 0.1 to 1 texel inside all round.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SmoothTerrainAccuracy {
    pub spread: f32,
    /// One A8 quantisation step, texels.
    pub a8_step: f32,
    pub float: ProjectionStats,
    pub a8: ProjectionStats,
}

pub fn smooth_terrain_accuracy(spread: f32) -> SmoothTerrainAccuracy {
    let size = 160u32;
    let radius = 64.0f32;
    let centre = Vec2::splat(size as f32 / 2.0);
    let distances: Vec<f32> = (0..size * size)
        .map(|k| radius - (Vec2::new((k % size) as f32 + 0.5, (k / size) as f32 + 0.5) - centre).length())
        .collect();
    let bytes: Vec<u8> = distances.iter().map(|&d| sdf::encode_a8(d, spread)).collect();
    let float = DistanceField::from_distances(size, size, distances).unwrap_or_else(unreachable_field);
    let a8 = DistanceField::from_a8(size, size, &bytes, spread).unwrap_or_else(unreachable_field);
    let truth = move |p: Vec2| {
        let offset = p - centre;
        (radius - offset.length(), offset.normalize_or(Vec2::X))
    };
    let mut probes = Vec::new();
    for k in 0..720 {
        let direction = Vec2::from_angle(k as f32 * std::f32::consts::TAU / 720.0 + 0.0123);
        for depth in [0.1, 0.25, 0.5, 0.75, 1.0] {
            probes.push(centre + direction * (radius - depth));
        }
    }
    SmoothTerrainAccuracy {
        spread,
        a8_step: sdf::a8_step(spread),
        float: measure_projection(&float, &truth, &probes),
        a8: measure_projection(&a8, &truth, &probes),
    }
}

fn unreachable_field() -> DistanceField {
    // The sizes above are fixed and consistent; keep the function total without a panic.
    DistanceField::from_distances(1, 1, vec![0.0]).unwrap_or_else(|| unreachable!())
}

/// Points on the zero level set of `field`: where it changes sign between horizontally or
/// vertically adjacent texel centres, linearly interpolated, at least `margin` texels from the
/// image edge. At most `limit` of them, evenly strided, in raster order.
pub fn surface_points(field: &DistanceField, limit: usize, margin: f32) -> Vec<Vec2> {
    let (low, high) = (Vec2::splat(margin), Vec2::new(field.width() as f32 - margin, field.height() as f32 - margin));
    let (w, h) = (field.width() as usize, field.height() as usize);
    let d = field.distances();
    let mut points = Vec::new();
    for j in 0..h {
        for i in 0..w {
            let here = d[j * w + i];
            let centre = Vec2::new(i as f32 + 0.5, j as f32 + 0.5);
            for (neighbour, step) in [(i + 1 < w).then(|| d[j * w + i + 1]), (j + 1 < h).then(|| d[(j + 1) * w + i])]
                .into_iter()
                .zip([Vec2::X, Vec2::Y])
            {
                if let Some(there) = neighbour
                    && (here > 0.0) != (there > 0.0)
                {
                    let t = here / (here - there);
                    let point = centre + step * t;
                    if point.cmpge(low).all() && point.cmple(high).all() {
                        points.push(point);
                    }
                }
            }
        }
    }
    if points.len() > limit && limit > 0 {
        let stride = points.len().div_ceil(limit);
        points = points.into_iter().step_by(stride).collect();
    }
    points
}

/// Probe points `depths` texels inside the surface of `field`, along its normals.
pub fn probes_inside(field: &DistanceField, surface: &[Vec2], depths: &[f32]) -> Vec<Vec2> {
    let mut probes = Vec::with_capacity(surface.len() * depths.len());
    for &point in surface {
        let inward = -field.outward_normal(point);
        probes.extend(depths.iter().map(|&depth| point + inward * depth));
    }
    probes
}

/// One row of the resolution trade-off: the same terrain at 1 / `factor` of the resolution.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ResolutionRow {
    pub factor: u32,
    pub width: u32,
    pub height: u32,
    /// A8 bytes of the field at this resolution.
    pub bytes: u64,
    /// True when the row is the payload's own mip level, false when decimated from level 0.
    pub from_mip: bool,
    /// Where this field puts the surface, against the full-resolution float field: texels of
    /// level 0.
    pub surface_max: f32,
    pub surface_p99: f32,
    pub normal_max_deg: f32,
    pub normal_p99_deg: f32,
}

/// The trade-off table: level 0 and each coarser level, from the payload's mips where it has
/// them, otherwise decimated, compared with the full-resolution `truth` at its surface points.
/// Points within two coarsest texels of the image edge are left out: there every level
/// extrapolates by the beyond-the-border rule from its own outermost centres, which differ by
/// construction.
pub fn resolution_tradeoff(truth: &DistanceField, mips: &[DistanceField], factors: &[u32]) -> Vec<ResolutionRow> {
    let margin = 2.0 * factors.iter().copied().max().unwrap_or(1) as f32;
    let surface = surface_points(truth, 20_000, margin);
    let mut rows = Vec::with_capacity(factors.len());
    for &factor in factors {
        let level = factor.trailing_zeros() as usize;
        let (coarse, from_mip) = match mips.get(level) {
            Some(mip) if factor.is_power_of_two() => (mip.clone(), true),
            _ => (truth.decimate(factor), false),
        };
        let scale = factor as f32;
        let mut offsets = Vec::with_capacity(surface.len());
        let mut angles = Vec::with_capacity(surface.len());
        for &point in &surface {
            let coarse_point = point / scale;
            offsets.push((coarse.sample(coarse_point) * scale).abs());
            angles.push(angle_between(coarse.outward_normal(coarse_point), truth.outward_normal(point)));
        }
        rows.push(ResolutionRow {
            factor,
            width: coarse.width(),
            height: coarse.height(),
            bytes: coarse.a8_bytes(),
            from_mip,
            surface_max: max(&offsets),
            surface_p99: percentile(&mut offsets, 0.99),
            normal_max_deg: max(&angles),
            normal_p99_deg: percentile(&mut angles, 0.99),
        });
    }
    rows
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn smooth_terrain_meets_its_bounds() {
        let accuracy = smooth_terrain_accuracy(8.0);
        assert_eq!(accuracy.float.probes, 3600);
        assert!(accuracy.float.residual_max <= 0.01, "{:?}", accuracy.float);
        assert!(accuracy.float.normal_max_deg <= 0.1, "{:?}", accuracy.float);
        assert!(accuracy.a8.residual_max <= accuracy.a8_step, "{:?}", accuracy.a8);
        assert!(accuracy.a8.normal_max_deg <= 3.0, "{:?}", accuracy.a8);
    }

    #[test]
    fn percentile_is_nearest_rank() {
        let mut values = [5.0, 1.0, 3.0, 2.0, 4.0];
        assert_eq!(percentile(&mut values, 0.5), 3.0);
        assert_eq!(percentile(&mut values, 1.0), 5.0);
        assert_eq!(percentile(&mut [], 0.5), 0.0);
    }

    #[test]
    fn surface_points_of_a_flat_ground_lie_on_it() {
        let distances = (0..32 * 16).map(|k| (k / 32) as f32 + 0.5 - 7.25).collect();
        let field = DistanceField::from_distances(32, 16, distances).expect("field");
        let points = surface_points(&field, 1000, 0.0);
        assert_eq!(points.len(), 32);
        assert!(points.iter().all(|p| (p.y - 7.25).abs() < 1e-5));
    }

    #[test]
    fn coarser_fields_place_the_surface_less_accurately() {
        let centre = Vec2::new(50.0, 40.0);
        let distances = (0..128 * 96)
            .map(|k| 30.0 - (Vec2::new((k % 128) as f32 + 0.5, (k / 128) as f32 + 0.5) - centre).length())
            .collect();
        let field = DistanceField::from_distances(128, 96, distances).expect("field");
        let rows = resolution_tradeoff(&field, &[], &[1, 2, 4, 8]);
        assert!(rows[0].surface_max < 1e-4);
        assert!(rows.windows(2).all(|pair| pair[1].surface_max >= pair[0].surface_max));
        assert_eq!(rows[3].bytes, 16 * 12);
    }
}
