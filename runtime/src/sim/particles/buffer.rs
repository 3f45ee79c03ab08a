//! The particle state: the hot [`Body`] every phase of a step reads and the cold [`Life`] that
//! is only aged and carried along, two arrays of packed records ([`ParticleBuffer`]); and the
//! stable compaction with its reference.

use glam::Vec2;

/// What every phase of a step reads of a particle, packed into one 32-byte record (two a cache
/// line): the pair phase's candidates (`x`, `y`, `radius`), Verlet's state, the terrain's
/// clearance and the next sort's key.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C)]
pub struct Body {
    pub x: f32,
    pub y: f32,
    /// Position at the previous step (Verlet keeps no velocity).
    pub previous_x: f32,
    pub previous_y: f32,
    pub radius: f32,
    pub inverse_mass: f32,
    /// A lower bound on the free distance between the disc and the terrain, world units (0 when
    /// unknown): while a particle moves less than this, it cannot touch anything and needs no
    /// field sample. Valid for the field of the step that wrote it (the terrain is static).
    pub(super) clearance: f32,
    /// Grid cell of the centre when the step that wrote the particle ended: the next frame's
    /// sort key ([`UNKNOWN_CELL`] until a step computes it).
    pub(super) cell: u32,
}

impl Body {
    pub fn position(&self) -> Vec2 {
        Vec2::new(self.x, self.y)
    }

    pub fn previous(&self) -> Vec2 {
        Vec2::new(self.previous_x, self.previous_y)
    }

    /// The displacement over the last step, world units.
    pub fn step(&self) -> Vec2 {
        Vec2::new(self.x - self.previous_x, self.y - self.previous_y)
    }
}

/// What a step only ages and carries along (16 bytes).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C)]
pub struct Life {
    pub age: f32,
    pub lifetime: f32,
    /// Unique and stable for the particle's life: spawn order across the system.
    pub id: u32,
    pub coin: bool,
}

/// Particle state; index `i` of both arrays is one particle.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ParticleBuffer {
    pub(super) bodies: Vec<Body>,
    pub(super) lives: Vec<Life>,
}

/// The sort key of a particle whose cell no step has computed yet.
const UNKNOWN_CELL: u32 = u32::MAX;

impl ParticleBuffer {
    pub fn len(&self) -> usize {
        self.bodies.len()
    }

    pub fn is_empty(&self) -> bool {
        self.bodies.is_empty()
    }

    pub fn bodies(&self) -> &[Body] {
        &self.bodies
    }

    pub fn lives(&self) -> &[Life] {
        &self.lives
    }

    pub fn position(&self, index: usize) -> Vec2 {
        self.bodies[index].position()
    }

    pub fn radius(&self, index: usize) -> f32 {
        self.bodies[index].radius
    }

    pub fn inverse_mass(&self, index: usize) -> f32 {
        self.bodies[index].inverse_mass
    }

    pub fn id(&self, index: usize) -> u32 {
        self.lives[index].id
    }

    pub fn coin(&self, index: usize) -> bool {
        self.lives[index].coin
    }

    /// Velocity over the last step, world units per second.
    pub fn velocity(&self, index: usize, dt: f32) -> Vec2 {
        self.bodies[index].step() / dt
    }

    /// The centres' x and y and the radii as three arrays (for the grid's brute-force and
    /// binning references, which take columns).
    pub fn discs(&self) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
        let column = |value: fn(&Body) -> f32| self.bodies.iter().map(value).collect();
        (column(|body| body.x), column(|body| body.y), column(|body| body.radius))
    }

    pub(super) fn clear(&mut self) {
        self.bodies.clear();
        self.lives.clear();
    }

    /// Sets the length to `count` (new entries are overwritten by the caller). A buffer
    /// reused frame after frame keeps about its length, so this writes almost nothing.
    pub(super) fn set_len(&mut self, count: usize) {
        self.bodies.resize(count, Body::default());
        self.lives.resize(count, Life::default());
    }

    /// Appends a particle at rest or moving with `velocity`.
    #[allow(clippy::too_many_arguments)]
    pub fn push(
        &mut self,
        position: Vec2,
        velocity_step: Vec2,
        radius: f32,
        mass: f32,
        lifetime: f32,
        id: u32,
        coin: bool,
    ) {
        self.bodies.push(Body {
            x: position.x,
            y: position.y,
            previous_x: position.x - velocity_step.x,
            previous_y: position.y - velocity_step.y,
            radius,
            inverse_mass: 1.0 / mass,
            clearance: 0.0,
            cell: UNKNOWN_CELL,
        });
        self.lives.push(Life { age: 0.0, lifetime, id, coin });
    }

    /// Keeps the particles whose flag is false, in order (docs/techniques.md §8.7 step 6): a
    /// stable write index, so the spatial order survives and the result is deterministic.
    pub fn compact(&mut self, dead: &[bool]) -> usize {
        let mut write = 0;
        for (read, _) in dead.iter().enumerate().take(self.len()).filter(|(_, dead)| !**dead) {
            if write != read {
                self.bodies[write] = self.bodies[read];
                self.lives[write] = self.lives[read];
            }
            write += 1;
        }
        let removed = self.len() - write;
        self.bodies.truncate(write);
        self.lives.truncate(write);
        removed
    }

    /// Feeds every value's bits to a hasher: field by field over all particles, in memory order
    /// (the order of the structure-of-arrays layout this replaced, so the hashes stand).
    pub fn hash_state<H: std::hash::Hasher>(&self, hasher: &mut H) {
        hasher.write_usize(self.len());
        let fields: [fn(&Body) -> f32; 5] =
            [|body| body.x, |body| body.y, |body| body.previous_x, |body| body.previous_y, |body| body.radius];
        for field in fields {
            for body in &self.bodies {
                hasher.write_u32(field(body).to_bits());
            }
        }
        for life in &self.lives {
            hasher.write_u32(life.age.to_bits());
        }
        for life in &self.lives {
            hasher.write_u32(life.id);
        }
    }
}

/// The reference compaction: a filter into a new buffer.
pub fn compact_reference(buffer: &ParticleBuffer, dead: &[bool]) -> ParticleBuffer {
    let mut kept = ParticleBuffer::default();
    for index in (0..buffer.len()).filter(|&index| !dead[index]) {
        kept.bodies.push(buffer.bodies[index]);
        kept.lives.push(buffer.lives[index]);
    }
    kept
}

#[cfg(test)]
mod tests {
    use crate::check::cases::particles as cases;
    use crate::sim::particles::fixtures::assert_passes;

    #[test]
    fn compaction_keeps_the_live_particles_in_order_at_zero_and_full_death() {
        assert_passes(&cases::compaction_extremes());
    }
}
