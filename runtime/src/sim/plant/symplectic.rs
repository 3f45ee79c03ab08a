//! The explicit (symplectic Euler) step of the same model, kept to measure what the implicit step
//! buys, behind a check of its stability limit.

use super::model::NO_PARENT;
use super::step::{Integrator, Plant};
use crate::sim::Environment;
use crate::sim::terrain::Terrain;

/// Symplectic Euler on the same model, kept to measure what the implicit step buys. Every term is
/// explicit, so for each joint, seen as x'' = -w^2 x - g x' with w^2 = (k + K) / I and
/// g = (c + C) / I, it is stable only while h^2 w^2 + 2 h g < 4 (K and C bound the load's
/// stiffness and the drag: subtree mass times the largest acceleration times the subtree's reach,
/// and drag times mass times reach squared). It refuses a plant beyond that, and a plant still
/// growing (I -> 0 makes the limit unbounded). Without load this is the familiar sqrt(k / I) h < 2.
#[derive(Debug)]
pub struct SymplecticStepper {
    h: f32,
}

/// Why [`SymplecticStepper::new`] refused.
#[derive(Debug, Clone, PartialEq)]
pub enum ExplicitRefusal {
    /// h^2 w^2 + 2 h g of the worst segment (stable below 4), and its index.
    BeyondStabilityLimit {
        margin: f32,
        segment: usize,
    },
    StillGrowing {
        segment: usize,
    },
}

impl std::fmt::Display for ExplicitRefusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::BeyondStabilityLimit { margin, segment } => write!(
                f,
                "segment {segment} has h^2 w^2 + 2 h g = {margin:.3}; an explicit step diverges from 4, use the implicit one"
            ),
            Self::StillGrowing { segment } => {
                write!(f, "segment {segment} is still growing; its inertia has no lower bound")
            }
        }
    }
}

impl std::error::Error for ExplicitRefusal {}

impl SymplecticStepper {
    /// The bound on h^2 w^2 + 2 h g.
    pub const LIMIT: f32 = 4.0;

    pub fn new(plant: &Plant, h: f32, environment: &Environment) -> Result<Self, ExplicitRefusal> {
        let model = &*plant.model;
        let n = model.segments.len();
        let (mut mass, mut reach) = (vec![0f32; n], vec![0f32; n]);
        for i in (0..n).rev() {
            mass[i] += model.segments[i].mass;
            reach[i] += model.segments[i].length;
            let parent = model.segments[i].parent;
            if parent != NO_PARENT {
                mass[parent as usize] += mass[i];
                reach[parent as usize] += reach[i];
            }
        }
        let (wind, drag) =
            environment.wind.as_ref().map_or((0.0, 0.0), |w| (w.velocity.length() * (1.0 + w.gust), w.drag));
        let acceleration = environment.gravity.length() + drag * wind;
        for (i, segment) in model.segments.iter().enumerate() {
            if plant.state().length[i] != f64::from(segment.length) {
                return Err(ExplicitRefusal::StillGrowing { segment: i });
            }
            if segment.length == 0.0 {
                continue;
            }
            let inertia = plant.inertia(i);
            let stiffness = segment.stiffness + mass[i] * acceleration * reach[i];
            let damping = segment.damping + drag * mass[i] * reach[i] * reach[i];
            let margin = h * h * stiffness / inertia + 2.0 * h * damping / inertia;
            if margin.is_nan() || margin >= Self::LIMIT {
                return Err(ExplicitRefusal::BeyondStabilityLimit { margin, segment: i });
            }
        }
        Ok(Self { h })
    }

    pub fn step(&self, plant: &mut Plant, time: f64, environment: &Environment, terrain: Option<&Terrain>) {
        plant.step_with(Integrator::Symplectic, self.h, time, environment, terrain);
    }

