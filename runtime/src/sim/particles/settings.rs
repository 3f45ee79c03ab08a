//! What a particle system is built from and fed with: its settings, its emitters and the
//! per-frame input, and the validation that refuses what the step could not handle (construction
//! validates; a step cannot fail).

use glam::Vec2;
use thiserror::Error;

/// Largest accepted `kappa = k h^2 / m` of the repulsion force. A dense hexagonal pile is stable
/// below 2/3 (lattice analysis; measured: 0.3 settles, 0.5 jitters, 0.7 explodes); sprig keeps
/// half of that as its margin.
pub const MAX_REPULSION_KAPPA: f32 = 0.3;
/// Largest accepted `beta = c h / m` of the contact damping: each of up to 6 contacts removes at
/// most this fraction of the relative normal velocity per step, so the Jacobi sum stays below 1.
pub const MAX_CONTACT_DAMPING_BETA: f32 = 0.15;

/// Which binning the repulsion uses (see [`crate::sim::grid`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Binning {
    /// Counting sort by centre cell, state reordered into cell order, 3x3 gather. The default:
    /// measured faster (see docs/perf/effects.md).
    #[default]
    SortGather,
    /// The talk's insert into every overlapped cell, pairs computed in their owner cell, the
    /// per-cell accelerations summed per particle afterwards; memory order is left as it is.
    MultiCell,
}

/// How particles meet the terrain.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TerrainCollision {
    /// Sphere tracing along the step, then one projection: nothing tunnels.
    #[default]
    Swept,
    /// One projection at the end of the step (the plain method): tunnels once
    /// `v h >= wall thickness / 2 + r`. Kept to measure that.
    Projection,
    Off,
}

/// Everything fixed about a particle system.
#[derive(Debug, Clone, PartialEq)]
pub struct ParticleSettings {
    /// Fixed frame step, s.
    pub frame_dt: f32,
    /// The domain nothing leaves, world units.
    pub domain_min: Vec2,
    pub domain_max: Vec2,
    /// Grid cell size; at least the largest particle diameter.
    pub cell_size: f32,
    pub binning: Binning,
    /// Repulsion force per unit of overlap, N per world unit (`f = k (r_a + r_b - d)`); 0 disables.
    pub repulsion_stiffness: f32,
    /// Damping of the relative normal velocity of touching particles, N s per world unit (the
    /// dashpot of Green's DEM contact). Without it a pile is a frictionless gas and never settles.
    pub contact_damping: f32,
    /// Speed limit, world units per second.
    pub max_speed: f32,
    /// Rate (1/s) at which a particle's velocity relaxes to the wind's.
    pub drag: f32,
    /// Normal velocity kept after a terrain contact, 0..=1.
    pub restitution: f32,
    /// Tangential velocity lost at a terrain contact, 0..=1.
    pub friction: f32,
    pub terrain: TerrainCollision,
    /// Most particles alive at once; emitters wait while it is full.
    pub capacity: usize,
}

impl Default for ParticleSettings {
    fn default() -> Self {
        Self {
            frame_dt: 1.0 / 60.0,
            domain_min: Vec2::ZERO,
            domain_max: Vec2::splat(256.0),
            cell_size: 2.0,
            binning: Binning::SortGather,
            repulsion_stiffness: 0.0,
            contact_damping: 0.0,
            max_speed: 60.0,
            drag: 0.0,
            restitution: 0.0,
            friction: 0.0,
            terrain: TerrainCollision::Swept,
            capacity: 100_000,
        }
    }
}

/// A source of particles.
#[derive(Debug, Clone, PartialEq)]
pub struct EmitterSpec {
    /// Centre of the spawn disc, world units.
    pub position: Vec2,
    /// Radius of the spawn disc.
    pub spread: f32,
    /// Particles per second while active.
    pub rate: f32,
    /// Particles spawned at once when the emitter starts.
    pub burst: u32,
    /// Active from `start` (s) to `stop` (s, infinity for ever).
    pub start: f32,
    pub stop: f32,
    /// Mean initial velocity and the radius of the uniform disc around it.
    pub velocity: Vec2,
    pub velocity_spread: f32,
    /// Particle radius range, world units.
    pub radius: [f32; 2],
    /// Mass of each particle, kg.
    pub mass: f32,
    /// Lifetime range, s (infinity lives for ever).
    pub lifetime: [f32; 2],
    /// Coins are queryable by the prefetch (docs/techniques.md §8.2).
    pub coin: bool,
    pub seed: u64,
}

