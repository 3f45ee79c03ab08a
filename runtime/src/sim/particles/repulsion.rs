//! The pair phase (steps (3) and (4) of the frame): the repulsion and contact damping between
//! touching particles, by either binning, and the brute-force sum it is tested against.

use glam::Vec2;
use rayon::prelude::*;

use super::buffer::{Body, ParticleBuffer};
use super::settings::{Binning, ParticleSettings};
use crate::sim::grid::{ClassBins, ClassGrid, GridSpec, MultiCellBins};
use crate::sim::rng::mix;

/// Centres closer than this (world units) have no direction: the pair pushes apart along a
/// direction drawn from the two particles' ids instead.
pub const COINCIDENT_DISTANCE: f32 = 1e-6;

/// Bands the pair phase splits the grid rows into.
const PAIR_BANDS: u32 = 32;

/// The pair phase's schedule and scratch.
#[derive(Debug, Clone)]
pub(super) struct Repulsion {
    /// Grid rows per band of the pair phase (fixed by the grid, so the schedule and therefore
    /// every sum are the same at any thread count).
    band_rows: u32,
    bins: MultiCellBins,
    /// The size classes' index of the sorted particles, when the radii need them.
    classes: ClassBins,
    /// Repulsion displacement per sorted particle before its inverse mass, world units (x and y
    /// side by side: the integration reads both with one load).
    push: Vec<Vec2>,
}

/// What the pair phase did: the pairs it tested and the contacts it found (the work bound is
/// `candidates <= C (particles + contacts)`, checked by the mixed-radii case).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(super) struct PairWork {
    pub(super) candidates: usize,
    pub(super) contacts: usize,
}

impl PairWork {
    fn merge(self, other: Self) -> Self {
        Self { candidates: self.candidates + other.candidates, contacts: self.contacts + other.contacts }
    }
}

/// The coarser particle's half of a pair across size classes: its sorted slot and push.
type CrossPush = (u32, Vec2);

/// Sorted particles per job of the size-class pair phase (fixed, so sums do not depend on the
/// thread count).
const CLASS_CHUNK: usize = 2048;

impl Repulsion {
    pub(super) fn new(grid: &GridSpec) -> Self {
        Self {
            band_rows: grid.rows.div_ceil(PAIR_BANDS).max(1),
            bins: MultiCellBins::default(),
            classes: ClassBins::default(),
            push: Vec::new(),
        }
    }

