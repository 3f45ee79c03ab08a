//! The trace stage on a synthetic part (a 24 px wide arc of radius 60, 283 px long): from a JSON
//! hand trace, and traced automatically from alpha; plus straightening alone; and every committed
//! sample part (`assets-src/plants/`) as `sprig trace` runs it (no preview).

#[path = "../tests/support/mod.rs"]
mod support;

use criterion::{Criterion, criterion_group, criterion_main};
use sprig::trace::spline::{Spine, SplineKind};
use sprig::trace::straighten::{Sampler, straighten};
use sprig::trace::synthetic::{KnownCurve, StripTexture};
use sprig::trace::{Source, TraceSettings, trace_part};
use support::{SAMPLE_PARTS, SamplePart, one_branch_trace, paint_case, part_input, tga_bytes};

fn bench(c: &mut Criterion) {
    // The `arc-r60` case of the automatic trace's gates (and of `benches/trace_peers.py`), placed
    // with 20 px (half the width and a margin) around it.
    let curve = KnownCurve::arc([0.0, 0.0], 0.2, 60.0, 1.5 * std::f64::consts::PI * 60.0, 1.0);
    let case = paint_case(vec![(curve, 24.0, 24.0, StripTexture::soft(11))], 8.0);
    let (painting, curve) = (&case.painting, &case.branches[0].curve);
    let tga = tga_bytes(painting);
    let trace = one_branch_trace("arc", &curve.control_points(8.0));
    let settings = TraceSettings::default();
    let mut group = c.benchmark_group("trace");
    group.sample_size(20);
    group.bench_function(format!("json_trace_{}x{}", painting.width, painting.height), |b| {
        b.iter(|| {
            let input = part_input(
                "arc",
                Source { name: "arc.tga", bytes: &tga },
                Some(Source { name: "arc.json", bytes: trace.as_bytes() }),
            );
            trace_part(&input, &settings).expect("trace")
        })
    });
    group.bench_function(format!("auto_trace_{}x{}", painting.width, painting.height), |b| {
        b.iter(|| {
            trace_part(&part_input("arc", Source { name: "arc.tga", bytes: &tga }, None), &settings).expect("trace")
        })
    });
    // The automatic trace alone (thinning, skeleton graph, re-extension, smoothing): the stage
    // the scikit-image peer of `benches/trace_peers.py` does the first half of.
    group.bench_function(format!("auto_trace_only_{}x{}", painting.width, painting.height), |b| {
        b.iter(|| sprig::trace::auto::auto_trace(painting, &settings.auto).expect("traces"))
    });
    let spine = Spine::through(&curve.control_points(8.0), SplineKind::Natural).expect("spine");
    for sampler in [Sampler::BSpline, Sampler::Bicubic, Sampler::Bilinear] {
        group.bench_function(format!("straighten_280x24_{sampler:?}"), |b| {
            b.iter(|| straighten(painting, &spine, 0.0, 280, 24, sampler))
        });
    }
    group.finish();

    let mut samples = c.benchmark_group("trace_sample_part");
    samples.sample_size(10);
    for name in SAMPLE_PARTS {
        let part = SamplePart::read(name);
        samples.bench_function(name, |b| b.iter(|| trace_part(&part.input(), &settings).expect("trace")));
    }
    samples.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
