//! Silk: 1,000 chains of 20 links per 60 Hz frame at 8 substeps (the goal in docs/perf/effects.md)
//! and at the shipped 16, on one and two threads.

mod common;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};

fn bench_silk(criterion: &mut Criterion) {
    let mut group = criterion.benchmark_group("silk_frame");
    group.sample_size(30);
    for substeps in [8, 16] {
        for threads in [1, 2] {
            let (mut system, anchors) = common::silk_system(1000, substeps);
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("thread pool");
            let mut frame_index = 0u32;
            group.bench_function(BenchmarkId::new(format!("1000x20_s{substeps}"), format!("{threads}t")), |bencher| {
                bencher.iter(|| {
                    frame_index += 1;
                    pool.install(|| common::silk_step(&mut system, &anchors, frame_index));
                })
            });
        }
    }
    group.finish();
}

criterion_group!(benches, bench_silk);
criterion_main!(benches);
