//! The trace stage on a synthetic part (a 24 px wide arc of radius 60, 283 px long): from a JSON
//! hand trace, and traced automatically from alpha; plus straightening alone; and every committed
//! sample part (`assets-src/plants/`) as `sprig trace` runs it (no preview).

use criterion::{Criterion, criterion_group, criterion_main};
use sprig::trace::spline::{Spine, SplineKind};
use sprig::trace::straighten::{Sampler, straighten};
use sprig::trace::synthetic::{KnownCurve, PaintedBranch, StripTexture, paint};
use sprig::trace::{PartInput, Source, TraceSettings, encode_tga_rgba, trace_part};

fn part() -> (sprig::trace::raster::Raster, KnownCurve) {
    // The `arc-r60` case of the automatic trace's gates (and of `benches/trace_peers.py`).
    let curve = KnownCurve::arc([0.0, 0.0], 0.2, 60.0, 1.5 * std::f64::consts::PI * 60.0, 1.0);
    // Placed with 20 px (half the width and a margin) around it.
    let bounds = curve.bounds();
    let curve = curve.translated((20.0 - bounds[0]).round(), (20.0 - bounds[1]).round());
    let (width, height) =
        ((bounds[2] - bounds[0] + 40.0).ceil() as usize, (bounds[3] - bounds[1] + 40.0).ceil() as usize);
    let branch =
        PaintedBranch { curve: curve.clone(), width_base: 24.0, width_tip: 24.0, texture: StripTexture::soft(11) };
    (paint(&[branch], width, height, 4), curve)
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
    group.bench_function(format!("json_trace_{}x{}", painting.width, painting.height), |b| {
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
    group.bench_function(format!("auto_trace_{}x{}", painting.width, painting.height), |b| {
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
    // The automatic trace alone (thinning, skeleton graph, re-extension, smoothing): the stage
    // the scikit-image peer of `benches/trace_peers.py` does the first half of.
    group.bench_function(format!("auto_trace_only_{}x{}", painting.width, painting.height), |b| {
        b.iter(|| sprig::trace::auto::auto_trace(&painting, &settings.auto).expect("traces"))
    });
    let spine = Spine::through(&curve.control_points(8.0), SplineKind::Natural).expect("spine");
    for sampler in [Sampler::BSpline, Sampler::Bicubic, Sampler::Bilinear] {
        group.bench_function(format!("straighten_280x24_{sampler:?}"), |b| {
            b.iter(|| straighten(&painting, &spine, 0.0, 280, 24, sampler))
        });
    }
    group.finish();

    let folder = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets-src/plants");
    let read = |file: &str| std::fs::read(folder.join(file)).ok();
    let mut samples = c.benchmark_group("trace_sample_part");
    samples.sample_size(10);
    for name in ["fern-stem", "fern-frond", "fern-leaf", "willow-trunk", "willow-twig"] {
        let painting_name = format!("{name}.tga");
        let painting = read(&painting_name).expect("sample painting");
        let trace = [format!("{name}.trace.json"), format!("{name}.svg")]
            .into_iter()
            .find_map(|file| read(&file).map(|bytes| (file, bytes)));
        let depth = read(&format!("{name}.depth.tga"));
        samples.bench_function(name, |b| {
            b.iter(|| {
                let input = PartInput {
                    name,
                    painting: Source { name: &painting_name, bytes: &painting },
                    trace: trace.as_ref().map(|(file, bytes)| Source { name: file, bytes }),
                    depth: depth.as_deref().map(|bytes| Source { name: "depth.tga", bytes }),
                    preview: false,
                };
                trace_part(&input, &settings).expect("trace")
            })
        });
    }
    samples.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
