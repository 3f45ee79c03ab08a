//! Particles (docs/techniques.md §8): position Verlet with gravity, wind and mutual repulsion on
//! a uniform grid, a speed clamp, lifetimes, swept collision against the terrain's distance
//! field, and the frame of §8.7: (1) append new particles, (2) bin, (3)-(4) repulsion per cell
//! and per particle, (5) terrain collision and integration, (6) compaction with the deletion flags
//! in a separate array. The particle array is double-buffered: [`ParticleSystem::front`] is the
//! last finished frame, which a reader (the preview) can use while the next one is computed in
//! the back buffer.
//!
//! Units: world units (metres in the samples), seconds, kilograms. Layout: two arrays of packed
//! f32 records, the hot [`Body`] (what every phase reads: 32 bytes) and the cold [`Life`] (what
//! is only aged and carried), reordered into cell order every frame by the default binning so
//! that the pair phase reads neighbours from contiguous memory and each phase loads a particle
//! once.
//!
//! Determinism: every parallel phase writes disjoint outputs in fixed chunks and sums in a fixed
//! order, so the state is bit-identical at any thread count.
//!
//! This file holds the system and its frame; the parts live beside it: `settings` (inputs and
//! validation), `buffer` (the state), `emit` (1), `repulsion` (3)-(4), `collision` (the terrain
//! sweep) and `integrate` (5)-(6).

mod buffer;
mod collision;
mod emit;
mod integrate;
mod repulsion;
mod settings;
mod sort;

use glam::Vec2;

pub use buffer::{Body, Life, ParticleBuffer, compact_reference};
pub use collision::{MAX_MARCH_STEPS, Sweep, project_once, sweep};
use emit::Spawner;
use integrate::integrate;
use repulsion::Repulsion;
pub use repulsion::{COINCIDENT_DISTANCE, tie_break_direction};
pub use settings::{
    Binning, EmitterSpec, MAX_CONTACT_DAMPING_BETA, MAX_REPULSION_KAPPA, ParticleError, ParticleFrame,
    ParticleSettings, TerrainCollision, repulsion_kappa,
};
use sort::sort_by_cell;

use super::field::SignedDistance;
use super::grid::{CellKey, ClassGrid, GridSpec};

/// How many times the smallest emitted diameter the cell may be before the system bins by size
/// class: below it one cell size serves (a cell then holds a bounded number of the smallest
/// particles), above it the smallest would crowd the cells sized for the largest.
pub const SIZE_CLASS_SPREAD: f32 = 4.0;

/// A particle system.
#[derive(Debug, Clone)]
pub struct ParticleSystem {
    settings: ParticleSettings,
    grid: GridSpec,
    /// One level of cells per size class, when the emitters' radii are too far apart for one
    /// cell size (see [`SIZE_CLASS_SPREAD`]); replaces `grid` in the sort and the pair phase.
    classes: Option<ClassGrid>,
    /// The last finished frame; untouched while the next one is computed.
    front: ParticleBuffer,
    /// This frame's particles in cell order (the sort's output, the pair phase's input).
    sorted: ParticleBuffer,
    /// The integration's output, which becomes the front.
    next: ParticleBuffer,
    spawned: ParticleBuffer,
    spawner: Spawner,
    time: f64,
    /// `cell_start[c]..cell_start[c + 1]` are cell `c`'s slots in `sorted`.
    cell_start: Vec<u32>,
    /// The sort's scratch: the keys of the front and the spawned particles.
    sort_keys: Vec<u32>,
    repulsion: Repulsion,
    /// The deletion flags of this frame (docs/techniques.md §8.7 step 6), per sorted particle:
    /// set by the sort, read by the integration.
    dead: Vec<bool>,
    last: StepStats,
    last_times: PhaseTimes,
}

/// Wall time of each phase of the last step, seconds (for the benchmarks' breakdown; not part of
/// the state).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PhaseTimes {
    /// (1)-(2): emitting and the sort into cell order.
    pub emit_and_sort: f64,
    /// (3)-(4): the pair phase.
    pub pairs: f64,
    /// (5)-(6): integration, terrain and compaction.
    pub integrate: f64,
}

/// What one frame did, for the check.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct StepStats {
    pub spawned: usize,
    pub died: usize,
    pub alive: usize,
    /// Particles in contact with the terrain at the end of the step.
    pub terrain_contacts: usize,
    /// Deepest penetration of any particle into the terrain after the step, world units.
    pub max_penetration: f32,
    /// Sweeps that ran out of march steps (they stop short, never inside).
    pub truncated_sweeps: usize,
    /// Distance-field samples taken.
    pub field_samples: usize,
    /// Particle pairs the pair phase tested, and those that touched: the test count stays
    /// within a constant of particles plus contacts whatever the radii (the mixed-radii case).
    pub pair_candidates: usize,
    pub particle_contacts: usize,
    /// Particles whose position or previous position was not finite (and were removed).
    pub non_finite: usize,
    /// Largest speed after the step, world units per second.
    pub max_speed: f32,
}

