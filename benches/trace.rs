//! The trace stage on a synthetic part (a 24 px wide arc of radius 60, 280 px long): from a JSON
//! hand trace, and traced automatically from alpha; plus straightening alone.

use criterion::{Criterion, criterion_group, criterion_main};
use sprig::trace::spline::{Spine, SplineKind};
use sprig::trace::straighten::{Sampler, straighten};
use sprig::trace::synthetic::{KnownCurve, PaintedBranch, StripTexture, paint};
use sprig::trace::{PartInput, Source, TraceSettings, encode_tga_rgba, trace_part};

fn part() -> (sprig::trace::raster::Raster, KnownCurve) {
    let curve = KnownCurve::arc([40.0, 200.0], -1.2, 60.0, 280.0, 1.0);
    let branch =
        PaintedBranch { curve: curve.clone(), width_base: 24.0, width_tip: 24.0, texture: StripTexture::soft(1) };
    (paint(&[branch], 240, 240, 4), curve)
}

fn bench(c: &mut Criterion) {
    let (painting, curve) = part();
    let rgba: Vec<u8> = painting.pixels.iter().flat_map(|&p| sprig::trace::raster::straight_rgba8(p)).collect();
    let tga = encode_tga_rgba(painting.width, painting.height, &rgba).expect("tga");
    let points: Vec<String> = curve.control_points(8.0).iter().map(|p| format!("[{:.3}, {:.3}]", p[0], p[1])).collect();
    let trace = format!(r#"{{"branches": [{{"name": "arc", "points": [{}]}}]}}"#, points.join(", "));
    let settings = TraceSettings::default();
    let mut group = c.benchmark_group("trace");
    group.sample_size(20);
    group.bench_function("json_trace_240x240", |b| {
        b.iter(|| {
            let input = PartInput {
                name: "arc",
                painting: Source { name: "arc.tga", bytes: &tga },
                trace: Some(Source { name: "arc.json", bytes: trace.as_bytes() }),
                depth: None,
                preview: false,
            };
            trace_part(&input, &settings).expect("trace")
        })
    });
    group.bench_function("auto_trace_240x240", |b| {
        b.iter(|| {
            let input = PartInput {
                name: "arc",
                painting: Source { name: "arc.tga", bytes: &tga },
                trace: None,
                depth: None,
                preview: false,
            };
            trace_part(&input, &settings).expect("trace")
        })
    });
    let spine = Spine::through(&curve.control_points(8.0), SplineKind::Natural).expect("spine");
    for sampler in [Sampler::BSpline, Sampler::Bicubic, Sampler::Bilinear] {
        group.bench_function(format!("straighten_280x24_{sampler:?}"), |b| {
            b.iter(|| straighten(&painting, &spine, 0.0, 280, 24, sampler))
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
