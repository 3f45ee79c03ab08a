//! Particles' extreme cases, each on a given system's settings so that
//! `sprig check` runs them on a scene's own particles.

use glam::Vec2;

use super::CaseReport;
use crate::sim::field::{HalfPlane, NoTerrain, SignedDistance, SolidBox};
use crate::sim::grid::{
    CellSort, GridSpec, contact_pairs_classes, contact_pairs_multi_cell, contact_pairs_reference,
    contact_pairs_sort_gather, forward_ranges,
};
use crate::sim::particles::{
    Binning, EmitterSpec, MAX_REPULSION_KAPPA, ParticleBuffer, ParticleFrame, ParticleSettings, ParticleSystem,
    TerrainCollision, compact_reference, project_once, sweep,
};
use crate::sim::rng::SplitMix64;

pub const GRAVITY: Vec2 = Vec2::new(0.0, 9.81);

/// The stiffness that gives `kappa` for `mass` at `dt`.
pub fn stiffness_for_kappa(kappa: f32, mass: f32, dt: f32) -> f32 {
    kappa * mass / (dt * dt)
}

fn still(frame_gravity: Vec2) -> ParticleFrame {
    ParticleFrame { gravity: frame_gravity, wind: Vec2::ZERO }
}

fn state_hash(system: &ParticleSystem) -> u64 {
    let mut hasher = std::collections::hash_map::DefaultHasher::new();
    system.hash_state(&mut hasher);
    std::hash::Hasher::finish(&hasher)
}

/// Q1: random discs, many centred exactly on cell edges, corners and the domain border; both
/// binnings find exactly the brute-force pair set, the talk's computing each pair once.
pub fn pairs_match_brute_force(settings: &ParticleSettings, seeds: u64) -> CaseReport {
    let mut report =
        CaseReport::new("particles.pairs_equal_brute_force", "both binnings give the brute-force pair set");
    let cell = settings.cell_size;
    // A patch of 8 x 6 cells of the scene's grid is enough to meet every edge case.
    let grid = GridSpec::covering(settings.domain_min, settings.domain_min + Vec2::new(8.0, 6.0) * cell, cell);
    let (mut checked, mut mismatches, mut miscounted) = (0usize, 0usize, 0usize);
    for seed in 0..seeds {
        let mut rng = SplitMix64::new(seed ^ 0x5eed);
        let count = 40 + (seed as usize * 53) % 300;
        let (mut x, mut y, mut r) = (Vec::new(), Vec::new(), Vec::new());
        for index in 0..count {
            let mut point = grid.origin + Vec2::new(rng.next_f32() * 8.0 * cell, rng.next_f32() * 6.0 * cell);
            match index % 4 {
                0 => point.x = grid.origin.x + ((point.x - grid.origin.x) / cell).round() * cell,
                1 => point = grid.origin + ((point - grid.origin) / cell).round() * cell,
                2 => point.y = grid.origin.y,
                _ => {}
            }
            x.push(point.x);
            y.push(point.y);
            r.push(if index % 5 == 0 { cell * 0.5 } else { cell * 0.5 * (0.2 + 0.8 * rng.next_f32()) });
        }
        let reference = contact_pairs_reference(&x, &y, &r);
        checked += reference.len();
        mismatches += usize::from(contact_pairs_sort_gather(&grid, &x, &y, &r) != reference);
        let (multi, computed) = contact_pairs_multi_cell(&grid, &x, &y, &r);
        mismatches += usize::from(multi != reference);
        miscounted += usize::from(computed != reference.len());
    }
    report.metric("pairs_checked", checked as f64);
    report.require("mismatched_sets", mismatches as f64, mismatches == 0);
    report.require("pairs_not_computed_exactly_once", miscounted as f64, miscounted == 0);
    report
}

/// A square domain at `settings.domain_min` sized so that `count` particles of a quarter cell's
/// radius cover `area_fraction` of it, with repulsion at the stiffest stable setting.
struct Patch {
    settings: ParticleSettings,
    radius: f32,
    side: f32,
}

