//! Skinning: the intermediate polygons between segments, built at run time (docs/techniques.md
//! §3.2). Each branch becomes one triangle strip, two vertices per joint, its width from the
//! segment thickness and its UVs into the straightened strip texture. This is what the preview
//! draws.
//!
//! Joints are mitred: the two vertices of a joint lie on the bisector of the adjacent segments'
//! normals, so neighbouring quads share an edge (no cracks). At a tight bend a full mitre would
//! push the inner vertex past the next joint and fold the strip over; each mitre is shortened
//! just enough to keep every triangle's orientation (see `limit_mitres`).
//!
//! The mesh's layout (strips, vertex count) and its UVs depend only on the plant's model, so they
//! are written once; every step rewrites only the positions, in place.

use std::sync::Arc;

use glam::Vec2;

use super::plant::{Plant, PlantModel};

/// Fraction of the fold-over limit a mitre may use: below 1 so that the thinnest quad at the
/// tightest bend still has positive area.
const MITRE_SAFETY: f32 = 0.9;

/// Below this cosine of the half bend angle (a bend beyond about 178.9 degrees, a hairpin) the
/// joint gets zero width. The mitre limit's coefficients (`Y`, `Z` in `limit_mitres`) are
/// `2 cos^2(half bend)`, computed from f32 unit vectors to about 1e-7: at 1e-4 (cos^2 = 1e-8)
/// their sign was rounding noise and a plant folded double under 100 g flipped its skin (fold
/// 0.057); at 1e-2 they are good to 0.05 %, well inside [`MITRE_SAFETY`].
const MIN_HALF_COSINE: f32 = 1e-2;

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
    positions: Vec<Vec2>,
    uvs: Vec<Vec2>,
    strips: Vec<SkinStrip>,
    /// The model the layout, the UVs and the joint widths were built for.
    model: Option<Arc<PlantModel>>,
    /// Per joint, strip by strip: the full-grown half width (v spans it, so a growing branch
    /// squeezes its texture rather than cropping it), and the full length of the segment whose
    /// growth scales it.
    half_widths: Vec<f32>,
    full_lengths: Vec<f32>,
}

impl SkinMesh {
    /// World positions, strip after strip.
    pub fn positions(&self) -> &[Vec2] {
        &self.positions
    }

    /// Texture coordinates, one per position, normalised to the part's strip texture.
    pub fn uvs(&self) -> &[Vec2] {
        &self.uvs
    }

    pub fn strips(&self) -> &[SkinStrip] {
        &self.strips
    }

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

    /// The largest signed area among the strip's triangles beyond what rounding their vertices to
    /// f32 can produce, relative to the square of the local width: above 0 means a triangle flipped
    /// (a fold-over). The allowance matters where a quad has no area at all (a segment that has
    /// not started growing): far from the origin, its triangles' areas are rounding noise of
    /// either sign (measured: 1.8e-5 at coordinates near 500, for a width of 2.5).
    pub fn worst_fold(&self) -> f32 {
        let mut worst = f32::NEG_INFINITY;
        for strip in &self.strips {
            for [a, b, c] in self.triangles(strip) {
                let area = 0.5 * (b - a).perp_dot(c - a);
                let scale = (b - a).length_squared().max((c - a).length_squared()).max(1e-12);
                // Each coordinate is within half an ulp of its magnitude, and moving a vertex by d
                // changes the area by at most d times half the opposite edge; the area's own
                // rounding is below epsilon times the edges' product.
                let magnitude = a.abs().max(b.abs()).max(c.abs()).max_element();
                let perimeter = (b - a).length() + (c - b).length() + (a - c).length();
                let rounding = f32::EPSILON * (magnitude * perimeter + scale);
                worst = worst.max((area - rounding) / scale);
            }
        }
        worst
    }

    pub fn is_finite(&self) -> bool {
        self.positions.iter().chain(&self.uvs).all(|v| v.is_finite())
    }

