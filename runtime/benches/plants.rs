//! Plants simulated and skinned per 60 Hz step: 10,000 segments (200 plants of 50) and 100,000
//! (2,000 of 50), standing on distance-field ground with gravity and gusty wind, bending into it
//! (every plant leans on the ground, so the terrain push-out works every step). Timed two ways:
//! wall time on one thread and two, and the CPU time of the one thread doing the work, which is
//! what "one core" means on a machine shared with other engineers' compiles (a step preempted by
//! another process counts that process's time in wall time, not in its own CPU time). The explicit
//! (symplectic) step of the same model runs beside the implicit one as the in-run baseline.

mod common;

use std::sync::Arc;
use std::time::Duration;

use common::{PLANT_SEGMENTS, plant_environment as environment, plant_garden as garden, plant_spec as spec};
use cpu_time::ThreadTime;
use criterion::measurement::{Measurement, ValueFormatter};
use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use glam::Vec2;
use sprig_runtime::sim::plant::{ChainSpec, Plant, PlantModel, SymplecticStepper};

fn step_and_skin(c: &mut Criterion) {
    let mut group = c.benchmark_group("plants_step_and_skin");
    group.sample_size(30);
    for plants in [200usize, 2000] {
        for threads in [1usize, 2] {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("pool");
            let mut world = garden(plants);
            group.throughput(Throughput::Elements((plants * PLANT_SEGMENTS) as u64));
            group.bench_function(BenchmarkId::new(format!("{threads}_thread"), plants * PLANT_SEGMENTS), |b| {
                pool.install(|| b.iter(|| world.step()))
            });
        }
    }
    group.finish();
}

fn step_and_skin_cpu(c: &mut Criterion<ThreadCpuTime>) {
    let mut group = c.benchmark_group("plants_step_and_skin_cpu");
    group.sample_size(30);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().expect("pool");
    for plants in [200usize, 2000] {
        let mut world = garden(plants);
        group.throughput(Throughput::Elements((plants * PLANT_SEGMENTS) as u64));
        group.bench_function(BenchmarkId::new("1_thread", plants * PLANT_SEGMENTS), |b| {
            pool.install(|| b.iter(|| world.step()))
        });
    }
    group.finish();
}

fn integrators(c: &mut Criterion) {
    // The same 10,000 segments without terrain or skin, one thread: the implicit step against the
    // explicit one it replaces (soft enough that the explicit one is within its limit).
    let mut group = c.benchmark_group("plants_integrator_10000");
    group.sample_size(30);
    let soft = ChainSpec { root_stiffness: 4.0, tip_stiffness: 0.004, ..spec() };
    let model = Arc::new(PlantModel::chain("p", Vec2::ZERO, -1.5, &soft));
    let h = 1.0 / 60.0;
    assert!(model.max_explicit_stability(h) < 2.0);
    let environment = environment();
    let mut plants: Vec<Plant> = (0..200).map(|_| Plant::new(model.clone(), 0.0)).collect();
    group.bench_function("backward_euler", |b| {
        b.iter(|| plants.iter_mut().for_each(|plant| plant.step(h, 1.0, &environment, None)))
    });
    let stepper = SymplecticStepper::new(&plants[0], h, &environment).expect("within the explicit limit");
    group.bench_function("symplectic_euler", |b| {
        b.iter(|| plants.iter_mut().for_each(|plant| stepper.step(plant, 1.0, &environment, None)))
    });
    group.finish();
}

/// The CPU time of the calling thread (the benchmark runs each step on a one-thread pool, inside
/// it, so this is the step's own time on one core).
struct ThreadCpuTime;

impl Measurement for ThreadCpuTime {
    type Intermediate = ThreadTime;
    type Value = Duration;

    fn start(&self) -> ThreadTime {
        ThreadTime::now()
    }

    fn end(&self, start: ThreadTime) -> Duration {
        start.elapsed()
    }

    fn add(&self, a: &Duration, b: &Duration) -> Duration {
        *a + *b
    }

    fn zero(&self) -> Duration {
        Duration::ZERO
    }

    fn to_f64(&self, value: &Duration) -> f64 {
        value.as_nanos() as f64
    }

    fn formatter(&self) -> &dyn ValueFormatter {
        &CpuTimeFormatter
    }
}

/// Nanoseconds shown as criterion shows wall time, and element throughput per second.
struct CpuTimeFormatter;

impl ValueFormatter for CpuTimeFormatter {
    fn scale_values(&self, typical: f64, values: &mut [f64]) -> &'static str {
        let (factor, unit) = match typical {
            t if t < 1e3 => (1.0, "ns"),
            t if t < 1e6 => (1e-3, "µs"),
            t if t < 1e9 => (1e-6, "ms"),
            _ => (1e-9, "s"),
        };
        values.iter_mut().for_each(|v| *v *= factor);
        unit
    }

    fn scale_throughputs(&self, _typical: f64, throughput: &Throughput, values: &mut [f64]) -> &'static str {
        let per_iteration = match *throughput {
            Throughput::Elements(n) | Throughput::ElementsAndBytes { elements: n, .. } => n as f64,
            Throughput::Bytes(n) | Throughput::BytesDecimal(n) => n as f64,
            Throughput::Bits(n) => n as f64,
        };
        values.iter_mut().for_each(|v| *v = per_iteration * 1e9 / *v / 1e6);
        "M/s"
    }

    fn scale_for_machines(&self, _values: &mut [f64]) -> &'static str {
        "ns"
    }
}

criterion_group!(benches, step_and_skin, integrators);
criterion_group! {
    name = cpu;
    config = Criterion::default().with_measurement(ThreadCpuTime);
    targets = step_and_skin_cpu
}
criterion_main!(benches, cpu);