fn square_patch(settings: &ParticleSettings, count: usize, area_fraction: f32, mass: f32) -> Patch {
    let radius = settings.cell_size * 0.25;
    let side = ((count as f32) * std::f32::consts::PI * radius * radius / area_fraction).sqrt();
    let settings = ParticleSettings {
        domain_max: settings.domain_min + Vec2::splat(side),
        capacity: count,
        ..with_repulsion(settings, mass, MAX_REPULSION_KAPPA)
    };
    Patch { settings, radius, side }
}

fn with_repulsion(settings: &ParticleSettings, mass: f32, kappa: f32) -> ParticleSettings {
    ParticleSettings {
        repulsion_stiffness: stiffness_for_kappa(kappa, mass, settings.frame_dt),
        terrain: TerrainCollision::Off,
        capacity: settings.capacity.max(2_000),
        ..settings.clone()
    }
}

/// Q2: 100 particles at one point separate within 60 frames (no gravity): the largest remaining
/// overlap is under 10% of the contact distance.
pub fn coincident_particles_separate(settings: &ParticleSettings) -> CaseReport {
    let mut report = CaseReport::new(
        "particles.coincident_separate",
        "100 coincident particles: max overlap < 0.1 (r_a + r_b) after 60 frames",
    );
    let radius = settings.cell_size * 0.25;
    let mass = 1.0;
    let settings = with_repulsion(settings, mass, MAX_REPULSION_KAPPA);
    let Ok(mut system) = ParticleSystem::new(settings.clone(), Vec::new()) else {
        report.require("built", 0.0, false);
        return report;
    };
    let centre = (settings.domain_min + settings.domain_max) * 0.5;
    for _ in 0..100 {
        system.insert(centre, Vec2::ZERO, radius, mass, false);
    }
    for _ in 0..60 {
        system.step(&still(Vec2::ZERO), &NoTerrain);
    }
    let overlap = max_overlap_ratio(system.front());
    report.require("max_overlap_ratio", overlap, overlap < 0.1 && all_finite(system.front()));
    report
}

/// Largest `(r_a + r_b - d) / (r_a + r_b)` over all pairs (brute force).
pub fn max_overlap_ratio(buffer: &ParticleBuffer) -> f64 {
    let mut worst = 0.0_f64;
    for a in 0..buffer.len() {
        for b in a + 1..buffer.len() {
            let reach = buffer.radius(a) + buffer.radius(b);
            let distance = buffer.position(a).distance(buffer.position(b));
            worst = worst.max(f64::from((reach - distance) / reach));
        }
    }
    worst
}

fn all_finite(buffer: &ParticleBuffer) -> bool {
    buffer.bodies().iter().all(|body| body.position().is_finite() && body.previous().is_finite())
}

/// Mean kinetic energy per particle over `frames`, divided by `m g r` (dimensionless).
fn mean_kinetic(system: &ParticleSystem, gravity: f32) -> f64 {
    let front = system.front();
    let dt = system.settings().frame_dt;
    let total: f64 = (0..front.len())
        .map(|index| {
            let mass = 1.0 / front.inverse_mass(index);
            let speed = front.velocity(index, dt).length();
            f64::from(0.5 * mass * speed * speed / (mass * gravity * front.radius(index)))
        })
        .sum();
    total / front.len().max(1) as f64
}

