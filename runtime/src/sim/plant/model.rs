//! The immutable description of a plant: its segments and branches in world units, assembled
//! from the format's plant and segment lists or built as a test chain.

use glam::Vec2;

use crate::format::plant::{Plant as PlantAssembly, SegmentList};
use crate::format::scene::PlantInstance;
use crate::sim::growth;

/// Marks a segment that hangs from a fixed anchor rather than from a parent segment.
pub const NO_PARENT: u32 = u32::MAX;

/// A segment shorter than this fraction of its full length is locked at its rest angle: its
/// inertia m l^2 / 3 vanishes at l = 0, and a bud has no business swinging.
pub const LOCK_FRACTION: f32 = 1e-3;

/// The immutable description of one segment, in world units.
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentModel {
    /// Index of the parent segment in the plant, or [`NO_PARENT`].
    pub parent: u32,
    /// Where the base sits along the parent, 0 at its base and 1 at its end.
    pub attach: f32,
    /// Anchor of a parentless segment, relative to the plant root.
    pub anchor: Vec2,
    /// Rest angle relative to the parent's direction (absolute for a parentless segment).
    pub rest_angle: f32,
    /// Full length.
    pub length: f32,
    pub mass: f32,
    pub stiffness: f32,
    pub damping: f32,
    /// Scene time at which growth starts, and its time constant.
    pub growth_start: f64,
    pub growth_tau: f64,
    /// Diameter at the base and at the end.
    pub thickness: [f32; 2],
    /// Texture u (normalised to the strip width) at the base and at the end.
    pub u: [f32; 2],
}

impl SegmentModel {
    /// m l^2 / 3: the segment's own inertia about its base at length `l`.
    pub fn rod_inertia(&self, length: f32) -> f32 {
        self.mass * length * length / 3.0
    }
}

/// A branch for skinning: a run of consecutive segments and where its strip lies in the texture.
#[derive(Debug, Clone, PartialEq)]
pub struct BranchModel {
    pub name: String,
    pub first_segment: u32,
    pub segment_count: u32,
    /// Normalised v of the branch's spine in the strip texture, and how much v changes per world
    /// unit across it (positive towards the branch's right). The strip holds the painted branch
    /// centred on the spine, one texel per part pixel.
    pub v_centre: f32,
    pub v_per_unit: f32,
    /// The part whose strip texture this branch samples.
    pub part: u32,
}

/// Everything about a plant that does not change while it moves. Segments are ordered so that a
/// parent always comes before its children; the segments of a branch are consecutive.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantModel {
    pub name: String,
    /// World position of the root.
    pub root: Vec2,
    pub segments: Vec<SegmentModel>,
    pub branches: Vec<BranchModel>,
}

