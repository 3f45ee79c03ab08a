//! The simulation: the subsystems and the state they step, built from the format's types (never
//! from files). Construction validates: a subsystem asked for with parameters it cannot simulate
//! returns an error naming them. A step cannot fail. One file or folder per subsystem; the world
//! owns them and steps them in a fixed order.

pub mod effects;
pub mod field;
pub mod grid;
pub mod growth;
pub mod particles;
pub mod picking;
pub mod plant;
pub mod plants;
pub mod query;
pub mod rng;
pub mod silk;
pub mod skin;
pub mod terrain;

use glam::Vec2;

use crate::format::scene::Wind;
use terrain::Terrain;

/// What acts on everything in the world: gravity and the wind.
#[derive(Debug, Clone, PartialEq)]
pub struct Environment {
    /// World units per second squared.
    pub gravity: Vec2,
    pub wind: Option<WindField>,
}

impl Environment {
    pub fn still(gravity: Vec2) -> Self {
        Self { gravity, wind: None }
    }
}

/// The scene's wind as a function of time and place (see [`Wind`] for the model).
#[derive(Debug, Clone, PartialEq)]
pub struct WindField {
    pub velocity: Vec2,
    pub gust: f32,
    pub gust_period: f32,
    /// Drag rate per unit mass, 1/s.
    pub drag: f32,
}

impl WindField {
    pub fn from_scene(wind: &Wind) -> Self {
        Self { velocity: Vec2::from(wind.velocity), gust: wind.gust, gust_period: wind.gust_period, drag: wind.drag }
    }

    /// Wind velocity at time `t` (seconds) and world position `x`. The gusts travel with the mean
    /// wind, so plants downwind see them later.
    pub fn velocity_at(&self, time: f64, position: Vec2) -> Vec2 {
        if self.gust == 0.0 {
            return self.velocity;
        }
        let speed = self.velocity.length();
        let delay = if speed > 0.0 { f64::from(position.dot(self.velocity) / (speed * speed)) } else { 0.0 };
        let omega = std::f64::consts::TAU / f64::from(self.gust_period);
        // Reduce the phases in f64 so that the gust stays exact however long the scene runs.
        let phase = (omega * (time - delay)).rem_euclid(std::f64::consts::TAU) as f32;
        let phase2 = (2.37 * omega * (time - delay) + 1.3).rem_euclid(std::f64::consts::TAU) as f32;
        let gust = 0.6 * phase.sin() + 0.4 * phase2.sin();
        self.velocity * (1.0 + self.gust * gust)
    }
}

/// What every subsystem sees during one step.
#[derive(Debug, Clone, Copy)]
pub struct StepContext<'a> {
    /// Step size in seconds.
    pub h: f32,
    /// Scene time at the start of the step.
    pub time: f64,
    /// Index of this step since the world started.
    pub step_index: u64,
    pub environment: &'a Environment,
    pub terrain: Option<&'a Terrain>,
}

/// FNV-1a over the raw bits of the state: a state hash that is the same on every machine, every
/// run and every thread count, as long as the state is.
#[derive(Debug, Clone)]
pub struct StateHasher(u64);

impl Default for StateHasher {
    fn default() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
}

impl StateHasher {
    pub fn write_bytes(&mut self, bytes: &[u8]) {
        for &byte in bytes {
            self.0 ^= u64::from(byte);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }

    pub fn write_u64(&mut self, value: u64) {
        self.write_bytes(&value.to_le_bytes());
    }

    pub fn write_f32s(&mut self, values: &[f32]) {
        for value in values {
            self.write_bytes(&value.to_bits().to_le_bytes());
        }
    }

    pub fn write_f64s(&mut self, values: &[f64]) {
        for value in values {
            self.write_bytes(&value.to_bits().to_le_bytes());
        }
    }

    pub fn finish(&self) -> u64 {
        self.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steady_wind_is_the_mean_velocity_everywhere() {
        let wind = WindField { velocity: Vec2::new(3.0, 0.0), gust: 0.0, gust_period: 2.0, drag: 1.0 };
        assert_eq!(wind.velocity_at(12.5, Vec2::new(-40.0, 7.0)), Vec2::new(3.0, 0.0));
    }

    #[test]
    fn gusts_stay_within_their_fraction_and_travel_downwind() {
        let wind = WindField { velocity: Vec2::new(4.0, 0.0), gust: 0.5, gust_period: 2.0, drag: 1.0 };
        for k in 0..1000 {
            let t = f64::from(k) * 0.013;
            let w = wind.velocity_at(t, Vec2::ZERO);
            assert!(w.x >= 4.0 * 0.5 - 1e-5 && w.x <= 4.0 * 1.5 + 1e-5, "{w:?}");
            // 8 units downwind at 4 units/s is 2 s later.
            let later = wind.velocity_at(t + 2.0, Vec2::new(8.0, 0.0));
            assert!((later - w).length() < 1e-4);
        }
    }

    #[test]
    fn state_hash_depends_on_every_bit() {
        let mut a = StateHasher::default();
        a.write_f32s(&[1.0, 2.0]);
        let mut b = StateHasher::default();
        b.write_f32s(&[1.0, f32::from_bits(2.0f32.to_bits() + 1)]);
        assert_ne!(a.finish(), b.finish());
        let mut c = StateHasher::default();
        c.write_f32s(&[1.0, 2.0]);
        assert_eq!(a.finish(), c.finish());
    }
}
