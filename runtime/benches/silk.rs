//! Silk: 1,000 chains of 20 links per 60 Hz frame at 8 substeps (the goal) and at the
//! shipped 16, on one and two threads.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use glam::DVec2;
use sprig_runtime::sim::silk::{ChainSpec, LinkSolver, SilkFrame, SilkSystem, SolverSettings};

fn chains(count: usize) -> (Vec<ChainSpec>, Vec<DVec2>) {
    let anchors: Vec<DVec2> =
        (0..count).map(|index| DVec2::new((index % 50) as f64 * 2.0, (index / 50) as f64 * 2.0)).collect();
    let chains = anchors
        .iter()
        .enumerate()
        .map(|(index, &anchor)| ChainSpec::straight(anchor, anchor + DVec2::new(1.0, 0.0), 20, 0.05, Some(index)))
        .collect();
    (chains, anchors)
}

fn bench_silk(criterion: &mut Criterion) {
    let mut group = criterion.benchmark_group("silk_frame");
    group.sample_size(30);
    let (specs, anchors) = chains(1000);
    for substeps in [8, 16] {
        for threads in [1, 2] {
            let settings = SolverSettings { substeps, solver: LinkSolver::Auto, ..SolverSettings::DEFAULT };
            let mut system = SilkSystem::new(settings, &specs, &anchors).expect("valid chains");
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("thread pool");
            let mut frame_index = 0u32;
            group.bench_function(BenchmarkId::new(format!("1000x20_s{substeps}"), format!("{threads}t")), |bencher| {
                bencher.iter(|| {
                    frame_index += 1;
                    let sway = (f64::from(frame_index) * 0.05).sin() * 0.2;
                    let moved: Vec<DVec2> = anchors.iter().map(|a| *a + DVec2::new(sway, 0.0)).collect();
                    let frame =
                        SilkFrame { gravity: DVec2::new(0.0, 9.81), wind: DVec2::new(2.0, 0.0), anchors: &moved };
                    pool.install(|| system.step(&frame));
                })
            });
        }
    }
    group.finish();
}

criterion_group!(benches, bench_silk);
criterion_main!(benches);