impl PlantModel {
    /// Flattens a plant assembly into one segment array, placed and scaled by `instance`, with each
    /// part's preset multiplying its segments' mass, stiffness and damping. `lists[p]` is the
    /// segment list of `plant.parts[p]`; the loader has checked that they fit together.
    pub fn assemble(plant: &PlantAssembly, lists: &[&SegmentList], instance: &PlantInstance) -> Self {
        let scales: Vec<f32> = plant.parts.iter().map(|part| part.scale * instance.scale).collect();
        // first[p][b] = flattened index of the first segment of branch b of part p.
        let mut first: Vec<Vec<u32>> = Vec::with_capacity(lists.len());
        let mut segments = Vec::new();
        let mut branches = Vec::new();
        let planted = f64::from(instance.planted_at);
        for (part_index, list) in lists.iter().enumerate() {
            let scale = scales[part_index];
            let preset = plant.parts[part_index].preset;
            let attach = plant.parts[part_index].attach.as_ref();
            let strip_width = list.strip.width.max(1) as f32;
            let strip_height = list.strip.height.max(1) as f32;
            let mut part_first = Vec::with_capacity(list.branches.len());
            let root_branch = &list.branches[0];
            for branch in &list.branches {
                let start = segments.len() as u32;
                part_first.push(start);
                for (k, segment) in branch.segments.iter().enumerate() {
                    let (parent, attach_at, anchor, rest_angle) = if k > 0 {
                        (start + k as u32 - 1, 1.0, Vec2::ZERO, segment.relative_angle)
                    } else if let (Some(parent), Some(parent_segment)) = (branch.parent, branch.parent_segment) {
                        let parent_branch = &list.branches[parent as usize];
                        let parent_model = &parent_branch.segments[parent_segment as usize];
                        let span = parent_model.s_range[1] - parent_model.s_range[0];
                        let at = if span > 0.0 {
                            ((branch.attach_s - parent_model.s_range[0]) / span).clamp(0.0, 1.0)
                        } else {
                            1.0
                        };
                        (part_first[parent as usize] + parent_segment, at, Vec2::ZERO, segment.relative_angle)
                    } else if let Some(attachment) = attach {
                        // A part's root branches hang from the parent part's segment; extra root
                        // branches keep their traced angle to the first one.
                        let parent = first[attachment.part as usize][attachment.branch as usize] + attachment.segment;
                        let offset = segment.angle - root_branch.segments[0].angle;
                        (parent, attachment.at, Vec2::ZERO, attachment.angle + offset)
                    } else {
                        // The plant's own root branches stand on fixed anchors, the first one at the
                        // plant origin.
                        let offset = (Vec2::from(segment.start) - Vec2::from(root_branch.segments[0].start)) * scale;
                        (NO_PARENT, 0.0, offset, segment.relative_angle)
                    };
                    segments.push(SegmentModel {
                        parent,
                        attach: attach_at,
                        anchor,
                        rest_angle,
                        length: segment.length * scale,
                        mass: segment.mass * preset.mass_scale,
                        stiffness: segment.stiffness * preset.stiffness_scale,
                        damping: segment.damping * preset.damping_scale,
                        growth_start: planted + f64::from(segment.growth_start),
                        growth_tau: f64::from(segment.growth_tau),
                        thickness: [segment.thickness_start * scale, segment.thickness_end * scale],
                        u: [segment.u_range[0] / strip_width, segment.u_range[1] / strip_width],
                    });
                }
                let [_, y, _, h] = branch.strip_rect;
                branches.push(BranchModel {
                    name: branch.name.clone(),
                    first_segment: start,
                    segment_count: branch.segments.len() as u32,
                    v_centre: (y as f32 + 0.5 * h as f32) / strip_height,
                    v_per_unit: 1.0 / (scale * strip_height),
                    part: part_index as u32,
                });
            }
            first.push(part_first);
        }
        Self { name: plant.name.clone(), root: Vec2::from(instance.position), segments, branches }
    }

    /// A straight chain of `count` equal segments pointing along `angle` from `root`, with the
    /// stiffness stepping geometrically from `root_stiffness` to `tip_stiffness`, damping at ratio
    /// `zeta` of critical, fully grown from t = 0. The building block of the extreme cases, tests
    /// and benchmarks.
    pub fn chain(name: &str, root: Vec2, angle: f32, spec: &ChainSpec) -> Self {
        let count = spec.count.max(1);
        let segment_length = spec.length / count as f32;
        let mut segments = Vec::with_capacity(count);
        for i in 0..count {
            let t = if count > 1 { i as f32 / (count - 1) as f32 } else { 0.0 };
            let stiffness = spec.root_stiffness * (spec.tip_stiffness / spec.root_stiffness).powf(t);
            let mass = spec.mass / count as f32;
            // Damping against the inertia the joint moves: the rest of the chain about this joint.
            let beyond = (count - i) as f32;
            let inertia = mass * segment_length * segment_length * beyond * beyond * beyond / 3.0;
            segments.push(SegmentModel {
                parent: if i == 0 { NO_PARENT } else { i as u32 - 1 },
                attach: 1.0,
                anchor: Vec2::ZERO,
                rest_angle: if i == 0 { angle } else { spec.curl },
                length: segment_length,
                mass,
                stiffness,
                damping: 2.0 * spec.zeta * (stiffness * inertia).sqrt(),
                growth_start: f64::NEG_INFINITY,
                growth_tau: 1.0,
                thickness: [spec.thickness, spec.thickness],
                u: [i as f32 / count as f32, (i + 1) as f32 / count as f32],
            });
        }
        let branches = vec![BranchModel {
            name: name.to_string(),
            first_segment: 0,
            segment_count: count as u32,
            v_centre: 0.5,
            v_per_unit: 0.5 / spec.thickness.max(f32::MIN_POSITIVE),
            part: 0,
        }];
        Self { name: name.to_string(), root, segments, branches }
    }

