//! The pose pass: root to tip, chain by chain, each segment's joint update (during a step), then its
//! absolute angle, direction, base and base velocity from its parent's, with the terrain push-out
//! of its end.

use glam::Vec2;

use super::contact::{Ground, Turned, push_out};
use super::direction::direction_of;
use super::model::PlantModel;
use super::state::{Joint, PlantState};
use super::topology::Topology;

/// What a segment hangs from while the pose pass walks a chain: the parent segment's new pose, or
/// for a chain standing on its anchor, the anchor (no direction, no length, at rest).
#[derive(Debug, Clone, Copy)]
struct Frame {
    absolute: f32,
    spin: f32,
    base: Vec2,
    base_velocity: Vec2,
    direction: Vec2,
    length: f32,
    /// An upper bound on the terrain depth at the frame's end (infinite when unknown).
    end_depth: f32,
    /// The absolute turn of this step, for the turn limit.
    turned: f32,
}

/// Root to tip, chain by chain: each segment's absolute angle, direction, base and base
/// velocity from its parent's, then the terrain push-out of its end. A joint is sampled only
/// when the depth bound carried from the last sampled joint (its depth plus the field's slope
/// bound times the path length since) does not rule the terrain out.
///
/// Before each segment's pose, `advance` may move its joint (its record, its parent's absolute turn
/// of this step, its angle and rate): the step's joint update runs in this same pass, root to tip,
/// each joint's update needing only its own record and its parent's turn.
///
/// Each joint's `end_depth` holds its bound for its children and the next pass. Returns how many
/// joints were sampled.
#[inline]
pub(super) fn pose(
    model: &PlantModel,
    topology: &Topology,
    joints: &mut [Joint],
    state: &mut PlantState,
    ground: Option<Ground<'_>>,
    mut advance: impl FnMut(&mut Joint, f32, &mut f32, &mut f32),
) -> u32 {
    let slope = ground.map_or(0.0, |g| g.slope);
    let mut samples = 0u32;
    for chain in &topology.chains {
        let range = chain.segments.clone();
        let mut parent = match chain.parent {
            Some(p) => Frame {
                absolute: state.absolute[p],
                spin: state.spin[p],
                base: state.base[p],
                base_velocity: state.base_velocity[p],
                direction: state.direction[p],
                length: joints[p].length,
                end_depth: joints[p].end_depth,
                turned: joints[p].turned,
            },
            None => Frame {
                absolute: 0.0,
                spin: 0.0,
                base: model.segments[range.start].anchor,
                base_velocity: Vec2::ZERO,
                direction: Vec2::ZERO,
                length: 0.0,
                end_depth: f32::INFINITY,
                turned: 0.0,
            },
        };
        let angle = &mut state.angle[range.clone()];
        let m = angle.len();
        let omega = &mut state.omega[range.clone()][..m];
        let chain_joints = &mut joints[range.clone()][..m];
        let absolute = &mut state.absolute[range.clone()][..m];
        let direction = &mut state.direction[range.clone()][..m];
        let base = &mut state.base[range.clone()][..m];
        let base_velocity = &mut state.base_velocity[range.clone()][..m];
        let spin = &mut state.spin[range][..m];
        for j in 0..m {
            let joint = &mut chain_joints[j];
            advance(joint, parent.turned, &mut angle[j], &mut omega[j]);
            let attach = joint.attach;
            let along_parent = parent.direction * (attach * parent.length);
            let segment_length = joint.length;
            let mut frame = Frame {
                absolute: parent.absolute + angle[j],
                spin: 0.0,
                base: parent.base + along_parent,
                base_velocity: parent.base_velocity + along_parent.perp() * parent.spin,
                direction: Vec2::ZERO,
                length: segment_length,
                // From the parent's end back along it to this base, then out along this segment.
                end_depth: parent.end_depth + slope * ((1.0 - attach).abs() * parent.length + segment_length),
                turned: joint.turned,
            };
            frame.direction = direction_of(frame.absolute);
            if let Some(ground) = &ground
                && segment_length > 0.0
                // NaN never rules the terrain out.
                && (frame.end_depth >= -ground.margin || frame.end_depth.is_nan())
            {
                let turned = Turned {
                    angle: angle[j],
                    absolute: frame.absolute,
                    direction: frame.direction,
                    omega: omega[j],
                    depth: 0.0,
                };
                let turned = push_out(ground.terrain, model.root + frame.base, segment_length, turned);
                (angle[j], omega[j]) = (turned.angle, turned.omega);
                (frame.absolute, frame.direction, frame.end_depth) = (turned.absolute, turned.direction, turned.depth);
                samples += 1;
            }
            frame.spin = parent.spin + omega[j];
            (absolute[j], direction[j], base[j], base_velocity[j], spin[j], joint.end_depth) =
                (frame.absolute, frame.direction, frame.base, frame.base_velocity, frame.spin, frame.end_depth);
            (joint.base, joint.direction, joint.base_velocity, joint.spin) =
                (frame.base, frame.direction, frame.base_velocity, frame.spin);
            parent = frame;
        }
    }
    samples
}