impl Default for EmitterSpec {
    fn default() -> Self {
        Self {
            position: Vec2::ZERO,
            spread: 0.0,
            rate: 0.0,
            burst: 0,
            start: 0.0,
            stop: f32::INFINITY,
            velocity: Vec2::ZERO,
            velocity_spread: 0.0,
            radius: [0.5, 0.5],
            mass: 1.0,
            lifetime: [f32::INFINITY, f32::INFINITY],
            coin: false,
            seed: 1,
        }
    }
}

/// Why a particle system cannot be built.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ParticleError {
    #[error("particles: {what} must be {rule}, is {value}")]
    BadParameter { what: &'static str, rule: &'static str, value: f32 },
    #[error("particle emitter {emitter}: {what} must be {rule}, is {value}")]
    BadEmitter { emitter: usize, what: &'static str, rule: &'static str, value: f32 },
    #[error(
        "particles: repulsion stiffness {stiffness} N/unit with mass {mass} kg at dt {dt} s gives kappa = k h^2 / m = {kappa:.3}, \
         above the stable {MAX_REPULSION_KAPPA} (a dense pile jitters from 0.5 and explodes from 0.67); lower the stiffness or raise the mass"
    )]
    RepulsionTooStiff { stiffness: f32, mass: f32, dt: f32, kappa: f32 },
    #[error(
        "particles: contact damping {damping} N s/unit with mass {mass} kg at dt {dt} s gives beta = c h / m = {beta:.3}, above the stable {MAX_CONTACT_DAMPING_BETA}"
    )]
    DampingTooStrong { damping: f32, mass: f32, dt: f32, beta: f32 },
    #[error("particles: cell size {cell_size} is smaller than the largest particle diameter {diameter}")]
    CellTooSmall { cell_size: f32, diameter: f32 },
}

/// Per-frame input.
#[derive(Debug, Clone, Copy)]
pub struct ParticleFrame {
    /// Gravity, world units per s^2.
    pub gravity: Vec2,
    /// Wind velocity the drag pulls toward, world units per s.
    pub wind: Vec2,
}

/// `kappa = k h^2 / m` of the repulsion force for the lightest particle.
pub fn repulsion_kappa(stiffness: f32, lightest_mass: f32, dt: f32) -> f32 {
    stiffness * dt * dt / lightest_mass
}

