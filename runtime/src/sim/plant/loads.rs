//! The loads on each joint, gathered tip to root chain by chain, and the rest-pose inertia each
//! joint moves, gathered the same way.

use glam::Vec2;

use super::model::PlantModel;
use super::state::Joint;
use super::topology::Topology;
use crate::sim::Environment;

/// The load on a segment and everything beyond it, about the segment's base.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(super) struct LoadSum {
    force: Vec2,
    /// Torque of the load, sum r x F.
    torque: f32,
    /// sum r . F: how fast the load torque changes as the subtree turns (positive pulls back).
    along: f32,
    mass: f32,
    /// sum m r and sum m |r|^2, for the drag's rotational damping (and, in the rest pose with each
    /// rod's own m l^2 / 3, the inertia).
    first_moment: Vec2,
    second_moment: f32,
}

impl LoadSum {
    /// Adds `other`, taken about a point `offset` from this sum's point, moving its moments here.
    /// Offsets are between neighbouring joints, so that no large coordinate enters a difference.
    #[inline]
    fn add_shifted(&mut self, other: &LoadSum, offset: Vec2) {
        self.force += other.force;
        self.torque += other.torque + offset.perp_dot(other.force);
        self.along += other.along + offset.dot(other.force);
        self.second_moment +=
            other.second_moment + 2.0 * offset.dot(other.first_moment) + offset.length_squared() * other.mass;
        self.first_moment += other.first_moment + offset * other.mass;
        self.mass += other.mass;
    }
}

/// Scratch of the gathering: the total of each chain for the chain it hangs from. What the implicit
/// step needs of each joint's load goes into its [`Joint`] record.
#[derive(Debug, Clone, Default, PartialEq)]
pub(super) struct Loads {
    pub(super) chain_totals: Vec<LoadSum>,
}

/// The rest pose at the current lengths, for the inertia each joint moves in it (into its
/// [`Joint`] record): recomputed only while the plant grows.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct RestPose {
    pub(super) directions: Vec<Vec2>,
    /// Scratch: the rest-pose bases for the inertia.
    pub(super) bases: Vec<Vec2>,
}

impl RestPose {
    /// The rest directions of `model`.
    pub(super) fn new(model: &PlantModel) -> Self {
        Self { directions: model.rest_directions(), bases: vec![Vec2::ZERO; model.segments.len()] }
    }

    /// [`rest_inertia`](super::rest_inertia) at the joints' lengths, chain by chain into their
    /// records, with `totals` (one per chain) as scratch.
    pub(super) fn refresh(
        &mut self,
        model: &PlantModel,
        topology: &Topology,
        joints: &mut [Joint],
        totals: &mut [LoadSum],
    ) {
        for chain in &topology.chains {
            let start = chain.segments.start;
            let (mut base, mut direction, mut length) = match chain.parent {
                Some(p) => (self.bases[p], self.directions[p], joints[p].length),
                None => (model.segments[start].anchor, Vec2::ZERO, 0.0),
            };
            for i in chain.segments.clone() {
                base += direction * (joints[i].attach * length);
                self.bases[i] = base;
                (direction, length) = (self.directions[i], joints[i].length);
            }
        }
        for (k, chain) in topology.chains.iter().enumerate().rev() {
            let forks = &topology.forks[chain.forks.clone()];
            let mut pending = forks.len();
            let mut carry = LoadSum::default();
            let mut carry_base = self.bases[chain.segments.end - 1];
            for i in chain.segments.clone().rev() {
                let (mass, length, base) = (joints[i].mass, joints[i].length, self.bases[i]);
                let mut total = LoadSum {
                    mass,
                    first_moment: self.directions[i] * (0.5 * mass * length),
                    second_moment: mass * length * length / 3.0,
                    ..LoadSum::default()
                };
                total.add_shifted(&carry, carry_base - base);
                while let Some(fork) = pending.checked_sub(1).map(|f| forks[f]).filter(|f| f.segment == i) {
                    let fork_base = self.bases[topology.chains[fork.chain].segments.start];
                    total.add_shifted(&totals[fork.chain], fork_base - base);
                    pending -= 1;
                }
                joints[i].inertia = total.second_moment;
                (carry, carry_base) = (total, base);
            }
            totals[k] = carry;
        }
    }
}

impl Loads {
    /// Room for `chains` chains.
    pub(super) fn new(chains: usize) -> Self {
        Self { chain_totals: vec![LoadSum::default(); chains] }
    }