impl ParticleSystem {
    /// Validates the settings and emitters.
    pub fn new(settings: ParticleSettings, emitters: Vec<EmitterSpec>) -> Result<Self, ParticleError> {
        settings::validate(&settings, &emitters)?;
        let grid = GridSpec::covering(settings.domain_min, settings.domain_max, settings.cell_size);
        let smallest_radius = emitters.iter().map(|emitter| emitter.radius[0]).fold(f32::INFINITY, f32::min);
        let classes = (settings.binning == Binning::SortGather
            && settings.cell_size > SIZE_CLASS_SPREAD * 2.0 * smallest_radius)
            .then(|| {
                ClassGrid::covering(
                    settings.domain_min,
                    settings.domain_max,
                    settings.cell_size,
                    2.0 * smallest_radius,
                    2 * settings.capacity,
                )
            });
        Ok(Self {
            settings,
            grid,
            classes,
            front: ParticleBuffer::default(),
            sorted: ParticleBuffer::default(),
            next: ParticleBuffer::default(),
            spawned: ParticleBuffer::default(),
            spawner: Spawner::new(emitters),
            time: 0.0,
            cell_start: Vec::new(),
            sort_keys: Vec::new(),
            repulsion: Repulsion::new(&grid),
            dead: Vec::new(),
            last: StepStats::default(),
            last_times: PhaseTimes::default(),
        })
    }

    pub fn settings(&self) -> &ParticleSettings {
        &self.settings
    }

    pub fn grid(&self) -> &GridSpec {
        &self.grid
    }

    /// The size classes, when the radii need them.
    pub fn classes(&self) -> Option<&ClassGrid> {
        self.classes.as_ref()
    }

    /// The last finished frame (the front buffer).
    pub fn front(&self) -> &ParticleBuffer {
        &self.front
    }

    /// Statistics of the last step.
    pub fn last_stats(&self) -> StepStats {
        self.last
    }

    /// Wall time of each phase of the last step.
    pub fn last_phase_times(&self) -> PhaseTimes {
        self.last_times
    }

    /// Simulated time, s.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Adds particles directly (tests, scripted placements); they join at the next step. A
    /// particle outside the validated ranges is still simulated: callers own their values.
    pub fn insert(&mut self, position: Vec2, velocity: Vec2, radius: f32, mass: f32, coin: bool) -> u32 {
        let id = self.spawner.take_id();
        self.spawned.push(position, velocity * self.settings.frame_dt, radius, mass, f32::INFINITY, id, coin);
        id
    }

    /// Advances one fixed frame. Never fails.
    ///
    /// The passes (docs/techniques.md §8.7): (1) the emitters append to a small spawn buffer; (2) a stable
    /// counting sort by the cell each particle ended the last step in moves the front and the
    /// spawned particles into cell order in one scatter; (3)-(4) each particle meets the forward
    /// half of its 3x3 neighbourhood as two contiguous ranges of the sorted arrays, each pair
    /// once, the push added to one side and subtracted from the other; (5)-(6) integration,
    /// terrain and compaction in one pass that writes the survivors, in order, into the next
    /// front and computes their cells for the next sort.
    ///
    /// `field` must be the same every step (the terrain is static): a particle keeps a lower
    /// bound on its clearance from the last sample and skips sampling while it moves less.
    pub fn step(&mut self, frame: &ParticleFrame, field: &(impl SignedDistance + ?Sized)) -> StepStats {
        let started = std::time::Instant::now();
        let spawned = self.spawner.emit(&self.settings, self.time, self.front.len(), &mut self.spawned);
        self.sort();
        let sorted = std::time::Instant::now();
        let (push, work) =
            self.repulsion.compute(&self.settings, &self.grid, self.classes.as_ref(), &self.sorted, &self.cell_start);
        let paired = std::time::Instant::now();
        let totals = match &self.classes {
            Some(classes) => {
                integrate(&self.settings, classes, frame, field, &self.sorted, push, &self.dead, &mut self.next)
            }
            None => integrate(&self.settings, &self.grid, frame, field, &self.sorted, push, &self.dead, &mut self.next),
        };
        std::mem::swap(&mut self.front, &mut self.next);
        let integrated = std::time::Instant::now();
        self.last_times = PhaseTimes {
            emit_and_sort: (sorted - started).as_secs_f64(),
            pairs: (paired - sorted).as_secs_f64(),
            integrate: (integrated - paired).as_secs_f64(),
        };
        let stats = StepStats {
            spawned,
            died: totals.died,
            alive: self.front.len(),
            terrain_contacts: totals.contacts,
            max_penetration: totals.penetration,
            truncated_sweeps: totals.truncated,
            field_samples: totals.samples,
            pair_candidates: work.candidates,
            particle_contacts: work.contacts,
            non_finite: totals.non_finite,
            max_speed: totals.speed,
        };
        self.time += f64::from(self.settings.frame_dt);
        self.last = stats;
        stats
    }