    /// Largest sqrt(k / I) h over the segments at full length: an explicit or symplectic step
    /// diverges once it reaches 2.
    pub fn max_explicit_stability(&self, h: f32) -> f32 {
        let lengths: Vec<f64> = self.segments.iter().map(|s| f64::from(s.length)).collect();
        let inertia = rest_inertia(self, &self.rest_directions(), &lengths);
        self.segments
            .iter()
            .zip(&inertia)
            .filter(|(s, _)| s.length > 0.0)
            .map(|(s, &i)| (s.stiffness / i).sqrt() * h)
            .fold(0.0, f32::max)
    }

    /// Direction of every segment in the rest pose.
    pub fn rest_directions(&self) -> Vec<Vec2> {
        let mut absolute = vec![0.0f32; self.segments.len()];
        for (i, segment) in self.segments.iter().enumerate() {
            let parent = if segment.parent == NO_PARENT { 0.0 } else { absolute[segment.parent as usize] };
            absolute[i] = parent + segment.rest_angle;
        }
        absolute.into_iter().map(Vec2::from_angle).collect()
    }

    /// Number of segments from the root to each segment (1 for a root segment).
    pub fn depths(&self) -> Vec<u32> {
        let mut depths = vec![0u32; self.segments.len()];
        for (i, segment) in self.segments.iter().enumerate() {
            depths[i] = if segment.parent == NO_PARENT { 1 } else { depths[segment.parent as usize] + 1 };
        }
        depths
    }

    /// The time by which every segment is fully grown.
    pub fn growth_complete_at(&self) -> f64 {
        self.segments
            .iter()
            .map(|s| growth::completion_time(s.growth_start, s.growth_tau))
            .fold(f64::NEG_INFINITY, f64::max)
    }
}

/// Parameters of [`PlantModel::chain`].
#[derive(Debug, Clone, PartialEq)]
pub struct ChainSpec {
    pub count: usize,
    /// Total length and total mass.
    pub length: f32,
    pub mass: f32,
    pub root_stiffness: f32,
    pub tip_stiffness: f32,
    /// Damping ratio of each joint.
    pub zeta: f32,
    /// Rest angle of every joint after the first, radians (0 = straight).
    pub curl: f32,
    pub thickness: f32,
}

impl Default for ChainSpec {
    fn default() -> Self {
        Self {
            count: 10,
            length: 1.0,
            mass: 0.1,
            root_stiffness: 10.0,
            tip_stiffness: 0.01,
            zeta: 0.1,
            curl: 0.0,
            thickness: 0.02,
        }
    }
}

impl ChainSpec {
    /// A chain the size of a traced plant: 300 texels tall, 20 segments, mass counted in texels
    /// of painted area (4000), stiff enough to stand under 98.1 texels/s^2.
    pub fn texel_sized() -> Self {
        Self {
            count: 20,
            length: 300.0,
            mass: 4000.0,
            root_stiffness: 3e8,
            tip_stiffness: 3e6,
            zeta: 0.3,
            curl: 0.02,
            thickness: 10.0,
        }
    }
}

/// Inertia about each joint of the segment and everything beyond it, in the rest pose with the
/// given lengths: the same tip-to-root shift of moments as the loads, with each rod's own
/// m l^2 / 3.
pub fn rest_inertia(model: &PlantModel, rest_directions: &[Vec2], lengths: &[f64]) -> Vec<f32> {
    let n = model.segments.len();
    let mut base = vec![Vec2::ZERO; n];
    for (i, segment) in model.segments.iter().enumerate() {
        base[i] = if segment.parent == NO_PARENT {
            segment.anchor
        } else {
            let p = segment.parent as usize;
            base[p] + rest_directions[p] * (segment.attach * lengths[p] as f32)
        };
    }
    let mut mass: Vec<f32> = model.segments.iter().map(|s| s.mass).collect();
    let mut first: Vec<Vec2> = model
        .segments
        .iter()
        .enumerate()
        .map(|(i, s)| rest_directions[i] * (0.5 * s.mass * lengths[i] as f32))
        .collect();
    let mut second: Vec<f32> =
        model.segments.iter().enumerate().map(|(i, s)| s.rod_inertia(lengths[i] as f32)).collect();
    for i in (0..n).rev() {
        let parent = model.segments[i].parent;
        if parent == NO_PARENT {
            continue;
        }
        let p = parent as usize;
        let offset = base[i] - base[p];
        second[p] += second[i] + 2.0 * offset.dot(first[i]) + offset.length_squared() * mass[i];
        let moved = first[i] + offset * mass[i];
        first[p] += moved;
        mass[p] += mass[i];
    }
    second
}