/// Q3: beyond `kappa = 0.3` the system refuses to build; a 400-particle pile at 0.3 settles on a
/// floor (late kinetic energy per particle below 0.01 m g r), no particle escapes.
pub fn pile_settles(settings: &ParticleSettings) -> CaseReport {
    let mut report = CaseReport::new(
        "particles.pile_settles",
        "kappa > 0.3 refused; a 400-particle pile settles (late KE < 0.01 m g r)",
    );
    let mass = 1.0;
    let too_stiff = ParticleSettings {
        repulsion_stiffness: stiffness_for_kappa(0.31, mass, settings.frame_dt),
        ..settings.clone()
    };
    let emitter = crate::sim::particles::EmitterSpec { mass, ..Default::default() };
    let refused = ParticleSystem::new(too_stiff, vec![emitter]).is_err();
    report.require("kappa_0.31_refused", f64::from(u8::from(refused)), refused);
    let radius = settings.cell_size * 0.25;
    // Settling needs dissipation: the contact dashpot at beta = 0.1 and floor friction (a
    // frictionless pile is a fluid that spreads for ever).
    let pile = ParticleSettings {
        terrain: TerrainCollision::Swept,
        contact_damping: 0.1 * mass / settings.frame_dt,
        friction: settings.friction.max(0.5),
        ..with_repulsion(settings, mass, MAX_REPULSION_KAPPA)
    };
    let Ok(mut system) = ParticleSystem::new(pile.clone(), Vec::new()) else {
        report.require("built", 0.0, false);
        return report;
    };
    let floor_y = pile.domain_max.y - 4.0 * radius;
    let floor = HalfPlane { point: Vec2::new(0.0, floor_y), outward: Vec2::new(0.0, -1.0) };
    let centre_x = (pile.domain_min.x + pile.domain_max.x) * 0.5;
    for index in 0..400 {
        let (column, row) = ((index % 20) as f32, (index / 20) as f32);
        let jitter = if (index / 20) % 2 == 0 { 0.0 } else { radius };
        let position =
            Vec2::new(centre_x + (column - 10.0) * 2.0 * radius + jitter, floor_y - radius - row * 2.0 * radius);
        system.insert(position, Vec2::ZERO, radius, mass, false);
    }
    // Settling time scales with sqrt(r / g): 12 s for r = 0.5 under 9.81 (settled by about 8 s).
    let seconds = 12.0 * (radius / 0.5).sqrt().max(1.0);
    let frames = (seconds / pile.frame_dt) as usize;
    let mut late = 0.0;
    let mut late_frames = 0;
    let mut escaped = 0;
    for frame in 0..frames {
        system.step(&still(GRAVITY), &floor);
        if frame + (1.0 / pile.frame_dt) as usize >= frames {
            late += mean_kinetic(&system, GRAVITY.y);
            late_frames += 1;
        }
        escaped = escaped.max(system.front().len().abs_diff(400));
    }
    let late = late / f64::from(late_frames.max(1));
    report.require("late_kinetic_per_mgr", late, late < 0.01 && all_finite(system.front()));
    report.require("particles_lost", escaped as f64, escaped == 0);
    report.metric("max_overlap_ratio", max_overlap_ratio(system.front()));
    report
}

/// Q6: `shots` particles fired at the speed limit at walls as thin as `wall` (world units), from
/// every angle; swept collision lets none through. Also measures the plain projection, which
/// tunnels exactly when `v h >= wall / 2 + r`.
pub fn thin_wall_shots(settings: &ParticleSettings, wall: f32, shots: usize) -> CaseReport {
    let mut report =
        CaseReport::new("particles.thin_wall_shots", "0 of the shots at max speed cross a thin wall (swept)");
    let radius = settings.cell_size * 0.25;
    let step = settings.max_speed * settings.frame_dt;
    let solid = SolidBox { min: Vec2::new(-wall * 0.5, -1e4), max: Vec2::new(wall * 0.5, 1e4) };
    let mut rng = SplitMix64::new(99);
    let (mut swept_through, mut plain_through) = (0usize, 0usize);
    for _ in 0..shots {
        // Start left of the wall, at any distance up to one step plus the radius away, aiming
        // right within 60 degrees of the normal.
        let gap = radius + 1e-3 + rng.next_f32() * step;
        let start = Vec2::new(-wall * 0.5 - gap, rng.next_f32() * 10.0);
        let angle = (rng.next_f32() - 0.5) * std::f32::consts::FRAC_PI_3 * 2.0;
        let end = start + Vec2::from_angle(angle) * step;
        let crossed = |position: Vec2| position.x > 0.0;
        swept_through += usize::from(crossed(sweep(&solid, start, end, radius).position));
        plain_through += usize::from(crossed(project_once(&solid, end, radius).position));
    }
    report.metric("wall_thickness", f64::from(wall));
    report.metric("step_length", f64::from(step));
    report.require("tunnelled_swept", swept_through as f64, swept_through == 0);
    report.metric("tunnelled_plain_projection", plain_through as f64);
    report
}

