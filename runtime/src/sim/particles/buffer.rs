//! The particle state: a structure of arrays ([`ParticleBuffer`]), the mutable views the parallel
//! passes write through ([`BufferSlices`]), and the stable compaction with its reference.

use glam::Vec2;

/// Particle state, structure of arrays; index `i` across all arrays is one particle.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ParticleBuffer {
    pub x: Vec<f32>,
    pub y: Vec<f32>,
    /// Position at the previous step (Verlet keeps no velocity).
    pub previous_x: Vec<f32>,
    pub previous_y: Vec<f32>,
    pub radius: Vec<f32>,
    pub inverse_mass: Vec<f32>,
    pub age: Vec<f32>,
    pub lifetime: Vec<f32>,
    /// Unique and stable for the particle's life: spawn order across the system.
    pub id: Vec<u32>,
    pub coin: Vec<bool>,
    /// Grid cell of the centre when the step that wrote the particle ended: the next frame's
    /// sort key ([`UNKNOWN_CELL`] until a step computes it).
    pub(super) cell: Vec<u32>,
    /// A lower bound on the free distance between the disc and the terrain, world units (0 when
    /// unknown): while a particle moves less than this, it cannot touch anything and needs no
    /// field sample. Valid for the field of the step that wrote it (the terrain is static).
    pub(super) clearance: Vec<f32>,
}

/// The sort key of a particle whose cell no step has computed yet.
const UNKNOWN_CELL: u32 = u32::MAX;

/// Writes everything that treats the arrays of a [`ParticleBuffer`] alike (the [`BufferSlices`]
/// views, resizing, copying and moving whole particles) from one list of the arrays, so that no
/// operation can miss one.
macro_rules! every_array {
    ($($array:ident: $kind:ty),* $(,)?) => {
        /// Mutable views of one range of every array of a [`ParticleBuffer`], for the parallel
        /// passes that write disjoint ranges of it.
        pub(super) struct BufferSlices<'a> {
            $(pub(super) $array: &'a mut [$kind],)*
        }

        impl BufferSlices<'_> {
            /// The first `middle` particles and the rest.
            pub(super) fn split_at(self, middle: usize) -> (Self, Self) {
                $(let $array = self.$array.split_at_mut(middle);)*
                (Self { $($array: $array.0,)* }, Self { $($array: $array.1,)* })
            }

            /// Copies every particle of `source`, which has exactly as many.
            pub(super) fn copy_all_from(&mut self, source: &ParticleBuffer) {
                $(self.$array.copy_from_slice(&source.$array);)*
            }

            /// Copies particle `index` of `source` into `slots[index]`, one array at a time (a
            /// tight loop per array rather than one loop juggling every array's pointers).
            pub(super) fn scatter_from(&mut self, source: &ParticleBuffer, slots: &[u32]) {
                $(
                    for (value, &slot) in source.$array.iter().zip(slots) {
                        self.$array[slot as usize] = *value;
                    }
                )*
            }
        }

        impl ParticleBuffer {
            pub(super) fn slices(&mut self) -> BufferSlices<'_> {
                // No `..`: an array missing from the list does not compile.
                let Self { $($array),* } = self;
                BufferSlices { $($array),* }
            }

            fn truncate(&mut self, count: usize) {
                $(self.$array.truncate(count);)*
            }

            /// Sets the length to `count` (new entries are overwritten by the caller). A buffer
            /// reused frame after frame keeps about its length, so this writes almost nothing.
            pub(super) fn set_len(&mut self, count: usize) {
                $(self.$array.resize(count, <$kind>::default());)*
            }

            fn push_from(&mut self, source: &ParticleBuffer, index: usize) {
                $(self.$array.push(source.$array[index]);)*
            }

            /// Moves particle `read` to slot `write`.
            fn move_particle(&mut self, write: usize, read: usize) {
                $(self.$array[write] = self.$array[read];)*
            }
        }
    };
}

every_array! {
    x: f32,
    y: f32,
    previous_x: f32,
    previous_y: f32,
    radius: f32,
    inverse_mass: f32,
    age: f32,
    lifetime: f32,
    id: u32,
    coin: bool,
    cell: u32,
    clearance: f32,
}

impl ParticleBuffer {
    pub fn len(&self) -> usize {
        self.x.len()
    }

    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    pub fn position(&self, index: usize) -> Vec2 {
        Vec2::new(self.x[index], self.y[index])
    }

    /// Velocity over the last step, world units per second.
    pub fn velocity(&self, index: usize, dt: f32) -> Vec2 {
        Vec2::new(self.x[index] - self.previous_x[index], self.y[index] - self.previous_y[index]) / dt
    }

    pub(super) fn clear(&mut self) {
        self.truncate(0);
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
        self.x.push(position.x);
        self.y.push(position.y);
        self.previous_x.push(position.x - velocity_step.x);
        self.previous_y.push(position.y - velocity_step.y);
        self.radius.push(radius);
        self.inverse_mass.push(1.0 / mass);
        self.age.push(0.0);
        self.lifetime.push(lifetime);
        self.id.push(id);
        self.coin.push(coin);
        self.cell.push(UNKNOWN_CELL);
        self.clearance.push(0.0);
    }

    /// Keeps the particles whose flag is false, in order (docs/techniques.md §8.7 step 6): a
    /// stable write index, so the spatial order survives and the result is deterministic.
    pub fn compact(&mut self, dead: &[bool]) -> usize {
        let mut write = 0;
        for (read, _) in dead.iter().enumerate().take(self.len()).filter(|(_, dead)| !**dead) {
            if write != read {
                self.move_particle(write, read);
            }
            write += 1;
        }
        let removed = self.len() - write;
        self.truncate(write);
        removed
    }

    /// Feeds every value's bits to a hasher, in memory order.
    pub fn hash_state<H: std::hash::Hasher>(&self, hasher: &mut H) {
        hasher.write_usize(self.len());
        for values in [&self.x, &self.y, &self.previous_x, &self.previous_y, &self.radius, &self.age] {
            for value in values {
                hasher.write_u32(value.to_bits());
            }
        }
        for id in &self.id {
            hasher.write_u32(*id);
        }
    }
}

/// The reference compaction: a filter into a new buffer.
pub fn compact_reference(buffer: &ParticleBuffer, dead: &[bool]) -> ParticleBuffer {
    let mut kept = ParticleBuffer::default();
    for index in (0..buffer.len()).filter(|&index| !dead[index]) {
        kept.push_from(buffer, index);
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
