//! Step (2) of the frame: the front and the newly spawned particles into cell order by a stable
//! counting sort on the keys the last integration stored. The counts are one serial pass; the
//! placement runs in two jobs that split the key range at the middle particle, each placing only
//! the particles of its keys (into its own slots, with its own cell ends), so the result is the
//! serial sort's exactly, at any thread count. Placing a particle also flags whether it dies
//! this frame (docs/techniques.md §8.7 step 6), while its record is at hand.

use super::buffer::ParticleBuffer;

/// Sorts `parts` (read as one sequence) into `sorted` by their bodies' keys `< key_count`, and
/// leaves `cell_start[c]..cell_start[c + 1]` as key `c`'s slots (`key_count + 1` entries).
/// `dead[slot]` becomes whether the particle placed there dies this frame (its age reaches its
/// lifetime over a step of `h`). `keys` is scratch.
#[allow(clippy::too_many_arguments)]
pub(super) fn sort_by_cell(
    key_count: usize,
    parts: [&ParticleBuffer; 2],
    h: f32,
    cell_start: &mut Vec<u32>,
    keys: &mut Vec<u32>,
    sorted: &mut ParticleBuffer,
    dead: &mut Vec<bool>,
) {
    let count = parts[0].len() + parts[1].len();
    cell_start.clear();
    cell_start.resize(key_count + 1, 0);
    keys.clear();
    for part in parts {
        for body in &part.bodies {
            keys.push(body.cell);
            cell_start[body.cell as usize] += 1;
        }
    }
    // Inclusive prefix: every entry becomes the end of its cell.
    let mut total = 0u32;
    for entry in cell_start[..key_count].iter_mut() {
        total += *entry;
        *entry = total;
    }
    cell_start[key_count] = total;
    sorted.set_len(count);
    dead.resize(count, false);
    // Keys below `split` go to the first job: those of the cells up to the one holding the
    // middle particle. On one thread one job places everything (no second scan of the keys).
    let split = if rayon::current_num_threads() > 1 {
        (cell_start[..key_count].partition_point(|&end| (end as usize) < count / 2) + 1).min(key_count)
    } else {
        key_count
    };
    let first_slots = if split == 0 { 0 } else { cell_start[split - 1] as usize };
    let (low_ends, high_ends) = cell_start[..key_count].split_at_mut(split);
    let (low_bodies, high_bodies) = sorted.bodies.split_at_mut(first_slots);
    let (low_lives, high_lives) = sorted.lives.split_at_mut(first_slots);
    let (low_dead, high_dead) = dead[..count].split_at_mut(first_slots);
    let keys = &keys[..];
    let low = Placement { keys: 0..split, ends: low_ends, first_slot: 0, h };
    let high = Placement { keys: split..key_count, ends: high_ends, first_slot: first_slots, h };
    rayon::join(
        || low.place(parts, keys, low_bodies, low_lives, low_dead),
        || high.place(parts, keys, high_bodies, high_lives, high_dead),
    );
}

/// One job of the placement: the particles whose keys are in `keys`, whose cell ends are `ends`
/// and whose slots start at `first_slot`; `h` is the frame's step.
struct Placement<'a> {
    keys: std::ops::Range<usize>,
    ends: &'a mut [u32],
    first_slot: usize,
    h: f32,
}

impl Placement<'_> {
    /// Backwards over the particles, each of this job's placed at its cell's end, which moves
    /// down: equal keys keep their input order and each end becomes its cell's start.
    fn place(
        self,
        parts: [&ParticleBuffer; 2],
        keys: &[u32],
        bodies: &mut [super::buffer::Body],
        lives: &mut [super::buffer::Life],
        dead: &mut [bool],
    ) {
        if self.keys.is_empty() {
            return;
        }
        let (low, span) = (self.keys.start as u32, self.keys.len() as u32);
        let (front_keys, spawned_keys) = keys.split_at(parts[0].len());
        for (part, keys) in [(parts[1], spawned_keys), (parts[0], front_keys)] {
            for ((&key, body), life) in keys.iter().zip(&part.bodies).zip(&part.lives).rev() {
                // One comparison for `low <= key < low + span`.
                let local = key.wrapping_sub(low);
                if local >= span {
                    continue;
                }
                let end = &mut self.ends[local as usize];
                *end -= 1;
                let slot = *end as usize - self.first_slot;
                bodies[slot] = *body;
                lives[slot] = *life;
                dead[slot] = life.age + self.h >= life.lifetime;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use glam::Vec2;

    use super::*;
    use crate::sim::particles::buffer::{Body, Life};
    use crate::sim::rng::SplitMix64;

    /// `count` particles with keys below `key_count` (clumped: runs of equal keys, as a frame's
    /// barely moved particles have), random ages around their lifetimes.
    fn particles(rng: &mut SplitMix64, count: usize, key_count: u32, first_id: u32) -> ParticleBuffer {
        let mut buffer = ParticleBuffer::default();
        let mut key = 0;
        for index in 0..count {
            if rng.next_f32() < 0.3 {
                key = (rng.next_u64() % u64::from(key_count)) as u32;
            }
            let position = Vec2::new(rng.next_f32(), rng.next_f32()) * 100.0;
            buffer.push(position, Vec2::ZERO, 0.5 + rng.next_f32(), 1.0, 1.0, first_id + index as u32, false);
            buffer.bodies[index].cell = key;
            buffer.lives[index].age = rng.next_f32() * 1.1;
        }
        buffer
    }

    #[test]
    fn the_split_placement_equals_a_stable_sort_at_one_and_two_threads() {
        let mut rng = SplitMix64::new(11);
        let h = 1.0 / 60.0;
        for (front_count, spawned_count, key_count) in [(0, 0, 1), (1, 0, 5), (0, 3, 5), (500, 40, 64), (3000, 7, 9000)]
        {
            let front = particles(&mut rng, front_count, key_count, 0);
            let spawned = particles(&mut rng, spawned_count, key_count, 1_000_000);
            // The reference: every particle, front first, ordered by key by a stable sort.
            let mut expected: Vec<(Body, Life)> = front
                .bodies
                .iter()
                .zip(&front.lives)
                .chain(spawned.bodies.iter().zip(&spawned.lives))
                .map(|(body, life)| (*body, *life))
                .collect();
            expected.sort_by_key(|(body, _)| body.cell);
            let mut expected_start = vec![0u32; key_count as usize + 1];
            for (body, _) in &expected {
                expected_start[body.cell as usize + 1] += 1;
            }
            for key in 0..key_count as usize {
                expected_start[key + 1] += expected_start[key];
            }
            for threads in [1, 2] {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("pool");
                let (mut cell_start, mut keys, mut sorted, mut dead) =
                    (Vec::new(), Vec::new(), ParticleBuffer::default(), Vec::new());
                pool.install(|| {
                    sort_by_cell(
                        key_count as usize,
                        [&front, &spawned],
                        h,
                        &mut cell_start,
                        &mut keys,
                        &mut sorted,
                        &mut dead,
                    )
                });
                let found: Vec<(Body, Life)> =
                    sorted.bodies.iter().zip(&sorted.lives).map(|(body, life)| (*body, *life)).collect();
                assert_eq!(found, expected, "{front_count} + {spawned_count} particles, {threads} threads");
                assert_eq!(cell_start, expected_start);
                let expected_dead: Vec<bool> = expected.iter().map(|(_, life)| life.age + h >= life.lifetime).collect();
                assert_eq!(dead[..found.len()], expected_dead[..]);
            }
        }
    }
}
