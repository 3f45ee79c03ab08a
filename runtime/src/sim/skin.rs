//! Skinning: the intermediate polygons between segments, built at run time (digest §3.2). Each
//! branch becomes one triangle strip, two vertices per joint, its width from the segment thickness
//! and its UVs into the straightened strip texture. This is what the preview draws.
//!
//! Joints are mitred: the two vertices of a joint lie on the bisector of the adjacent segments'
//! normals, so neighbouring quads share an edge (no cracks). At a tight bend a full mitre would
//! push the inner vertex past the next joint and fold the strip over; each mitre is shortened
//! just enough to keep every triangle's orientation (see [`limit_mitres`]).

use glam::Vec2;

use super::plant::Plant;

/// Fraction of the fold-over limit a mitre may use: below 1 so that the thinnest quad at the
/// tightest bend still has positive area.
const MITRE_SAFETY: f32 = 0.9;

/// Below this cosine of the half bend angle (a bend beyond about 179.99 degrees) the joint has no
/// usable bisector and gets zero width.
const MIN_HALF_COSINE: f32 = 1e-4;

/// One branch's strip in a [`SkinMesh`]: vertices `first_vertex ..` in the order left, right of
/// joint 0, left, right of joint 1, ..., drawn as a triangle strip.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SkinStrip {
    pub first_vertex: u32,
    pub vertex_count: u32,
    /// Part whose strip texture the UVs point into.
    pub part: u32,
}

/// A plant's skin: world positions and texture coordinates, one strip per branch.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SkinMesh {
    pub positions: Vec<Vec2>,
    pub uvs: Vec<Vec2>,
    pub strips: Vec<SkinStrip>,
    // Scratch reused every frame: bisector and mitre length per joint of the current branch.
    bisectors: Vec<Vec2>,
    mitres: Vec<f32>,
    /// Full-grown half width per joint: v spans it, so a growing branch squeezes its texture
    /// rather than cropping it.
    half_widths: Vec<f32>,
}

impl SkinMesh {
    /// The triangles of a strip with one consistent winding, as a GPU draws a strip: for a
    /// straight branch every signed area (b - a) x (c - a) is negative (y down).
    pub fn triangles(&self, strip: &SkinStrip) -> impl Iterator<Item = [Vec2; 3]> + '_ {
        let first = strip.first_vertex as usize;
        let count = strip.vertex_count as usize;
        (0..count.saturating_sub(2)).map(move |k| {
            let [a, b, c] = [first + k, first + k + 1, first + k + 2].map(|v| self.positions[v]);
            if k % 2 == 0 { [a, b, c] } else { [b, a, c] }
        })
    }

    /// The largest positive signed area among the strip's triangles, relative to the square of the
    /// local width: above 0 means a triangle flipped (a fold-over).
    pub fn worst_fold(&self) -> f32 {
        let mut worst = f32::NEG_INFINITY;
        for strip in &self.strips {
            for [a, b, c] in self.triangles(strip) {
                let area = 0.5 * (b - a).perp_dot(c - a);
                let scale = (b - a).length_squared().max((c - a).length_squared()).max(1e-12);
                worst = worst.max(area / scale);
            }
        }
        worst
    }

    pub fn is_finite(&self) -> bool {
        self.positions.iter().chain(&self.uvs).all(|v| v.is_finite())
    }
}

/// The left normal of a direction: with y down, looking along `direction`, left is `(d.y, -d.x)`.
fn left_of(direction: Vec2) -> Vec2 {
    Vec2::new(direction.y, -direction.x)
}