    /// The same step without the check, to show what the check prevents.
    #[cfg(test)]
    pub(crate) fn step_unchecked(plant: &mut Plant, h: f32, time: f64, environment: &Environment) {
        plant.step_with(Integrator::Symplectic, h, time, environment, None);
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use glam::Vec2;

    use super::*;
    use crate::sim::WindField;
    use crate::sim::plant::model::{ChainSpec, PlantModel};
    use crate::sim::plant::testing::run;

    const H: f32 = 1.0 / 60.0;

    /// 10 segments with root:tip stiffness 1000:1, leaning over.
    fn chain(root_stiffness: f32) -> Arc<PlantModel> {
        let base = ChainSpec { count: 10, length: 1.0, mass: 0.1, zeta: 0.1, ..ChainSpec::default() };
        let spec = ChainSpec { root_stiffness, tip_stiffness: root_stiffness * 1e-3, ..base };
        Arc::new(PlantModel::chain("c", Vec2::ZERO, -1.5, &spec))
    }

    /// The root stiffness at which the stiffest joint of [`chain`] has sqrt(k / I) h = `omega_h`.
    fn stiffness_for(omega_h: f32) -> f32 {
        (omega_h / chain(1.0).max_explicit_stability(H)).powi(2)
    }

    fn windy() -> Environment {
        Environment {
            gravity: Vec2::new(0.0, 9.81),
            wind: Some(WindField { velocity: Vec2::new(2.0, 0.0), gust: 0.8, gust_period: 1.7, drag: 0.5 }),
        }
    }

    #[test]
    fn implicit_step_stays_bounded_where_symplectic_diverges() {
        // The stiffest joint just past omega h = 2.
        let (h, environment) = (H, windy());
        let model = chain(stiffness_for(2.04));
        assert!((model.max_explicit_stability(h) - 2.04).abs() < 1e-3);
        let mut symplectic = Plant::new(model.clone(), 0.0);
        assert!(matches!(
            SymplecticStepper::new(&symplectic, h, &environment),
            Err(ExplicitRefusal::BeyondStabilityLimit { .. })
        ));
        let mut blew_up = false;
        for n in 0..600 {
            SymplecticStepper::step_unchecked(&mut symplectic, h, f64::from(n) * f64::from(h), &environment);
            if !symplectic.is_finite() || symplectic.state().omega.iter().any(|w| w.abs() > 1e6) {
                blew_up = true;
                break;
            }
        }
        assert!(blew_up, "symplectic Euler should diverge at omega h = 2.04");
        let mut implicit = Plant::new(model, 0.0);
        run(&mut implicit, &environment, h, 10.0, |plant| {
            assert!(plant.is_finite());
            assert!(plant.state().omega.iter().all(|w| w.abs() * h < std::f32::consts::PI));
        });
    }

    #[test]
    fn implicit_step_stays_bounded_at_any_stiffness_and_symplectic_below_its_limit() {
        let (h, environment) = (H, windy());
        for omega_h in [1.9f32, 10.0, 100.0, 1000.0] {
            let mut implicit = Plant::new(chain(stiffness_for(omega_h)), 0.0);
            run(&mut implicit, &environment, h, 10.0, |plant| {
                assert!(
                    plant.is_finite() && plant.state().omega.iter().all(|w| w.abs() * h < 1.0),
                    "omega h {omega_h}"
                );
            });
        }
        // Whatever the explicit stepper accepts stays bounded; it must accept something.
        let mut accepted = 0;
        for root_stiffness in [1e-4f32, 1e-3, 1e-2, 0.1, 1.0, 10.0] {
            let mut symplectic = Plant::new(chain(root_stiffness), 0.0);
            let Ok(stepper) = SymplecticStepper::new(&symplectic, h, &environment) else { continue };
            accepted += 1;
            for n in 0..600 {
                stepper.step(&mut symplectic, f64::from(n) * f64::from(h), &environment, None);
                assert!(
                    symplectic.is_finite() && symplectic.state().omega.iter().all(|w| w.abs() * h < 1.0),
                    "k {root_stiffness}"
                );
            }
        }
        assert!(accepted > 0);
    }

    #[test]
    fn symplectic_stepper_accepts_a_plant_within_its_limit() {
        let spec = ChainSpec { root_stiffness: 0.05, tip_stiffness: 5e-5, ..ChainSpec::default() };
        let model = Arc::new(PlantModel::chain("c", Vec2::ZERO, -1.5, &spec));
        let plant = Plant::new(model.clone(), 0.0);
        assert!(model.max_explicit_stability(1.0 / 60.0) < 2.0);
        assert!(SymplecticStepper::new(&plant, 1.0 / 60.0, &Environment::still(Vec2::ZERO)).is_ok());
    }
}