    /// Step (2): the front and the newly spawned particles into `sorted`: in cell order (bucket
    /// order with size classes) by a stable counting sort on the keys the last integration
    /// stored (sort and gather), or as they are (multi-cell).
    fn sort(&mut self) {
        let Self { grid, classes, front, spawned, sorted, cell_start, sort_keys, dead, .. } = self;
        let h = self.settings.frame_dt;
        let (keys, key_count): (&dyn CellKey, usize) = match classes {
            Some(classes) => (classes, classes.bucket_count()),
            None => (grid, grid.cell_count()),
        };
        for body in &mut spawned.bodies {
            body.cell = keys.key(body.position(), body.radius);
        }
        match self.settings.binning {
            Binning::SortGather => sort_by_cell(key_count, [front, spawned], h, cell_start, sort_keys, sorted, dead),
            Binning::MultiCell => {
                let count = front.len();
                sorted.set_len(count + spawned.len());
                sorted.bodies[..count].copy_from_slice(&front.bodies);
                sorted.bodies[count..].copy_from_slice(&spawned.bodies);
                sorted.lives[..count].copy_from_slice(&front.lives);
                sorted.lives[count..].copy_from_slice(&spawned.lives);
                dead.clear();
                dead.extend(sorted.lives.iter().map(|life| life.age + h >= life.lifetime));
            }
        }
        spawned.clear();
    }

    /// Feeds the front buffer's exact state to a hasher.
    pub fn hash_state<H: std::hash::Hasher>(&self, hasher: &mut H) {
        self.front.hash_state(hasher);
    }
}

/// What the unit tests of every part start from.
#[cfg(test)]
mod fixtures {
    use glam::Vec2;

    use super::ParticleSettings;
    use crate::check::cases::CaseReport;

    /// The default settings on a 128 x 64 domain.
    pub(super) fn settings() -> ParticleSettings {
        ParticleSettings { domain_max: Vec2::new(128.0, 64.0), ..ParticleSettings::default() }
    }

    pub(super) fn assert_passes(report: &CaseReport) {
        assert!(report.passed, "{report}");
    }
}

#[cfg(test)]
mod tests {
    use super::fixtures::{assert_passes, settings};
    use super::*;
    use crate::check::cases::particles as cases;
    use crate::sim::field::HalfPlane;

    #[test]
    fn a_million_particles_stay_finite_and_inside_the_domain() {
        assert_passes(&cases::stress(&ParticleSettings::default(), 1_000_000, 2));
    }

    #[test]
    fn the_state_hash_is_the_same_at_one_and_two_threads() {
        let settings = ParticleSettings {
            repulsion_stiffness: cases::stiffness_for_kappa(0.3, 1.0, 1.0 / 60.0),
            contact_damping: 6.0,
            ..settings()
        };
        let emitters = vec![EmitterSpec {
            position: Vec2::new(64.0, 10.0),
            spread: 5.0,
            rate: 3000.0,
            velocity: Vec2::new(3.0, 0.0),
            velocity_spread: 5.0,
            radius: [0.5, 1.0],
            lifetime: [1.0, 3.0],
            ..EmitterSpec::default()
        }];
        let floor = HalfPlane { point: Vec2::new(0.0, 50.0), outward: Vec2::new(0.0, -1.0) };
        assert_passes(&cases::same_hash_at_one_and_two_threads(&settings, &emitters, &floor, 90));
    }

    #[test]
    fn the_size_classes_give_the_same_state_hash_at_one_and_two_threads() {
        let mixed = cases::mixed_radii_emitters(&settings(), [0.1, 20.0], 1500.0);
        let floor = HalfPlane { point: Vec2::new(0.0, 700.0), outward: Vec2::new(0.0, -1.0) };
        let system = ParticleSystem::new(mixed.settings.clone(), mixed.emitters.clone()).expect("valid");
        assert!(system.classes().is_some());
        assert_passes(&cases::same_hash_at_one_and_two_threads(&mixed.settings, &mixed.emitters, &floor, 60));
    }

    #[test]
    fn mixed_radii_with_a_concentrated_emitter_stay_linear_and_exact() {
        for (radii, rate) in [([0.05, 60.0], 3000.0), ([0.5, 200.0], 1000.0), ([0.02, 1.0], 4000.0)] {
            let report = cases::mixed_radii(&settings(), radii, rate, 90);
            assert_passes(&report);
            assert!(report.get("most_contacts").expect("measured") > 0.0, "{report}");
        }
    }
}
