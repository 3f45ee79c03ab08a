//! What the plant's tests share: a stepping loop, a branched plant and a gusty environment.

use glam::Vec2;

use super::model::{BranchModel, ChainSpec, NO_PARENT, PlantModel};
use super::step::Plant;
use crate::sim::{Environment, WindField};

pub(super) fn run(plant: &mut Plant, environment: &Environment, h: f32, seconds: f32, mut each: impl FnMut(&Plant)) {
    let steps = (seconds / h).round() as usize;
    for n in 0..steps {
        plant.step(h, n as f64 * f64::from(h), environment, None);
        each(plant);
    }
}

/// A trunk of 8 with a twig of 4 on its tip (hanging from the segment just before it, so one
/// chain with the trunk), a twig of 4 from the middle of segment 3, a twig of 2 from the second
/// segment of that one, and a second root on its own anchor.
pub(super) fn branched_model() -> PlantModel {
    let mut model = PlantModel::chain(
        "trunk",
        Vec2::new(3.0, 2.0),
        -1.4,
        &ChainSpec { count: 8, curl: 0.05, ..ChainSpec::default() },
    );
    let twig = |count| {
        PlantModel::chain(
            "twig",
            Vec2::ZERO,
            0.6,
            &ChainSpec { count, length: 0.4, mass: 0.03, curl: -0.1, ..ChainSpec::default() },
        )
    };
    for (parent, attach, count) in [(7u32, 1.0f32, 4usize), (3, 0.5, 4), (13, 0.3, 2), (NO_PARENT, 0.0, 3)] {
        let first = model.segments.len() as u32;
        for (k, segment) in twig(count).segments.into_iter().enumerate() {
            let mut segment = segment;
            if k == 0 {
                (segment.parent, segment.attach) = (parent, attach);
                if parent == NO_PARENT {
                    (segment.anchor, segment.rest_angle) = (Vec2::new(0.3, 0.0), -1.7);
                }
            } else {
                segment.parent = first + k as u32 - 1;
            }
            model.segments.push(segment);
        }
        model.branches.push(BranchModel {
            first_segment: first,
            segment_count: count as u32,
            ..model.branches[0].clone()
        });
    }
    model
}

pub(super) fn gusty() -> Environment {
    Environment {
        gravity: Vec2::new(0.0, 9.81),
        wind: Some(WindField { velocity: Vec2::new(3.0, -1.0), gust: 0.8, gust_period: 1.3, drag: 1.5 }),
    }
}