/// Q7: a dense pack (area fraction 0.7) on a floor for 2 s: finite, nothing leaves the domain,
/// and the largest overlap after 1 s never grows by more than 10%.
pub fn dense_packing(settings: &ParticleSettings, count: usize) -> CaseReport {
    let mut report = CaseReport::new(
        "particles.dense_packing",
        "finite; all inside the domain; max overlap non-increasing after 1 s (within 2% of the contact distance)",
    );
    let mass = 1.0;
    let Patch { settings: dense, radius, side } = square_patch(settings, count, 0.7, mass);
    let min = dense.domain_min;
    let Ok(mut system) = ParticleSystem::new(dense.clone(), Vec::new()) else {
        report.require("built", 0.0, false);
        return report;
    };
    let mut rng = SplitMix64::new(7);
    for _ in 0..count {
        let position = min + Vec2::new(rng.next_f32(), rng.next_f32()) * side;
        system.insert(position, Vec2::ZERO, radius, mass, false);
    }
    let frames = (2.0 / dense.frame_dt) as usize;
    let mut outside = 0usize;
    let mut settled_overlap = f64::NAN;
    let mut growth = 0.0_f64;
    for frame in 0..frames {
        system.step(&still(GRAVITY), &NoTerrain);
        let front = system.front();
        outside = outside.max(count_outside(front, &dense));
        if frame + 1 >= frames / 2 && frame % 10 == 0 {
            let overlap = max_overlap_grid(&system);
            if settled_overlap.is_nan() {
                settled_overlap = overlap;
            }
            growth = growth.max(overlap - settled_overlap);
        }
    }
    report.require("outside_domain", outside as f64, outside == 0 && all_finite(system.front()));
    // Jitter allowance: 10% of the settled overlap, at least 2% of the contact distance.
    let contact = 2.0 * f64::from(radius);
    report.require("overlap_growth_after_1s", growth, growth <= (0.1 * settled_overlap).max(0.02 * contact));
    report
}

/// How many particles of `buffer` are outside the domain of `settings`.
pub fn count_outside(buffer: &ParticleBuffer, settings: &ParticleSettings) -> usize {
    (0..buffer.len())
        .filter(|&index| {
            let p = buffer.position(index);
            !(p.x >= settings.domain_min.x
                && p.y >= settings.domain_min.y
                && p.x <= settings.domain_max.x
                && p.y <= settings.domain_max.y)
        })
        .count()
}

/// Largest overlap ratio, over the pairs the grid finds (exact, see Q1).
fn max_overlap_grid(system: &ParticleSystem) -> f64 {
    let front = system.front();
    let (x, y, radius) = front.discs();
    let pairs = contact_pairs_sort_gather(system.grid(), &x, &y, &radius);
    pairs
        .iter()
        .map(|&(a, b)| {
            let (a, b) = (a as usize, b as usize);
            let reach = front.radius(a) + front.radius(b);
            f64::from((reach - front.position(a).distance(front.position(b))) / reach)
        })
        .fold(0.0, f64::max)
}

/// The stress case: `count` particles (1,000,000 in the tests) for a few frames: finite and
/// inside the domain.
pub fn stress(settings: &ParticleSettings, count: usize, frames: usize) -> CaseReport {
    let mut report = CaseReport::new(format!("particles.stress_{count}"), "finite; nothing leaves the domain");
    let mass = 1.0;
    let Patch { settings: stress, radius, side } = square_patch(settings, count, 0.35, mass);
    let Ok(mut system) = ParticleSystem::new(stress.clone(), Vec::new()) else {
        report.require("built", 0.0, false);
        return report;
    };
    let mut rng = SplitMix64::new(11);
    for _ in 0..count {
        let position = stress.domain_min + Vec2::new(rng.next_f32(), rng.next_f32()) * side;
        let velocity = (Vec2::new(rng.next_f32(), rng.next_f32()) - 0.5) * stress.max_speed;
        system.insert(position, velocity, radius, mass, false);
    }
    for _ in 0..frames {
        system.step(&still(GRAVITY), &NoTerrain);
    }
    let front = system.front();
    report.require("alive", front.len() as f64, front.len() == count);
    report.require(
        "outside_domain",
        count_outside(front, &stress) as f64,
        count_outside(front, &stress) == 0 && all_finite(front),
    );
    report
}