    /// Steps (3) and (4): the repulsion displacement of every particle of `sorted` (in cell order
    /// for the sort and gather, `cell_start[c]..cell_start[c + 1]` being cell `c`'s slots; in
    /// bucket order with `classes`, whose bins then hold the sort) before its inverse mass;
    /// `None` when there is no repulsion at all.
    pub(super) fn compute(
        &mut self,
        settings: &ParticleSettings,
        grid: &GridSpec,
        classes: Option<&ClassGrid>,
        sorted: &ParticleBuffer,
        cell_start: &[u32],
    ) -> (Option<&[Vec2]>, PairWork) {
        let count = sorted.len();
        let stiffness = settings.repulsion_stiffness;
        let damping = settings.contact_damping;
        if (stiffness == 0.0 && damping == 0.0) || count < 2 {
            return (None, PairWork::default());
        }
        // Not cleared: every binning sets each entry before adding to it (the bands zero their
        // own ranges in parallel).
        self.push.resize(count, Vec2::ZERO);
        let h = settings.frame_dt;
        let gains = ContactGains { stiffness: stiffness * h * h, damping: damping * h };
        let Self { bins, classes: class_bins, push, band_rows } = self;
        let band_rows = *band_rows;
        let mut work = PairWork::default();
        match (settings.binning, classes) {
            (Binning::SortGather, Some(classes)) => {
                work = class_pairs(classes, class_bins, cell_start, sorted, gains, push);
            }
            (Binning::SortGather, None) => {
                // Bands of rows: a band writes its own particles and the row below it, so bands
                // of one parity never overlap. Even bands run first, then odd ones; the order
                // of every sum is fixed by the bands alone, whatever runs them. An even band
                // first zeroes its own and the next (odd) band's particles, so the pushes are
                // cleared in parallel, each before anything adds to it.
                let columns = grid.columns as usize;
                let bands = grid.rows.div_ceil(band_rows);
                let band_start = |band: u32| cell_start[(band * band_rows).min(grid.rows) as usize * columns] as usize;
                for parity in 0..2 {
                    let mut jobs = Vec::new();
                    let mut rest = &mut push[..];
                    let mut consumed = 0;
                    for band in (parity..bands).step_by(2) {
                        let rows = band * band_rows..((band + 1) * band_rows).min(grid.rows);
                        let low = band_start(band);
                        let high = if parity == 0 {
                            band_start(band + 2)
                        } else {
                            cell_start[(rows.end + 1).min(grid.rows) as usize * columns] as usize
                        };
                        let (_, tail) = std::mem::take(&mut rest).split_at_mut(low - consumed);
                        let (out, tail) = tail.split_at_mut(high - low);
                        (rest, consumed) = (tail, high);
                        jobs.push((rows, low, out));
                    }
                    // One band per job, so a descheduled thread holds at most one (as in the
                    // integration).
                    work = jobs
                        .into_par_iter()
                        .with_max_len(1)
                        .map(|(rows, base, out)| {
                            if parity == 0 {
                                out.fill(Vec2::ZERO);
                            }
                            band_pairs(grid, cell_start, sorted, rows, base, out, gains)
                        })
                        .reduce(PairWork::default, PairWork::merge)
                        .merge(work);
                }
            }
            (Binning::MultiCell, _) => {
                push.fill(Vec2::ZERO);
                let (x, y, radius) = sorted.discs();
                bins.build(grid, &x, &y, &radius);
                let bins = &*bins;
                let contributions: Vec<Vec<(u32, Vec2)>> = bins
                    .busy_cells
                    .par_chunks(256)
                    .map(|cells| {
                        let mut out = Vec::new();
                        for &cell in cells {
                            bins.for_each_owned_pair(grid, cell, &x, &y, &radius, |a, b| {
                                if let Some((push, damp)) = pair_push(sorted, a, b) {
                                    let total = push * gains.stiffness + damp * gains.damping;
                                    out.push((a as u32, total));
                                    out.push((b as u32, -total));
                                }
                            });
                        }
                        out
                    })
                    .collect();
                work.contacts = contributions.iter().map(|list| list.len() / 2).sum();
                for (index, total) in contributions.iter().flatten() {
                    push[*index as usize] += *total;
                }
            }
        }
        (Some(&self.push), work)
    }
}

/// The pair phase over size classes: each sorted particle gathers the pushes of its own class's
/// neighbours (each such pair is met from both sides) and of the coarser classes' (met from this
/// side only), in jobs of fixed slots; the coarser particles' halves of those cross pairs are
/// added afterwards, job by job in slot order, so every sum has one order at any thread count.
fn class_pairs(
    grid: &ClassGrid,
    bins: &mut ClassBins,
    cell_start: &[u32],
    sorted: &ParticleBuffer,
    gains: ContactGains,
    push: &mut [Vec2],
) -> PairWork {
    let bodies = &sorted.bodies[..];
    bins.index(grid, bodies.iter().map(|body| (body.position(), body.radius)));
    let bins = &*bins;
    let jobs: Vec<(Vec<CrossPush>, PairWork)> = push
        .par_chunks_mut(CLASS_CHUNK)
        .with_max_len(1)
        .enumerate()
        .map(|(chunk, out)| {
            let mut cross = Vec::new();
            let mut work = PairWork::default();
            for (offset, out) in out.iter_mut().enumerate() {
                let index = chunk * CLASS_CHUNK + offset;
                let body = &bodies[index];
                let mut sum = Vec2::ZERO;
                bins.visit_candidates(grid, cell_start, body.position(), index, |other, coarser| {
                    work.candidates += 1;
                    if let Some((delta, distance_squared, reach)) = touching(body, &bodies[other]) {
                        let term = contact_term(sorted, index, other, delta, distance_squared, reach, body, gains);
                        sum.x += term.x;
                        sum.y += term.y;
                        if coarser {
                            cross.push((other as u32, -term));
                        }
                        work.contacts += usize::from(coarser || other > index);
                    }
                });
                *out = sum;
            }
            (cross, work)
        })
        .collect();
    let mut work = PairWork::default();
    for (cross, job) in jobs {
        work = work.merge(job);
        for (other, term) in cross {
            push[other as usize] += term;
        }
    }
    work
}

