//! Step (2) of the frame: the front and the newly spawned particles into cell order by a stable
//! counting sort on the keys the last integration stored. The counts are one serial pass; the
//! placement runs in two jobs that split the key range at the middle particle, each placing only
//! the particles of its keys (into its own slots, with its own cell ends), so the result is the
//! serial sort's exactly, at any thread count.

use super::buffer::ParticleBuffer;

/// Sorts `parts` (read as one sequence) into `sorted` by their bodies' keys `< key_count`, and
/// leaves `cell_start[c]..cell_start[c + 1]` as key `c`'s slots (`key_count + 1` entries).
/// `keys` is scratch.
pub(super) fn sort_by_cell(
    key_count: usize,
    parts: [&ParticleBuffer; 2],
    cell_start: &mut Vec<u32>,
    keys: &mut Vec<u32>,
    sorted: &mut ParticleBuffer,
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
    let keys = &keys[..];
    let low = Placement { keys: 0..split, ends: low_ends, first_slot: 0 };
    let high = Placement { keys: split..key_count, ends: high_ends, first_slot: first_slots };
    rayon::join(|| low.place(parts, keys, low_bodies, low_lives), || high.place(parts, keys, high_bodies, high_lives));
}

/// One job of the placement: the particles whose keys are in `keys`, whose cell ends are `ends`
/// and whose slots start at `first_slot`.
struct Placement<'a> {
    keys: std::ops::Range<usize>,
    ends: &'a mut [u32],
    first_slot: usize,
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
    ) {
        if self.keys.is_empty() {
            return;
        }
        let (low, high) = (self.keys.start as u32, self.keys.end as u32);
        let split = parts[0].len();
        for (index, &key) in keys.iter().enumerate().rev() {
            if key < low || key >= high {
                continue;
            }
            let end = &mut self.ends[(key - low) as usize];
            *end -= 1;
            let slot = *end as usize - self.first_slot;
            let (part, at) = if index >= split { (parts[1], index - split) } else { (parts[0], index) };
            bodies[slot] = part.bodies[at];
            lives[slot] = part.lives[at];
        }
    }
}