/// Q8: compaction with 0%, 37% and 100% dead equals the reference filter, order kept.
pub fn compaction_extremes() -> CaseReport {
    let mut report =
        CaseReport::new("particles.compaction", "stable compaction equals the reference at 0%, 37%, 100% dead");
    let mut buffer = ParticleBuffer::default();
    for index in 0..1000u32 {
        let position = Vec2::new(index as f32, (index * 7 % 13) as f32);
        buffer.push(position, Vec2::ZERO, 0.5, 1.0, 1.0, index, index % 3 == 0);
    }
    let mut failures = 0;
    for (name, dead) in [
        ("none", vec![false; 1000]),
        ("some", (0..1000).map(|i| i % 8 == 3 || i % 5 == 0).collect::<Vec<bool>>()),
        ("all", vec![true; 1000]),
    ] {
        let expected = compact_reference(&buffer, &dead);
        let mut compacted = buffer.clone();
        let removed = compacted.compact(&dead);
        let ok = compacted == expected && removed == dead.iter().filter(|&&d| d).count();
        failures += usize::from(!ok);
        report.metric(format!("kept_{name}"), compacted.len() as f64);
    }
    report.require("mismatches", failures as f64, failures == 0);
    report
}

/// G2: the same state hash at 1 and 2 threads, for both binnings, with emitters, repulsion and
/// terrain.
pub fn same_hash_at_one_and_two_threads(
    settings: &ParticleSettings,
    emitters: &[crate::sim::particles::EmitterSpec],
    field: &(impl SignedDistance + ?Sized),
    frames: usize,
) -> CaseReport {
    let mut report = CaseReport::new("particles.thread_determinism", "identical state hash at 1 and 2 threads");
    for binning in [Binning::SortGather, Binning::MultiCell] {
        let run = |threads: usize| -> Option<u64> {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().ok()?;
            pool.install(|| {
                let settings = ParticleSettings { binning, ..settings.clone() };
                let mut system = ParticleSystem::new(settings, emitters.to_vec()).ok()?;
                for _ in 0..frames {
                    system.step(&ParticleFrame { gravity: GRAVITY, wind: Vec2::new(2.0, 0.0) }, field);
                }
                Some(state_hash(&system))
            })
        };
        let (one, two) = (run(1), run(2));
        let same = one.is_some() && one == two;
        report.require(format!("{binning:?}_same"), f64::from(u8::from(same)), same);
    }
    report
}

/// Pair tests per particle-or-contact the size classes may make (the measured worst of the mixes
/// in the tests is about a tenth of it; one cell size for radii 0.05-60 makes thousands).
pub const MAX_CANDIDATES_PER_PARTICLE_OR_CONTACT: f64 = 40.0;

/// What [`mixed_radii_emitters`] builds: the settings and the emitters.
#[derive(Debug, Clone)]
pub struct MixedRadii {
    pub settings: ParticleSettings,
    pub emitters: Vec<EmitterSpec>,
}

/// Radii from `radii[0]` to `radii[1]` in three emitters: a concentrated one of the smallest
/// (`fine_rate` per second into a disc of 30 of their radii), a spread one of the middle sizes
/// and a few of the largest, in a square domain 40 largest radii wide.
pub fn mixed_radii_emitters(settings: &ParticleSettings, radii: [f32; 2], fine_rate: f32) -> MixedRadii {
    let [small, large] = radii;
    let middle = (small * large).sqrt();
    let side = 40.0 * large;
    let mass = 1.0;
    let settings = ParticleSettings {
        domain_max: settings.domain_min + Vec2::splat(side),
        cell_size: 2.0 * large,
        binning: Binning::SortGather,
        contact_damping: 0.1 * mass / settings.frame_dt,
        max_speed: settings.max_speed.max(20.0 * large),
        capacity: 20_000,
        ..with_repulsion(settings, mass, MAX_REPULSION_KAPPA)
    };
    let centre = settings.domain_min + Vec2::splat(side * 0.5);
    let emitter = |position: Vec2, spread: f32, rate: f32, radius: [f32; 2], speed: f32, seed: u64| EmitterSpec {
        position,
        spread,
        rate,
        velocity_spread: speed,
        radius,
        mass,
        lifetime: [1.0, 2.0],
        seed,
        ..EmitterSpec::default()
    };
    let emitters = vec![
        emitter(centre, 30.0 * small, fine_rate, [small, 4.0 * small], 10.0 * small, 1),
        emitter(centre, 0.4 * side, 1000.0, [middle * 0.5, middle * 2.0], 2.0 * middle, 2),
        EmitterSpec {
            burst: 300,
            lifetime: [f32::INFINITY; 2],
            ..emitter(centre, 0.45 * side, 0.0, [large / 3.0, large], 0.0, 3)
        },
    ];
    MixedRadii { settings, emitters }
}