/// The push of one touching pair on sorted particle `index` from `other` (`delta = x_index -
/// x_other`, `body` the particle at `index`), after the gains: the repulsion
/// `(reach - d) / d * delta` and the damping of the relative normal step
/// `((s_other - s_index) . delta) / d^2 * delta`; a coincident pair pushes along the ids'
/// tie-break direction.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn contact_term(
    sorted: &ParticleBuffer,
    index: usize,
    other: usize,
    delta: Vec2,
    distance_squared: f32,
    reach: f32,
    body: &Body,
    gains: ContactGains,
) -> Vec2 {
    if distance_squared > COINCIDENT_DISTANCE * COINCIDENT_DISTANCE {
        // The step is needed only here, for the few candidates that touch.
        let step = body.step();
        let neighbour = &sorted.bodies[other];
        let inverse = 1.0 / distance_squared.sqrt();
        let relative = ((neighbour.x - neighbour.previous_x - step.x) * delta.x
            + (neighbour.y - neighbour.previous_y - step.y) * delta.y)
            * (inverse * inverse);
        let factor = (reach * inverse - 1.0) * gains.stiffness + relative * gains.damping;
        Vec2::new(delta.x * factor, delta.y * factor)
    } else {
        tie_break_direction(sorted.lives[index].id, sorted.lives[other].id) * (reach * gains.stiffness)
    }
}

/// The gains that turn a contact's push and damping terms into a displacement (before the
/// inverse mass): `k h^2` and `c h`.
#[derive(Debug, Clone, Copy)]
struct ContactGains {
    stiffness: f32,
    damping: f32,
}

/// The pair phase of one band of grid rows: every sorted particle of the band against the
/// forward half of its neighbourhood (see [`crate::sim::grid::forward_ranges`]). `out` covers the
/// band's particles and the row below it, from sorted slot `base`.
fn band_pairs(
    grid: &GridSpec,
    cell_start: &[u32],
    sorted: &ParticleBuffer,
    rows: std::ops::Range<u32>,
    base: usize,
    out: &mut [Vec2],
    gains: ContactGains,
) -> PairWork {
    let mut work = PairWork::default();
    let columns = grid.columns as usize;
    let bodies = &sorted.bodies[..];
    for row in rows {
        let row_base = row as usize * columns;
        let below_base = row_base + columns;
        let has_below = row + 1 < grid.rows;
        // Only the occupied cells: each found from its first member's key (the sorted records
        // keep the keys they were sorted by), so empty cells cost nothing.
        let mut first = cell_start[row_base] as usize;
        let row_last = cell_start[below_base] as usize;
        while first < row_last {
            let cell = bodies[first].cell as usize;
            let column = cell - row_base;
            let members_end = cell_start[cell + 1] as usize;
            // The ranges of `grid::forward_ranges`, which all members of a cell share but their start.
            let right = (column + 1).min(columns - 1);
            let row_end = cell_start[row_base + right + 1] as usize;
            let below = if has_below {
                cell_start[below_base + column.saturating_sub(1)] as usize..cell_start[below_base + right + 1] as usize
            } else {
                0..0
            };
            for index in first..members_end {
                let body = bodies[index];
                let mut sum = Vec2::ZERO;
                work.candidates += row_end - index - 1 + below.len();
                let mut contacts = 0;
                meet(sorted, index, &body, index + 1..row_end, base, out, gains, &mut sum, &mut contacts);
                meet(sorted, index, &body, below.clone(), base, out, gains, &mut sum, &mut contacts);
                work.contacts += contacts;
                let pushed = &mut out[index - base];
                pushed.x += sum.x;
                pushed.y += sum.y;
            }
            first = members_end;
        }
    }
    work
}