    /// Sizes the buffers for `model` and writes what depends on it alone: strips, UVs and the
    /// joints' full widths.
    fn lay_out(&mut self, model: &Arc<PlantModel>) {
        self.strips.clear();
        self.uvs.clear();
        self.half_widths.clear();
        self.full_lengths.clear();
        let segments = &model.segments;
        for branch in &model.branches {
            let first = branch.first_segment as usize;
            let count = branch.segment_count as usize;
            let first_vertex = self.uvs.len() as u32;
            for j in 0..=count {
                let before = j.checked_sub(1).map(|j| &segments[first + j]);
                let after = (j < count).then(|| &segments[first + j]);
                let full_width = match (before, after) {
                    (Some(b), Some(a)) => 0.5 * (b.thickness[1] + a.thickness[0]),
                    (Some(b), None) => b.thickness[1],
                    (None, Some(a)) => a.thickness[0],
                    (None, None) => 0.0,
                };
                // The joint grows with the segment before it, the first one with the one after.
                let growing = before.or(after);
                self.half_widths.push(0.5 * full_width);
                self.full_lengths.push(growing.map_or(0.0, |s| s.length));
                let u = before.map_or_else(|| after.map_or(0.0, |a| a.u[0]), |b| b.u[1]);
                // The left vertex samples the strip's left half (v below the spine's row).
                let dv = 0.5 * full_width * branch.v_per_unit;
                self.uvs.extend([Vec2::new(u, branch.v_centre - dv), Vec2::new(u, branch.v_centre + dv)]);
            }
            self.strips.push(SkinStrip { first_vertex, vertex_count: 2 * (count as u32 + 1), part: branch.part });
        }
        self.positions.clear();
        self.positions.resize(self.uvs.len(), Vec2::ZERO);
        self.model = Some(Arc::clone(model));
    }
}

/// The left normal of a direction: with y down, looking along `direction`, left is `(d.y, -d.x)`.
fn left_of(direction: Vec2) -> Vec2 {
    Vec2::new(direction.y, -direction.x)
}

/// How much of a joint's width has grown: its segment's length over its full length.
fn grown_fraction(length: f64, full: f32) -> f32 {
    let length = length as f32;
    if length >= full {
        1.0
    } else if full > 0.0 {
        (length / full).clamp(0.0, 1.0)
    } else {
        1.0
    }
}

/// A joint's vertex offset is `sum * scale`, where `sum` is the sum of the adjacent segments' unit
/// left normals (twice the one normal at a strip's end). With `|sum| = 2 cos(half bend)` the
/// bisector is `sum / |sum|` and the full mitre `half_width / cos(half bend)`, so the scale is
/// `2 half_width / |sum|^2`: no square root. Zero where the bisector is unusable.
fn mitre_scale(sum: Vec2, half_width: f32) -> f32 {
    let squared = sum.length_squared();
    if squared < 4.0 * MIN_HALF_COSINE * MIN_HALF_COSINE { 0.0 } else { 2.0 * half_width / squared }
}

/// Shortens the mitres at the two ends of one segment so that neither triangle of its quad flips.
///
/// In the frame of the segment (x along `direction`, y to its left), let the joint at its base have
/// offset `scale_j * s_j` with `s_j = (A, Y)` and the joint at its end `scale_k * s_k` with `s_k =
/// (B, Z)`; Y, Z > 0 for any bend below 180 degrees. Both triangles of the quad keep the
/// orientation of a straight strip exactly when `scale_k * D / Y < l` and `scale_j * (-D) / Z < l`,
/// with `D = A Z - Y B`. The conditions are invariant under rescaling either `s`, so the
/// unnormalised sums serve as well as the unit bisectors. At most one of the two binds, and each
/// bounds a single mitre with a coefficient that no other mitre changes, so shortening one never
/// breaks another.
fn limit_mitres(start: (Vec2, &mut f32), end: (Vec2, &mut f32), direction: Vec2, length: f32) {
    let left = left_of(direction);
    let (a, y) = (start.0.dot(direction), start.0.dot(left));
    let (b, z) = (end.0.dot(direction), end.0.dot(left));
    let d = a * z - y * b;
    let room = MITRE_SAFETY * length;
    if d > 0.0 && y > 0.0 {
        *end.1 = end.1.min(room * y / d);
    } else if d < 0.0 && z > 0.0 {
        *start.1 = start.1.min(room * z / -d);
    }
}

