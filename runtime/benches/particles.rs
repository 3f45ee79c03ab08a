//! The full particle step (emit, bin, repulsion, terrain, integration, compaction) at the sizes the
//! issue names: 50,000 dense on one thread, 100,000 sparse on two, the talk's 10,240, and the
//! 1,000,000 stress case; plus the two binnings side by side.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use glam::Vec2;
use sprig_runtime::sim::field::HalfPlane;
use sprig_runtime::sim::particles::{Binning, EmitterSpec, ParticleFrame, ParticleSettings, ParticleSystem};
use sprig_runtime::sim::rng::SplitMix64;

/// A system of `count` particles with radii in [0.5, 1] at area fraction `fraction` in a square
/// domain, stirred (random velocities, wind, about 1% dying and respawning per frame) but without
/// gravity, so that the packing stays at `fraction` however long criterion runs; the floor still
/// costs its distance-field sample per particle.
fn system(count: usize, fraction: f32, binning: Binning) -> (ParticleSystem, HalfPlane) {
    let mean_area = std::f32::consts::PI * (1.0 + 0.5 + 0.25) / 3.0;
    let side = (count as f32 * mean_area / fraction).sqrt();
    let dt = 1.0 / 60.0;
    let settings = ParticleSettings {
        frame_dt: dt,
        domain_min: Vec2::ZERO,
        domain_max: Vec2::splat(side),
        cell_size: 2.0,
        binning,
        repulsion_stiffness: 0.3 * 1.0 / (dt * dt),
        contact_damping: 0.1 / dt,
        max_speed: 60.0,
        capacity: count,
        ..ParticleSettings::default()
    };
    // Lifetimes around 100 frames: about 1% die each frame, and the emitter refills them.
    let emitter = EmitterSpec {
        position: Vec2::splat(side * 0.5),
        spread: side * 0.45,
        rate: count as f32 * 0.6,
        velocity_spread: 2.0,
        radius: [0.5, 1.0],
        lifetime: [1.0, 2.3],
        ..EmitterSpec::default()
    };
    let mut system = ParticleSystem::new(settings, vec![emitter]).expect("valid settings");
    let mut rng = SplitMix64::new(1);
    for _ in 0..count {
        let position = Vec2::new(rng.next_f32(), rng.next_f32()) * side;
        let velocity = Vec2::new(rng.next_f32() - 0.5, rng.next_f32() - 0.5) * 4.0;
        system.insert(position, velocity, 0.5 + 0.5 * rng.next_f32(), 1.0, false);
    }
    let floor = HalfPlane { point: Vec2::new(0.0, side - 2.0), outward: Vec2::new(0.0, -1.0) };
    (system, floor)
}

fn frame() -> ParticleFrame {
    ParticleFrame { gravity: Vec2::ZERO, wind: Vec2::new(1.0, 0.0) }
}

fn bench_step(criterion: &mut Criterion) {
    let mut group = criterion.benchmark_group("particle_step");
    group.sample_size(20);
    for (name, count, fraction, threads) in [
        ("talk_10240_dense_1t", 10_240, 0.7, 1),
        ("dense_50000_1t", 50_000, 0.7, 1),
        ("dense_50000_2t", 50_000, 0.7, 2),
        ("sparse_100000_1t", 100_000, 0.35, 1),
        ("sparse_100000_2t", 100_000, 0.35, 2),
    ] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("thread pool");
        let (mut system, floor) = system(count, fraction, Binning::SortGather);
        pool.install(|| {
            for _ in 0..30 {
                system.step(&frame(), &floor);
            }
        });
        group.bench_function(BenchmarkId::new("sort_gather", name), |bencher| {
            bencher.iter(|| pool.install(|| system.step(&frame(), &floor)))
        });
    }
    group.finish();
}

fn bench_binning(criterion: &mut Criterion) {
    let mut group = criterion.benchmark_group("particle_binning");
    group.sample_size(20);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("thread pool");
    for binning in [Binning::SortGather, Binning::MultiCell] {
        let (mut system, floor) = system(50_000, 0.7, binning);
        pool.install(|| {
            for _ in 0..30 {
                system.step(&frame(), &floor);
            }
        });
        group.bench_function(BenchmarkId::new(format!("{binning:?}"), "dense_50000_1t"), |bencher| {
            bencher.iter(|| pool.install(|| system.step(&frame(), &floor)))
        });
    }
    group.finish();
}

fn bench_million(criterion: &mut Criterion) {
    let mut group = criterion.benchmark_group("particle_stress");
    group.sample_size(10);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().expect("thread pool");
    let (mut system, floor) = system(1_000_000, 0.35, Binning::SortGather);
    pool.install(|| {
        for _ in 0..3 {
            system.step(&frame(), &floor);
        }
    });
    group
        .bench_function("sparse_1000000_2t", |bencher| bencher.iter(|| pool.install(|| system.step(&frame(), &floor))));
    group.finish();
}

criterion_group!(benches, bench_step, bench_binning, bench_million);
criterion_main!(benches);