/// The offset from `neighbour` to `body`, its square and the sum of their radii, when the two
/// discs touch.
#[inline(always)]
fn touching(body: &Body, neighbour: &Body) -> Option<(Vec2, f32, f32)> {
    let delta = Vec2::new(body.x - neighbour.x, body.y - neighbour.y);
    let distance_squared = delta.x * delta.x + delta.y * delta.y;
    let reach = body.radius + neighbour.radius;
    (distance_squared < reach * reach).then_some((delta, distance_squared, reach))
}

/// Sorted particle `index` (`body`) against the candidates in `range`: each touching
/// pair's push added to `sum` and taken from the candidate's entry of `out` (from slot `base`).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn meet(
    sorted: &ParticleBuffer,
    index: usize,
    body: &Body,
    range: std::ops::Range<usize>,
    base: usize,
    out: &mut [Vec2],
    gains: ContactGains,
    sum: &mut Vec2,
    contacts: &mut usize,
) {
    let bodies = &sorted.bodies[..];
    let mut other = range.start;
    // A plain loop: the ranges are a few candidates long, too short for unrolling to pay.
    while other < range.end {
        if let Some((delta, distance_squared, reach)) = touching(body, &bodies[other]) {
            *contacts += 1;
            let term = contact_term(sorted, index, other, delta, distance_squared, reach, body, gains);
            sum.x += term.x;
            sum.y += term.y;
            let pushed = &mut out[other - base];
            pushed.x -= term.x;
            pushed.y -= term.y;
        }
        other += 1;
    }
}

/// A unit direction for a coincident pair, the same for `(a, b)` and `(b, a)`, pointing from
/// the lower id to the higher.
#[inline]
pub fn tie_break_direction(id_a: u32, id_b: u32) -> Vec2 {
    let (low, high) = (id_a.min(id_b), id_a.max(id_b));
    let angle =
        (mix((u64::from(low) << 32) | u64::from(high)) >> 40) as f32 * (std::f32::consts::TAU / (1u64 << 24) as f32);
    let direction = Vec2::from_angle(angle);
    if id_a <= id_b { -direction } else { direction }
}

