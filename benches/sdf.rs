//! The distance-field stage's speed: each transform on each standard mask (the shapes of
//! `shared/bench/sdf_peers.py`), 1024^2 and 4096^2, binary mask to signed float field;
//! and the whole in-memory conversion of a TGA to a DDS beside its transform. Compare with
//! `sdf_peers.sh time` run back to back on the masks `sprig sdf-report --masks-out DIR` writes.
//!
//! `SPRIG_BENCH_SIZES=1024` (comma-separated) restricts the sizes.

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use sprig::sdf::shapes::Shape;
use sprig::sdf::{OutputRequest, SdfSettings, convert, dead_reckoning, exact};
use std::path::Path;

fn sizes() -> Vec<usize> {
    std::env::var("SPRIG_BENCH_SIZES")
        .ok()
        .map(|text| text.split(',').filter_map(|size| size.trim().parse().ok()).collect())
        .unwrap_or_else(|| vec![1024, 4096])
}

fn transforms(criterion: &mut Criterion) {
    let one_thread = rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("pool");
    let two_threads = rayon::ThreadPoolBuilder::new().num_threads(2).build().expect("pool");
    for size in sizes() {
        let mut group = criterion.benchmark_group(format!("sdf-{size}"));
        group.throughput(Throughput::Elements((size * size) as u64));
        if size >= 4096 {
            group.sample_size(10);
        }
        for shape in Shape::ALL {
            let mask = shape.mask(size);
            group.bench_with_input(BenchmarkId::new("dead-reckoning-1-thread", shape.name()), &mask, |bench, mask| {
                bench.iter(|| one_thread.install(|| dead_reckoning::signed_field(mask)))
            });
            // The build's own vectors (SSE2 on a default x86-64 build) against the AVX2 kernels.
            group.bench_with_input(
                BenchmarkId::new("dead-reckoning-1-thread-baseline", shape.name()),
                &mask,
                |bench, mask| {
                    bench.iter(|| dead_reckoning::signed_field_with(mask, 1, dead_reckoning::Vectors::Baseline))
                },
            );
            group.bench_with_input(BenchmarkId::new("dead-reckoning-2-threads", shape.name()), &mask, |bench, mask| {
                bench.iter(|| two_threads.install(|| dead_reckoning::signed_field(mask)))
            });
            group.bench_with_input(BenchmarkId::new("exact-2-threads", shape.name()), &mask, |bench, mask| {
                bench.iter(|| two_threads.install(|| exact::signed_field(mask)))
            });
            group.bench_with_input(BenchmarkId::new("exact-1-thread", shape.name()), &mask, |bench, mask| {
                bench.iter(|| one_thread.install(|| exact::signed_field(mask)))
            });
        }
        group.finish();
    }
}

/// The whole conversion in memory (TGA bytes in, DDS bytes and sidecar out) beside its transform:
/// what `sprig sdf mask.tga -o field.dds` does apart from reading and writing the files.
fn conversion(criterion: &mut Criterion) {
    let settings = SdfSettings::default();
    let requests = [OutputRequest::for_path(Path::new("field.dds")).expect("dds")];
    for size in sizes() {
        let mut group = criterion.benchmark_group(format!("sdf-convert-{size}"));
        group.throughput(Throughput::Elements((size * size) as u64));
        if size >= 4096 {
            group.sample_size(10);
        }
        let mask = Shape::Circle.mask(size);
        let pixels: Vec<u8> = mask.inside.iter().map(|&inside| if inside { 255 } else { 0 }).collect();
        let tga = sprig::image_io::encode_tga_gray(size, size, &pixels).expect("tga");
        group.bench_function("transform", |bench| bench.iter(|| dead_reckoning::signed_field(&mask)));
        group.bench_function("convert-to-dds", |bench| {
            bench.iter(|| convert(&tga, Path::new("circle.tga"), &settings, &requests).expect("convert"))
        });
        group.finish();
    }
}

criterion_group!(benches, transforms, conversion);
criterion_main!(benches);