/// Rebuilds `mesh` from the plant's current pose.
pub fn skin_plant(plant: &Plant, mesh: &mut SkinMesh) {
    let model = &*plant.model;
    let state = &plant.state;
    mesh.positions.clear();
    mesh.uvs.clear();
    mesh.strips.clear();
    for branch in &model.branches {
        let first = branch.first_segment as usize;
        let count = branch.segment_count as usize;
        let joints = count + 1;
        let first_vertex = mesh.positions.len() as u32;
        mesh.bisectors.clear();
        mesh.mitres.clear();
        mesh.half_widths.clear();
        // Per joint: bisector of the adjacent left normals and the full mitre length.
        for j in 0..joints {
            let before = if j > 0 { Some(first + j - 1) } else { None };
            let after = if j < count { Some(first + j) } else { None };
            let growth = |i: usize| {
                let full = model.segments[i].length;
                if full > 0.0 { (state.length[i] as f32 / full).clamp(0.0, 1.0) } else { 1.0 }
            };
            let (normal_before, normal_after) =
                (before.map(|i| left_of(state.direction[i])), after.map(|i| left_of(state.direction[i])));
            let (full_width, fraction) = match (before, after) {
                (Some(b), Some(a)) => {
                    (0.5 * (model.segments[b].thickness[1] + model.segments[a].thickness[0]), growth(b))
                }
                (Some(b), None) => (model.segments[b].thickness[1], growth(b)),
                (None, Some(a)) => (model.segments[a].thickness[0], growth(a)),
                (None, None) => (0.0, 1.0),
            };
            mesh.half_widths.push(0.5 * full_width);
            let half_width = 0.5 * full_width * fraction;
            let (bisector, cosine) = match (normal_before, normal_after) {
                (Some(nb), Some(na)) => match (nb + na).try_normalize() {
                    Some(bisector) => (bisector, bisector.dot(nb)),
                    None => (nb, 0.0),
                },
                (Some(n), None) | (None, Some(n)) => (n, 1.0),
                (None, None) => (Vec2::ZERO, 0.0),
            };
            mesh.bisectors.push(bisector);
            mesh.mitres.push(if cosine < MIN_HALF_COSINE { 0.0 } else { half_width / cosine });
        }
        limit_mitres(
            &mut mesh.mitres,
            &mesh.bisectors,
            &state.direction[first..first + count],
            &state.length[first..first + count],
        );
        for j in 0..joints {
            let position = if j == 0 { plant.world_base(first) } else { plant.world_end(first + j - 1) };
            let offset = mesh.bisectors[j] * mesh.mitres[j];
            let u = if j == 0 { model.segments[first].u[0] } else { model.segments[first + j - 1].u[1] };
            // The left vertex samples the strip's left half (v below the spine's row).
            let dv = mesh.half_widths[j] * branch.v_per_unit;
            mesh.positions.extend([position + offset, position - offset]);
            mesh.uvs.extend([Vec2::new(u, branch.v_centre - dv), Vec2::new(u, branch.v_centre + dv)]);
        }
        mesh.strips.push(SkinStrip { first_vertex, vertex_count: 2 * joints as u32, part: branch.part });
    }
}