/// The push on `a` from `b`, `(r_a + r_b - d) n` with `n` from `b` to `a`, and the projection of
/// their relative step on `n` (`((s_b - s_a) . n) n`, for the damping); `None` when apart.
#[inline]
fn pair_push(buffer: &ParticleBuffer, a: usize, b: usize) -> Option<(Vec2, Vec2)> {
    let delta = buffer.position(a) - buffer.position(b);
    let reach = buffer.radius(a) + buffer.radius(b);
    let distance_squared = delta.length_squared();
    if distance_squared >= reach * reach {
        return None;
    }
    if distance_squared <= COINCIDENT_DISTANCE * COINCIDENT_DISTANCE {
        return Some((tie_break_direction(buffer.id(a), buffer.id(b)) * reach, Vec2::ZERO));
    }
    let distance = distance_squared.sqrt();
    let step_a = buffer.bodies[a].step();
    let step_b = buffer.bodies[b].step();
    let relative = (step_b - step_a).dot(delta) / distance_squared;
    Some((delta * ((reach - distance) / distance), delta * relative))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::check::cases::particles as cases;
    use crate::sim::field::NoTerrain;
    use crate::sim::particles::fixtures::{assert_passes, settings};
    use crate::sim::particles::{EmitterSpec, ParticleFrame, ParticleSystem, TerrainCollision};
    use crate::sim::rng::SplitMix64;

    /// The repulsion displacement of every particle by testing all pairs: the reference.
    fn repulsion_reference(buffer: &ParticleBuffer, settings: &ParticleSettings) -> Vec<Vec2> {
        let h = settings.frame_dt;
        (0..buffer.len())
            .map(|a| {
                let mut total = Vec2::ZERO;
                for b in (0..buffer.len()).filter(|&b| b != a) {
                    if let Some((push, damp)) = pair_push(buffer, a, b) {
                        total += push * (settings.repulsion_stiffness * h * h) + damp * (settings.contact_damping * h);
                    }
                }
                total * buffer.inverse_mass(a)
            })
            .collect()
    }

    #[test]
    fn every_binning_pushes_every_particle_as_the_brute_force_sum_does() {
        let mut rng = SplitMix64::new(5);
        // The last: radii 0.05-3 (size classes, which an emitter's radius range turns on).
        for (binning, largest) in [(Binning::SortGather, 1.0), (Binning::MultiCell, 1.0), (Binning::SortGather, 3.0)] {
            let smallest = if largest > 1.0 { 0.05 } else { 0.3 };
            let range = EmitterSpec { radius: [smallest, largest], ..EmitterSpec::default() };
            let settings = ParticleSettings {
                binning,
                cell_size: 2.0 * largest,
                repulsion_stiffness: cases::stiffness_for_kappa(0.3, 1.0, 1.0 / 60.0),
                contact_damping: 0.1 * 60.0,
                terrain: TerrainCollision::Off,
                max_speed: 1e6,
                domain_min: Vec2::splat(-10.0),
                domain_max: Vec2::new(50.0, 40.0),
                ..settings()
            };
            let mut system = ParticleSystem::new(settings.clone(), vec![range]).expect("valid settings");
            assert_eq!(system.classes().is_some(), largest > 1.0);
            let mut start = ParticleBuffer::default();
            for id in 0..600 {
                let position = Vec2::new(1.0 + rng.next_f32() * 38.0, 1.0 + rng.next_f32() * 28.0);
                let velocity = Vec2::new(rng.next_f32() - 0.5, rng.next_f32() - 0.5) * 3.0;
                let radius = smallest * (largest / smallest).powf(rng.next_f32());
                let mass = 1.0 + rng.next_f32();
                system.insert(position, velocity, radius, mass, false);
                start.push(position, velocity * settings.frame_dt, radius, mass, f32::INFINITY, id, false);
            }
            let expected = repulsion_reference(&start, &settings);
            system.step(&ParticleFrame { gravity: Vec2::ZERO, wind: Vec2::ZERO }, &NoTerrain);
            let front = system.front();
            let mut worst = 0.0_f32;
            for index in 0..front.len() {
                let id = front.id(index) as usize;
                let inertial = start.position(id) * 2.0 - start.bodies()[id].previous();
                let pushed = front.position(index) - inertial;
                worst = worst.max((pushed - expected[id]).length());
            }
            assert!(worst < 1e-5, "{binning:?}, radii up to {largest}: largest difference {worst}");
        }
    }

    #[test]
    fn a_hundred_coincident_particles_separate_within_sixty_frames() {
        assert_passes(&cases::coincident_particles_separate(&settings()));
    }

    #[test]
    fn the_tie_break_direction_is_antisymmetric_and_unit() {
        for (a, b) in [(0, 1), (7, 3), (100, 1_000_000)] {
            let forward = tie_break_direction(a, b);
            assert_eq!(forward, -tie_break_direction(b, a));
            assert!((forward.length() - 1.0).abs() < 1e-6);
        }
    }

    #[test]
    fn a_pile_at_the_largest_accepted_kappa_settles() {
        assert_passes(&cases::pile_settles(&settings()));
    }
}
