//! What moves in a plant, one entry per segment, and the constants the passes stream through.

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

/// Per-segment constants of the dynamics, copied out of the model's records once so that each pass
/// streams through only the arrays it needs (structure of arrays).
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Constants {
    pub(super) parent: Vec<u32>,
    pub(super) rest_angle: Vec<f32>,
    pub(super) stiffness: Vec<f32>,
    pub(super) damping: Vec<f32>,
    pub(super) mass: Vec<f32>,
    pub(super) attach: Vec<f32>,
    /// At or below this length a segment is locked ([`LOCK_FRACTION`] of its full length).
    pub(super) lock_length: Vec<f32>,
    pub(super) full_length: Vec<f64>,
    pub(super) growth_start: Vec<f64>,
    pub(super) growth_tau: Vec<f64>,
}

impl Constants {
    pub(super) fn of(model: &PlantModel) -> Self {
        let each = |f: fn(&SegmentModel) -> f32| model.segments.iter().map(f).collect();
        let each64 = |f: fn(&SegmentModel) -> f64| model.segments.iter().map(f).collect();
        Self {
            parent: model.segments.iter().map(|s| s.parent).collect(),
            rest_angle: each(|s| s.rest_angle),
            stiffness: each(|s| s.stiffness),
            damping: each(|s| s.damping),
            mass: each(|s| s.mass),
            attach: each(|s| s.attach),
            lock_length: each(|s| LOCK_FRACTION * s.length),
            full_length: each64(|s| f64::from(s.length)),
            growth_start: each64(|s| s.growth_start),
            growth_tau: each64(|s| s.growth_tau),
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