/// Shortens mitres so that no triangle of the strip flips.
///
/// In the frame of segment i (x along it, y to its left), let joint j's offset be `mu_j * b_j`
/// with `b_j = (A, Y)` and joint j+1's be `mu_k * b_k` with `b_k = (B, Z)`; Y, Z > 0 for any bend
/// below 180 degrees. Both triangles of the quad keep the orientation of a straight strip exactly
/// when `mu_k * D / Y < l` and `mu_j * (-D) / Z < l`, with `D = A Z - Y B` (the sine between the
/// two bisectors). At most one of the two binds, and each bounds a single mitre with a coefficient
/// that no other mitre changes, so shortening one never breaks another.
fn limit_mitres(mitres: &mut [f32], bisectors: &[Vec2], directions: &[Vec2], lengths: &[f64]) {
    for (i, (&direction, &length)) in directions.iter().zip(lengths).enumerate() {
        let left = left_of(direction);
        let (start, end) = (bisectors[i], bisectors[i + 1]);
        let (a, y) = (start.dot(direction), start.dot(left));
        let (b, z) = (end.dot(direction), end.dot(left));
        let d = a * z - y * b;
        let room = MITRE_SAFETY * length as f32;
        if d > 0.0 && y > 0.0 {
            mitres[i + 1] = mitres[i + 1].min(room * y / d);
        } else if d < 0.0 && z > 0.0 {
            mitres[i] = mitres[i].min(room * z / -d);
        }
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use proptest::prelude::*;

    use super::*;
    use crate::sim::plant::{ChainSpec, PlantModel};

    fn bent_chain(lengths: &[f32], bends: &[f32], widths: &[f32]) -> Plant {
        let spec = ChainSpec { count: lengths.len(), ..ChainSpec::default() };
        let mut model = PlantModel::chain("bent", Vec2::new(5.0, 5.0), 0.3, &spec);
        for (i, segment) in model.segments.iter_mut().enumerate() {
            segment.length = lengths[i];
            if i > 0 {
                segment.rest_angle = bends[i - 1];
            }
            segment.thickness = [widths[i], widths[i + 1]];
        }
        Plant::new(Arc::new(model), 0.0)
    }

    #[test]
    fn straight_branch_has_its_thickness_and_shares_joint_vertices() {
        let plant = bent_chain(&[1.0, 2.0, 1.5], &[0.0, 0.0], &[0.4, 0.3, 0.2, 0.1]);
        let mut mesh = SkinMesh::default();
        skin_plant(&plant, &mut mesh);
        assert_eq!(mesh.strips.len(), 1);
        assert_eq!(mesh.strips[0].vertex_count, 8);
        for j in 0..4 {
            let width = (mesh.positions[2 * j] - mesh.positions[2 * j + 1]).length();
            let expected = [0.4, 0.3, 0.2, 0.1][j];
            assert!((width - expected).abs() < 1e-5, "joint {j}: {width}");
            let centre = 0.5 * (mesh.positions[2 * j] + mesh.positions[2 * j + 1]);
            let joint = if j == 0 { plant.world_base(0) } else { plant.world_end(j - 1) };
            assert!((centre - joint).length() < 1e-5);
        }
        // The left vertex is on the left looking base to tip (y down: direction (1, 0) has its
        // left at -y).
        let direction = plant.state.direction[0];
        assert!((mesh.positions[0] - mesh.positions[1]).dot(left_of(direction)) > 0.0);
        assert!(mesh.worst_fold() < 0.0);
    }

    #[test]
    fn uvs_run_along_the_strip_and_span_the_drawn_width_around_the_spine() {
        let mut plant = bent_chain(&[1.0, 1.0], &[0.5], &[0.2, 0.4, 0.2]);
        let mut model = (*plant.model).clone();
        // A strip 64 texels high with the branch's rectangle at rows 16..48, one texel per unit.
        model.branches[0].v_centre = 32.0 / 64.0;
        model.branches[0].v_per_unit = 1.0 / 64.0;
        plant = Plant::new(Arc::new(model), 0.0);
        let mut mesh = SkinMesh::default();
        skin_plant(&plant, &mut mesh);
        let us: Vec<f32> = mesh.uvs.iter().step_by(2).map(|uv| uv.x).collect();
        assert_eq!(us, vec![0.0, 0.5, 1.0]);
        for (j, width) in [0.2f32, 0.4, 0.2].into_iter().enumerate() {
            let (left, right) = (mesh.uvs[2 * j].y, mesh.uvs[2 * j + 1].y);
            assert!((left - (32.0 - width / 2.0) / 64.0).abs() < 1e-6, "joint {j}");
            assert!((right - (32.0 + width / 2.0) / 64.0).abs() < 1e-6, "joint {j}");
        }
    }

    #[test]
    fn a_hairpin_bend_does_not_fold_the_strip() {
        let plant = bent_chain(&[1.0, 0.1, 1.0], &[2.9, 0.2], &[0.6, 0.6, 0.6, 0.6]);
        let mut mesh = SkinMesh::default();
        skin_plant(&plant, &mut mesh);
        assert!(mesh.worst_fold() <= 0.0, "fold {}", mesh.worst_fold());
        assert!(mesh.is_finite());
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(512))]
        #[test]
        fn no_triangle_ever_flips(
            lengths in prop::collection::vec(0.0f32..3.0, 2..8),
            bends in prop::collection::vec(-3.1f32..3.1, 7),
            widths in prop::collection::vec(0.0f32..2.0, 9),
        ) {
            let n = lengths.len();
            let plant = bent_chain(&lengths, &bends[..n - 1], &widths[..n + 1]);
            let mut mesh = SkinMesh::default();
            skin_plant(&plant, &mut mesh);
            prop_assert!(mesh.is_finite());
            prop_assert!(mesh.worst_fold() <= 1e-6, "fold {}", mesh.worst_fold());
        }
    }
}
