//! Where particles come from (step (1) of the frame): the emitters, which owe particles by rate
//! and burst and draw them from their own random streams, and the ids every particle gets.

use glam::Vec2;

use super::buffer::ParticleBuffer;
use super::settings::{EmitterSpec, ParticleSettings};
use crate::sim::rng::{SplitMix64, mix};

#[derive(Debug, Clone)]
struct EmitterState {
    spec: EmitterSpec,
    /// Fractional particles owed by the rate.
    owed: f64,
    burst_done: bool,
    rng: SplitMix64,
}

/// The emitters and the id counter: everything that creates particles.
#[derive(Debug, Clone)]
pub(super) struct Spawner {
    emitters: Vec<EmitterState>,
    next_id: u32,
}

impl Spawner {
    pub(super) fn new(emitters: Vec<EmitterSpec>) -> Self {
        let emitters = emitters
            .into_iter()
            .map(|spec| EmitterState { rng: SplitMix64::new(mix(spec.seed)), spec, owed: 0.0, burst_done: false })
            .collect();
        Self { emitters, next_id: 0 }
    }

    /// The id of the next particle created.
    pub(super) fn take_id(&mut self) -> u32 {
        take_id(&mut self.next_id)
    }

    /// Step (1): append to `spawned` what the emitters owe over the frame that starts at `time`,
    /// deterministically, while the system holds fewer than its capacity (`alive` are in the
    /// front buffer).
    pub(super) fn emit(
        &mut self,
        settings: &ParticleSettings,
        time: f64,
        alive: usize,
        spawned: &mut ParticleBuffer,
    ) -> usize {
        let dt = f64::from(settings.frame_dt);
        let room = settings.capacity.saturating_sub(alive + spawned.len());
        let mut count_spawned = 0;
        let mut room_left = room;
        let h = settings.frame_dt;
        for emitter in &mut self.emitters {
            let spec = &emitter.spec;
            let active_from = f64::from(spec.start);
            let active_to = f64::from(spec.stop);
            let mut count = 0usize;
            if !emitter.burst_done && time + dt > active_from {
                count += spec.burst as usize;
                emitter.burst_done = true;
            }
            let overlap = (time + dt).min(active_to) - time.max(active_from);
            if overlap > 0.0 {
                emitter.owed += f64::from(spec.rate) * overlap;
                let whole = emitter.owed.floor();
                emitter.owed -= whole;
                count += whole as usize;
            }
            for _ in 0..count.min(room_left) {
                let rng = &mut emitter.rng;
                let offset = disc_point(rng) * spec.spread;
                let velocity = spec.velocity + disc_point(rng) * spec.velocity_spread;
                let radius = spec.radius[0] + (spec.radius[1] - spec.radius[0]) * rng.next_f32();
                let lifetime = if spec.lifetime[1].is_finite() {
                    spec.lifetime[0] + (spec.lifetime[1] - spec.lifetime[0]) * rng.next_f32()
                } else {
                    f32::INFINITY
                };
                let id = take_id(&mut self.next_id);
                spawned.push(spec.position + offset, velocity * h, radius, spec.mass, lifetime, id, spec.coin);
                count_spawned += 1;
            }
            room_left = room_left.saturating_sub(count);
        }
        count_spawned
    }
}

/// Hands out `next` and moves it on.
fn take_id(next: &mut u32) -> u32 {
    let id = *next;
    *next = next.wrapping_add(1);
    id
}

/// A uniform point in the unit disc (rejection sampling: exact and deterministic).
fn disc_point(rng: &mut SplitMix64) -> Vec2 {
    loop {
        let point = Vec2::new(rng.next_f32() * 2.0 - 1.0, rng.next_f32() * 2.0 - 1.0);
        if point.length_squared() <= 1.0 {
            return point;
        }
    }
}

#[cfg(test)]
mod tests {
    use glam::Vec2;

    use crate::sim::field::NoTerrain;
    use crate::sim::particles::{EmitterSpec, ParticleFrame, ParticleSettings, ParticleSystem};

    #[test]
    fn emitters_spawn_their_rate_and_burst_and_respect_capacity() {
        let emitter = EmitterSpec { rate: 1000.0, burst: 50, lifetime: [0.5, 0.5], ..EmitterSpec::default() };
        let settings = ParticleSettings {
            domain_min: Vec2::splat(-100.0),
            domain_max: Vec2::splat(100.0),
            ..ParticleSettings::default()
        };
        let mut system = ParticleSystem::new(settings.clone(), vec![emitter.clone()]).expect("valid");
        let mut spawned = 0;
        for _ in 0..60 {
            spawned += system.step(&ParticleFrame { gravity: Vec2::ZERO, wind: Vec2::ZERO }, &NoTerrain).spawned;
        }
        assert_eq!(spawned, 1050);
        // Lifetime 0.5 s at 1000/s: about 500 alive (the burst died long ago).
        // (29 or 30 frames' worth, depending on how the f32 ages round.)
        assert!((480..=505).contains(&system.front().len()), "{}", system.front().len());
        let small = ParticleSettings { capacity: 100, ..settings };
        let mut system = ParticleSystem::new(small, vec![emitter]).expect("valid");
        for _ in 0..60 {
            system.step(&ParticleFrame { gravity: Vec2::ZERO, wind: Vec2::ZERO }, &NoTerrain);
            assert!(system.front().len() <= 100);
        }
    }
}
