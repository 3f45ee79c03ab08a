//! What moves in a plant, one entry per segment, and the per-segment record the joint passes share.

use glam::Vec2;

use super::model::{LOCK_FRACTION, NO_PARENT, PlantModel, SegmentModel};

/// The moving state of a plant, one entry per segment.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantState {
    /// Relative angle theta, unwrapped (never reduced modulo 2 pi, so the spring never sees a jump).
    pub angle: Vec<f32>,
    /// theta', rad/s.
    pub omega: Vec<f32>,
    /// Current length (f64 so that growth is exact to far below f32 resolution).
    pub length: Vec<f64>,
    /// Base of each segment relative to the root, and its direction.
    pub base: Vec<Vec2>,
    pub direction: Vec<Vec2>,
    /// Absolute angle and absolute angular velocity.
    pub absolute: Vec<f32>,
    pub spin: Vec<f32>,
    /// Velocity of each base.
    pub base_velocity: Vec<Vec2>,
}

/// Everything the joint passes read and write of one segment besides its [`PlantState`], in one
/// record: its constants, its current length, its rest-pose inertia, its load, and what one pass
/// leaves for the next. A segment's passes then touch two or three cache lines of it rather than one
/// line in each of a score of arrays (a plant of 50 segments is too short a stream for the
/// prefetcher to follow many of).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Joint {
    pub(super) rest_angle: f32,
    pub(super) stiffness: f32,
    pub(super) damping: f32,
    pub(super) mass: f32,
    pub(super) attach: f32,
    /// At or below this length a segment is locked ([`LOCK_FRACTION`] of its full length).
    pub(super) lock_length: f32,
    /// The current length rounded to f32, as every pass uses it (kept with `PlantState::length`).
    pub(super) length: f32,
    /// Rest-pose inertia at the current lengths.
    pub(super) inertia: f32,
    /// The load gathered from the pose at the start of the step (see `Loads::gather`).
    pub(super) torque: f32,
    pub(super) along: f32,
    pub(super) second_moment: f32,
    /// The bound on the terrain depth at the segment's end from the last pose pass.
    pub(super) end_depth: f32,
    /// The segment's absolute turn in this step, for the turn limit of its children.
    pub(super) turned: f32,
    /// Copies of the pose the last pose pass left in [`PlantState`], where the loads of the next
    /// step read them: walked tip to root, one record streams where four arrays stalled.
    pub(super) base: Vec2,
    pub(super) direction: Vec2,
    pub(super) base_velocity: Vec2,
    pub(super) spin: f32,
}

impl Joint {
    /// One record per segment of `model`, at the lengths `lengths`, with no inertia and no load yet.
    pub(super) fn of(model: &PlantModel, lengths: &[f64]) -> Vec<Self> {
        let joint = |(s, &length): (&SegmentModel, &f64)| Self {
            rest_angle: s.rest_angle,
            stiffness: s.stiffness,
            damping: s.damping,
            mass: s.mass,
            attach: s.attach,
            lock_length: LOCK_FRACTION * s.length,
            length: length as f32,
            inertia: 0.0,
            torque: 0.0,
            along: 0.0,
            second_moment: 0.0,
            end_depth: f32::INFINITY,
            turned: 0.0,
            base: Vec2::ZERO,
            direction: Vec2::X,
            base_velocity: Vec2::ZERO,
            spin: 0.0,
        };
        model.segments.iter().zip(lengths).map(joint).collect()
    }
}

/// The growth curve of each segment, read only while the plant grows.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Growth {
    pub(super) full_length: Vec<f64>,
    pub(super) start: Vec<f64>,
    pub(super) tau: Vec<f64>,
}

impl Growth {
    pub(super) fn of(model: &PlantModel) -> Self {
        let each = |f: fn(&SegmentModel) -> f64| model.segments.iter().map(f).collect();
        Self {
            full_length: each(|s| f64::from(s.length)),
            start: each(|s| s.growth_start),
            tau: each(|s| s.growth_tau),
        }
    }
}

/// How far any joint of the plant can be from its root: the largest anchor offset plus every
/// segment's full length and attachment offset along the way (lengths never exceed their full
/// length, growth never overshoots).
pub(super) fn reach_of(model: &PlantModel) -> f32 {
    let mut reach_at_base = vec![0f32; model.segments.len()];
    let mut reach = 0f32;
    for (i, segment) in model.segments.iter().enumerate() {
        reach_at_base[i] = match segment.parent {
            NO_PARENT => segment.anchor.length(),
            p => reach_at_base[p as usize] + segment.attach.abs() * model.segments[p as usize].length,
        };
        reach = reach.max(reach_at_base[i] + segment.length);
    }
    reach
}