/// The extreme mix of issue "a step can become quadratic": radii `radii[0]..radii[1]` (three
/// orders of magnitude in `sprig check`) with a concentrated emitter, for `frames` frames.
/// Every frame, the pair phase's tests stay under [`MAX_CANDIDATES_PER_PARTICLE_OR_CONTACT`]
/// times particles plus contacts; every 30 frames, the pairs the size classes find equal the
/// brute-force set, each found once; the state stays finite and inside the domain.
pub fn mixed_radii(settings: &ParticleSettings, radii: [f32; 2], fine_rate: f32, frames: usize) -> CaseReport {
    let mut report = CaseReport::new(
        "particles.mixed_radii",
        "radii far apart, concentrated emitter: pair tests <= 40 (particles + contacts); pairs equal brute force",
    );
    let MixedRadii { settings, emitters } = mixed_radii_emitters(settings, radii, fine_rate);
    let Ok(mut system) = ParticleSystem::new(settings.clone(), emitters) else {
        report.require("built", 0.0, false);
        return report;
    };
    let Some(classes) = system.classes().copied() else {
        report.require("size_classes_used", 0.0, false);
        return report;
    };
    let (mut worst_ratio, mut most_alive, mut most_contacts, mut mismatches, mut outside) = (0.0_f64, 0, 0, 0, 0);
    let mut single_grid_ratio = 0.0_f64;
    for frame in 0..frames {
        let stats = system.step(&still(GRAVITY), &NoTerrain);
        let ratio = stats.pair_candidates as f64 / (stats.alive + stats.particle_contacts).max(1) as f64;
        worst_ratio = worst_ratio.max(ratio);
        most_alive = most_alive.max(stats.alive);
        most_contacts = most_contacts.max(stats.particle_contacts);
        let front = system.front();
        outside = outside.max(count_outside(front, &settings));
        if (frame + 1) % 30 == 0 || frame + 1 == frames {
            let (x, y, radius) = front.discs();
            let (pairs, found) = contact_pairs_classes(&classes, &x, &y, &radius);
            let reference = contact_pairs_reference(&x, &y, &radius);
            mismatches += usize::from(pairs != reference || found != reference.len());
            let single = single_grid_candidates(system.grid(), front);
            single_grid_ratio = single_grid_ratio.max(single as f64 / (front.len() + reference.len()).max(1) as f64);
        }
    }
    report.metric("size_classes", f64::from(classes.classes));
    report.metric("most_alive", most_alive as f64);
    report.metric("most_contacts", most_contacts as f64);
    report.require(
        "pair_tests_per_particle_or_contact",
        worst_ratio,
        worst_ratio <= MAX_CANDIDATES_PER_PARTICLE_OR_CONTACT,
    );
    report.metric("one_cell_size_pair_tests_per_particle_or_contact", single_grid_ratio);
    report.require("pair_sets_differing_from_brute_force", mismatches as f64, mismatches == 0);
    report.require("outside_domain", outside as f64, outside == 0 && all_finite(system.front()));
    report
}

/// The pair tests one cell size (the largest diameter) would make on `buffer`: the lengths of
/// every particle's forward ranges.
fn single_grid_candidates(grid: &GridSpec, buffer: &ParticleBuffer) -> usize {
    let mut sort = CellSort::default();
    let (x, y, _) = buffer.discs();
    sort.build(grid, &x, &y);
    (0..sort.order.len())
        .map(|slot| {
            let cell = sort.sorted_cells[slot];
            let ranges = forward_ranges(grid, &sort.cell_start, cell % grid.columns, cell / grid.columns, slot);
            ranges.iter().map(|range| range.len()).sum::<usize>()
        })
        .sum()
}