/// Checks the settings and emitters of a particle system, in a fixed order (the first problem
/// found is the one reported).
pub(super) fn validate(settings: &ParticleSettings, emitters: &[EmitterSpec]) -> Result<(), ParticleError> {
    let finite_positive = |value: f32| value.is_finite() && value > 0.0;
    let unit = |value: f32| (0.0..=1.0).contains(&value);
    check(finite_positive(settings.frame_dt), "frame_dt", "finite and > 0", settings.frame_dt)?;
    check(finite_positive(settings.cell_size), "cell_size", "finite and > 0", settings.cell_size)?;
    check(finite_positive(settings.max_speed), "max_speed", "finite and > 0", settings.max_speed)?;
    check(
        settings.repulsion_stiffness.is_finite() && settings.repulsion_stiffness >= 0.0,
        "repulsion_stiffness",
        "finite and >= 0",
        settings.repulsion_stiffness,
    )?;
    check(
        settings.contact_damping.is_finite() && settings.contact_damping >= 0.0,
        "contact_damping",
        "finite and >= 0",
        settings.contact_damping,
    )?;
    check(settings.drag.is_finite() && settings.drag >= 0.0, "drag", "finite and >= 0", settings.drag)?;
    check(unit(settings.restitution), "restitution", "in [0, 1]", settings.restitution)?;
    check(unit(settings.friction), "friction", "in [0, 1]", settings.friction)?;
    let extent = settings.domain_max - settings.domain_min;
    check(settings.domain_min.is_finite() && settings.domain_max.is_finite(), "domain", "finite", extent.x)?;
    check(extent.x > 0.0 && extent.y > 0.0, "domain size", "> 0 on both axes", extent.x.min(extent.y))?;
    let mut largest_radius: f32 = 0.0;
    let mut lightest: f32 = f32::INFINITY;
    for (emitter, spec) in emitters.iter().enumerate() {
        let bad = |what, rule, value| ParticleError::BadEmitter { emitter, what, rule, value };
        if !(spec.position.is_finite() && spec.velocity.is_finite()) {
            return Err(bad("position and velocity", "finite", spec.position.x + spec.velocity.x));
        }
        for (what, value) in [("spread", spec.spread), ("rate", spec.rate), ("velocity_spread", spec.velocity_spread)] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(bad(what, "finite and >= 0", value));
            }
        }
        if !(finite_positive(spec.radius[0]) && finite_positive(spec.radius[1]) && spec.radius[0] <= spec.radius[1]) {
            return Err(bad("radius", "a range of finite values > 0, min <= max", spec.radius[0]));
        }
        if !finite_positive(spec.mass) {
            return Err(bad("mass", "finite and > 0", spec.mass));
        }
        if !(spec.lifetime[0] > 0.0 && spec.lifetime[0] <= spec.lifetime[1]) {
            return Err(bad("lifetime", "a range of values > 0, min <= max", spec.lifetime[0]));
        }
        if !(spec.start.is_finite() && spec.start >= 0.0 && spec.stop >= spec.start) {
            return Err(bad("start and stop", "finite start >= 0 and stop >= start", spec.start));
        }
        largest_radius = largest_radius.max(spec.radius[1]);
        lightest = lightest.min(spec.mass);
    }
    if 2.0 * largest_radius > settings.cell_size {
        return Err(ParticleError::CellTooSmall { cell_size: settings.cell_size, diameter: 2.0 * largest_radius });
    }
    if settings.repulsion_stiffness > 0.0 && lightest.is_finite() {
        let kappa = repulsion_kappa(settings.repulsion_stiffness, lightest, settings.frame_dt);
        if kappa > MAX_REPULSION_KAPPA {
            return Err(ParticleError::RepulsionTooStiff {
                stiffness: settings.repulsion_stiffness,
                mass: lightest,
                dt: settings.frame_dt,
                kappa,
            });
        }
    }
    if settings.contact_damping > 0.0 && lightest.is_finite() {
        let beta = settings.contact_damping * settings.frame_dt / lightest;
        if beta > MAX_CONTACT_DAMPING_BETA {
            return Err(ParticleError::DampingTooStrong {
                damping: settings.contact_damping,
                mass: lightest,
                dt: settings.frame_dt,
                beta,
            });
        }
    }
    Ok(())
}

fn check(condition: bool, what: &'static str, rule: &'static str, value: f32) -> Result<(), ParticleError> {
    if condition { Ok(()) } else { Err(ParticleError::BadParameter { what, rule, value }) }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::check::cases::particles as cases;
    use crate::sim::particles::ParticleSystem;
    use crate::sim::particles::fixtures::settings;

    #[test]
    fn repulsion_beyond_kappa_point_three_is_refused_by_name() {
        let too_stiff =
            ParticleSettings { repulsion_stiffness: cases::stiffness_for_kappa(0.5, 2.0, 1.0 / 60.0), ..settings() };
        let emitter = EmitterSpec { mass: 2.0, ..EmitterSpec::default() };
        let error = ParticleSystem::new(too_stiff, vec![emitter]).expect_err("kappa 0.5 must be refused");
        assert!(matches!(error, ParticleError::RepulsionTooStiff { .. }), "{error}");
        assert!(error.to_string().contains("kappa"), "{error}");
    }

    #[test]
    fn bad_parameters_are_refused_with_a_named_error() {
        let nan = ParticleSettings { max_speed: f32::NAN, ..settings() };
        assert!(matches!(
            ParticleSystem::new(nan, Vec::new()),
            Err(ParticleError::BadParameter { what: "max_speed", .. })
        ));
        let big = EmitterSpec { radius: [0.5, 1.5], ..EmitterSpec::default() };
        assert!(matches!(ParticleSystem::new(settings(), vec![big]), Err(ParticleError::CellTooSmall { .. })));
        let negative = EmitterSpec { mass: -1.0, ..EmitterSpec::default() };
        assert!(matches!(
            ParticleSystem::new(settings(), vec![negative]),
            Err(ParticleError::BadEmitter { emitter: 0, what: "mass", .. })
        ));
    }
}