/// Rebuilds `mesh`'s positions from the plant's current pose, in place; its layout and UVs are
/// rebuilt only when the mesh was last used for another model.
pub fn skin_plant(plant: &Plant, mesh: &mut SkinMesh) {
    let model = &plant.model;
    if !mesh.model.as_ref().is_some_and(|built| Arc::ptr_eq(built, model)) {
        mesh.lay_out(model);
    }
    let state = plant.state();
    let root = model.root;
    let mut joint_first = 0;
    for (branch, strip) in model.branches.iter().zip(&mesh.strips) {
        let first = branch.first_segment as usize;
        let count = branch.segment_count as usize;
        let joints = count + 1;
        let vertices = &mut mesh.positions[strip.first_vertex as usize..][..2 * joints];
        let half_widths = &mesh.half_widths[joint_first..][..joints];
        let full_lengths = &mesh.full_lengths[joint_first..][..joints];
        joint_first += joints;
        if count == 0 {
            // A branch without segments is a zero-width strip at its base.
            vertices.fill(state.base.get(first).map_or(root, |&base| root + base));
            continue;
        }
        let first_base = state.base[first];
        let directions = &state.direction[first..first + count];
        let bases = &state.base[first..first + count][..directions.len()];
        let lengths = &state.length[first..first + count][..directions.len()];
        // Joint j = i is the current one, its offset still open to the limit of segment i.
        let mut position = root + first_base;
        let mut sum = 2.0 * left_of(directions[0]);
        let mut scale = mitre_scale(sum, half_widths[0] * grown_fraction(lengths[0], full_lengths[0]));
        let (inner, last) = vertices.split_at_mut(2 * count);
        for (i, pair) in inner.chunks_exact_mut(2).enumerate() {
            let (direction, length) = (directions[i], lengths[i] as f32);
            let left = left_of(direction);
            let end_position = root + (bases[i] + direction * length);
            let end_sum = match directions.get(i + 1) {
                Some(&next) => left + left_of(next),
                None => 2.0 * left,
            };
            let mut end_scale =
                mitre_scale(end_sum, half_widths[i + 1] * grown_fraction(lengths[i], full_lengths[i + 1]));
            limit_mitres((sum, &mut scale), (end_sum, &mut end_scale), direction, length);
            let offset = sum * scale;
            pair[0] = position + offset;
            pair[1] = position - offset;
            (position, sum, scale) = (end_position, end_sum, end_scale);
        }
        if let [left, right] = last {
            let offset = sum * scale;
            (*left, *right) = (position + offset, position - offset);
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
        let direction = plant.state().direction[0];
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
    fn an_ungrown_segment_far_from_the_origin_is_no_fold_but_a_flipped_triangle_is() {
        // The meadow fern's stem at step 66: joint 15 (width 2.5) and joint 16 of segment 15, not
        // yet growing (length 0, so width 0 and the same point). The triangle has no area; rounded
        // to f32 at y near 512, its area came out +1.8e-5 (7e-6 of its width squared).
        let (a, b, c) = (Vec2::new(313.53067, 512.1943), Vec2::new(315.946, 511.59286), Vec2::new(314.73834, 511.8936));
        let raw = 0.5 * (b - a).perp_dot(c - a) / (b - a).length_squared();
        assert!(raw > 1e-6, "{raw}");
        let mut mesh = SkinMesh {
            positions: vec![a, b, c],
            strips: vec![SkinStrip { first_vertex: 0, vertex_count: 3, part: 0 }],
            ..SkinMesh::default()
        };
        assert!(mesh.worst_fold() <= 0.0, "fold {}", mesh.worst_fold());
        // Moving the end joint a tenth of the width off the line to the folded side is a fold
        // ((b - a) x perp(b - a) > 0).
        mesh.positions[2] += 0.25 * (b - a).perp().normalize();
        assert!(mesh.worst_fold() > 1e-3, "fold {}", mesh.worst_fold());
    }

    #[test]
    fn a_hairpin_bend_does_not_fold_the_strip() {
        let plant = bent_chain(&[1.0, 0.1, 1.0], &[2.9, 0.2], &[0.6, 0.6, 0.6, 0.6]);
        let mut mesh = SkinMesh::default();
        skin_plant(&plant, &mut mesh);
        assert!(mesh.worst_fold() <= 0.0, "fold {}", mesh.worst_fold());
        assert!(mesh.is_finite());
    }

    #[test]
    fn a_chain_folded_double_does_not_flip_its_skin() {
        // A fern under 100 g lay folded back on itself: segments 7.6 long and 3 wide with joints
        // of 179.98 degrees, which flipped a triangle (fold 0.057) while the hairpin's mitre
        // coefficients were rounding noise. Every bend within 2e-6 to 1e-1 rad of a full fold,
        // both ways, at several orientations.
        for orientation in 0..8 {
            for k in 0..60 {
                let short = 2e-6 * 1.2f32.powi(k);
                let bend = std::f32::consts::PI - short;
                let mut plant = bent_chain(&[7.6, 7.5, 7.4, 7.3], &[bend, -bend, bend], &[3.0; 5]);
                let mut model = (*plant.model).clone();
                model.segments[0].rest_angle = 0.4 * orientation as f32 - 1.6;
                plant = Plant::new(Arc::new(model), 0.0);
                let mut mesh = SkinMesh::default();
                skin_plant(&plant, &mut mesh);
                assert!(mesh.is_finite());
                assert!(
                    mesh.worst_fold() <= 1e-6,
                    "bend pi - {short}, orientation {orientation}: fold {}",
                    mesh.worst_fold()
                );
            }
        }
    }

    /// The skin computed the direct way, as it was first written: unit bisectors, full mitres
    /// `half_width / cos(half bend)`, then every segment's limit, then the vertices.
    fn skin_reference(plant: &Plant) -> Vec<Vec2> {
        let (model, state) = (&*plant.model, plant.state());
        let mut positions = Vec::new();
        for branch in &model.branches {
            let (first, count) = (branch.first_segment as usize, branch.segment_count as usize);
            let growth = |i: usize| (state.length[i] as f32 / model.segments[i].length).clamp(0.0, 1.0);
            let (mut bisectors, mut mitres) = (Vec::new(), Vec::new());
            for j in 0..=count {
                let before = j.checked_sub(1).map(|j| first + j);
                let after = (j < count).then_some(first + j);
                let (width, fraction) = match (before, after) {
                    (Some(b), Some(a)) => {
                        (0.5 * (model.segments[b].thickness[1] + model.segments[a].thickness[0]), growth(b))
                    }
                    (Some(b), None) => (model.segments[b].thickness[1], growth(b)),
                    (None, Some(a)) => (model.segments[a].thickness[0], growth(a)),
                    (None, None) => (0.0, 1.0),
                };
                let normals = [before, after].map(|i| i.map(|i| left_of(state.direction[i])));
                let (bisector, cosine) = match normals {
                    [Some(nb), Some(na)] => (nb + na).try_normalize().map_or((nb, 0.0), |b| (b, b.dot(nb))),
                    [Some(n), None] | [None, Some(n)] => (n, 1.0),
                    [None, None] => (Vec2::ZERO, 0.0),
                };
                bisectors.push(bisector);
                mitres.push(if cosine < MIN_HALF_COSINE { 0.0 } else { 0.5 * width * fraction / cosine });
            }
            for i in 0..count {
                let (start, end) = (mitres[i], mitres[i + 1]);
                let (mut start, mut end) = (start, end);
                let direction = state.direction[first + i];
                limit_mitres(
                    (bisectors[i], &mut start),
                    (bisectors[i + 1], &mut end),
                    direction,
                    state.length[first + i] as f32,
                );
                (mitres[i], mitres[i + 1]) = (start, end);
            }
            for j in 0..=count {
                let position = if j == 0 { plant.world_base(first) } else { plant.world_end(first + j - 1) };
                let offset = bisectors[j] * mitres[j];
                positions.extend([position + offset, position - offset]);
            }
        }
        positions
    }

    #[test]
    fn a_mesh_reused_for_another_plant_is_laid_out_for_that_plant() {
        let small = bent_chain(&[1.0, 2.0], &[0.3], &[0.2, 0.2, 0.2]);
        let large = bent_chain(&[1.0, 1.0, 1.0, 0.5], &[0.1, -0.2, 0.4], &[0.3, 0.2, 0.2, 0.1, 0.05]);
        let mut reused = SkinMesh::default();
        skin_plant(&small, &mut reused);
        skin_plant(&large, &mut reused);
        let mut fresh = SkinMesh::default();
        skin_plant(&large, &mut fresh);
        assert_eq!(
            (reused.positions(), reused.uvs(), reused.strips()),
            (fresh.positions(), fresh.uvs(), fresh.strips())
        );
        assert_eq!(fresh.positions().len(), 10);
    }

    /// Chains of 2 to 7 segments at least `min_length` long, bent anyhow, of any widths: lengths,
    /// and enough bends and joint widths for the longest (the chain uses the first ones).
    fn chain_shapes(min_length: f32) -> impl Strategy<Value = (Vec<f32>, Vec<f32>, Vec<f32>)> {
        (
            prop::collection::vec(min_length..3.0, 2..8),
            prop::collection::vec(-3.1f32..3.1, 7),
            prop::collection::vec(0.0f32..2.0, 9),
        )
    }

    /// A bent chain of the shape and its skin.
    fn skinned((lengths, bends, widths): &(Vec<f32>, Vec<f32>, Vec<f32>)) -> (Plant, SkinMesh) {
        let n = lengths.len();
        let plant = bent_chain(lengths, &bends[..n - 1], &widths[..n + 1]);
        let mut mesh = SkinMesh::default();
        skin_plant(&plant, &mut mesh);
        (plant, mesh)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(512))]
        #[test]
        fn positions_match_the_direct_construction(shape in chain_shapes(0.05)) {
            let (plant, mesh) = skinned(&shape);
            let expected = skin_reference(&plant);
            prop_assert_eq!(mesh.positions().len(), expected.len());
            // Rounding is amplified along with the mitre at a hairpin, so the offsets are compared
            // relative to their own length; a wrong construction is off by its whole length.
            for (k, (got, expected)) in mesh.positions().chunks(2).zip(expected.chunks(2)).enumerate() {
                let (centre, offset) = (0.5 * (expected[0] + expected[1]), 0.5 * (expected[0] - expected[1]));
                let tolerance = 1e-5 * (1.0 + (centre - plant.model.root).length()) + 1e-3 * offset.length();
                for side in 0..2 {
                    prop_assert!((got[side] - expected[side]).length() <= tolerance, "joint {} side {}: {:?} vs {:?}", k, side, got, expected);
                }
            }
        }

        #[test]
        fn no_triangle_ever_flips(shape in chain_shapes(0.0)) {
            let (_, mesh) = skinned(&shape);
            prop_assert!(mesh.is_finite());
            prop_assert!(mesh.worst_fold() <= 1e-6, "fold {}", mesh.worst_fold());
        }
    }
}
