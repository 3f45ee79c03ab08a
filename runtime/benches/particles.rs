//! The full particle step (emit, bin, repulsion, terrain, integration, compaction) at the sizes of
//! the goals in docs/perf/effects.md: 50,000 dense on one thread, 100,000 sparse on two, the talk's
//! 10,240, and the 1,000,000 stress case; plus the two binnings side by side, and radii
//! 0.05-60 with a concentrated emitter (size classes).

mod common;

use common::{particle_frame as frame, particle_system as system};
use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use sprig_runtime::sim::particles::Binning;

fn bench_step(criterion: &mut Criterion) {
    let mut group = criterion.benchmark_group("particle_step");
    group.sample_size(20);
    for (name, count, fraction, threads) in [
        ("talk_10240_dense_1t", 10_240, common::DENSE, 1),
        ("dense_50000_1t", 50_000, common::DENSE, 1),
        ("dense_50000_2t", 50_000, common::DENSE, 2),
        ("sparse_100000_1t", 100_000, common::SPARSE, 1),
        ("sparse_100000_2t", 100_000, common::SPARSE, 2),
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
        let (mut system, floor) = system(50_000, common::DENSE, binning);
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
    let (mut system, floor) = system(1_000_000, common::SPARSE, Binning::SortGather);
    pool.install(|| {
        for _ in 0..3 {
            system.step(&frame(), &floor);
        }
    });
    group
        .bench_function("sparse_1000000_2t", |bencher| bencher.iter(|| pool.install(|| system.step(&frame(), &floor))));
    group.finish();
}

fn bench_mixed_radii(criterion: &mut Criterion) {
    let mut group = criterion.benchmark_group("particle_mixed_radii");
    group.sample_size(20);
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("thread pool");
        let mut system = pool.install(|| common::mixed_radii_system(120));
        group.bench_function(BenchmarkId::new("radii_0.05_to_60", format!("{threads}t")), |bencher| {
            bencher.iter(|| pool.install(|| system.step(&common::mixed_frame(), &sprig_runtime::sim::field::NoTerrain)))
        });
    }
    group.finish();
}

criterion_group!(benches, bench_step, bench_binning, bench_million, bench_mixed_radii);
criterion_main!(benches);