    /// Tip to root, chain by chain: the load on each segment and everything beyond it, about the
    /// segment's base. Each segment adds its own load to what the next one carries back, moved
    /// from that one's base to its own; a chain's total joins its parent's where it forks off.
    pub(super) fn gather(
        &mut self,
        model: &PlantModel,
        topology: &Topology,
        joints: &mut [Joint],
        time: f64,
        environment: &Environment,
    ) {
        let loads = self;
        let (wind, drag) = match &environment.wind {
            Some(wind) => (wind.velocity_at(time, model.root), wind.drag),
            None => (Vec2::ZERO, 0.0),
        };
        let gravity = environment.gravity;
        for (k, chain) in topology.chains.iter().enumerate().rev() {
            let range = chain.segments.clone();
            let m = range.len();
            let forks = &topology.forks[chain.forks.clone()];
            let mut pending = forks.len();
            let mut carry = LoadSum::default();
            let mut carry_base = joints[range.end - 1].base;
            for j in (0..m).rev() {
                let Joint { mass, length, base, direction, base_velocity, spin, .. } = joints[range.start + j];
                let half = direction * (0.5 * length);
                let centre_velocity = base_velocity + half.perp() * spin;
                let force = mass * (gravity + drag * (wind - centre_velocity));
                let mut total = LoadSum {
                    force,
                    torque: half.perp_dot(force),
                    along: half.dot(force),
                    mass,
                    first_moment: half * mass,
                    second_moment: mass * half.length_squared(),
                };
                total.add_shifted(&carry, carry_base - base);
                while let Some(fork) = pending.checked_sub(1).map(|f| forks[f]).filter(|f| f.segment == range.start + j)
                {
                    let fork_base = joints[topology.chains[fork.chain].segments.start].base;
                    total.add_shifted(&loads.chain_totals[fork.chain], fork_base - base);
                    pending -= 1;
                }
                let joint = &mut joints[range.start + j];
                (joint.torque, joint.along, joint.second_moment) = (total.torque, total.along, total.second_moment);
                (carry, carry_base) = (total, base);
            }
            loads.chain_totals[k] = carry;
        }
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use super::*;
    use crate::sim::plant::model::{NO_PARENT, rest_inertia};
    use crate::sim::plant::step::Plant;
    use crate::sim::plant::testing::{branched_model, gusty};

    /// Every joint's load as the direct sum over the segments beyond it, each one's load at its
    /// centre: torque and `r . F` of the forces, and the second moment of the masses, about the
    /// joint.
    fn loads_reference(plant: &Plant, time: f64, environment: &Environment) -> Vec<[f64; 3]> {
        let (model, state) = (&*plant.model, plant.state());
        let wind = environment.wind.as_ref().map_or(Vec2::ZERO, |w| w.velocity_at(time, model.root));
        let drag = environment.wind.as_ref().map_or(0.0, |w| w.drag);
        let beyond = |i: usize, mut j: usize| loop {
            if j == i {
                return true;
            }
            match model.segments[j].parent {
                NO_PARENT => return false,
                p => j = p as usize,
            }
        };
        (0..model.segments.len())
            .map(|i| {
                let mut sums = [0f64; 3];
                for (j, segment) in model.segments.iter().enumerate().filter(|&(j, _)| beyond(i, j)) {
                    let half = state.direction[j] * (0.5 * state.length[j] as f32);
                    let velocity = state.base_velocity[j] + half.perp() * state.spin[j];
                    let force = (segment.mass * (environment.gravity + drag * (wind - velocity))).as_dvec2();
                    let r = (state.base[j] + half - state.base[i]).as_dvec2();
                    sums[0] += r.perp_dot(force);
                    sums[1] += r.dot(force);
                    sums[2] += f64::from(segment.mass) * r.length_squared();
                }
                sums
            })
            .collect()
    }

    #[test]
    fn loads_gathered_chain_by_chain_match_the_direct_sums_over_each_subtree() {
        let mut plant = Plant::new(Arc::new(branched_model()), 0.0);
        let environment = gusty();
        for n in 0..90 {
            plant.step(1.0 / 60.0, f64::from(n) / 60.0, &environment, None);
        }
        let time = 1.5;
        plant.gather_loads(time, &environment);
        let expected = loads_reference(&plant, time, &environment);
        let scale = expected.iter().map(|e| e[0].abs().max(e[1].abs())).fold(0.0, f64::max);
        for (i, e) in expected.iter().enumerate() {
            let joint = &plant.joints[i];
            let got = [joint.torque, joint.along, joint.second_moment].map(f64::from);
            assert!((got[0] - e[0]).abs() <= 1e-5 * scale, "torque {i}: {} vs {}", got[0], e[0]);
            assert!((got[1] - e[1]).abs() <= 1e-5 * scale, "along {i}: {} vs {}", got[1], e[1]);
            assert!((got[2] - e[2]).abs() <= 1e-5 * e[2].max(1e-9), "second moment {i}: {} vs {}", got[2], e[2]);
        }
    }

    #[test]
    fn inertia_refreshed_chain_by_chain_matches_the_rest_pose_reference_while_growing() {
        let mut model = branched_model();
        for (i, segment) in model.segments.iter_mut().enumerate() {
            (segment.growth_start, segment.growth_tau) = (0.05 * i as f64, 0.3);
        }
        let model = Arc::new(model);
        let mut plant = Plant::new(model.clone(), 0.0);
        for n in 0..120 {
            plant.step(1.0 / 60.0, f64::from(n) / 60.0, &gusty(), None);
            let reference = rest_inertia(&model, &model.rest_directions(), &plant.state().length);
            for (i, &expected) in reference.iter().enumerate() {
                let got = plant.inertia(i);
                assert!(
                    (got - expected).abs() <= 1e-5 * expected.max(1e-12),
                    "step {n} joint {i}: {got} vs {expected}"
                );
            }
        }
    }
}
