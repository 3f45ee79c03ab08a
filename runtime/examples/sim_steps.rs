//! Runs a benchmark workload for a number of steps and prints its state hash: the program that
//! callgrind counts instructions of (repeatable where wall time on a shared machine is not).
//!
//! ```sh
//! cargo build --release -p sprig-runtime --example sim_steps
//! valgrind --tool=callgrind --toggle-collect='*ParticleSystem*step*' \
//!     target/release/examples/sim_steps particles dense 50000 1 10
//! ```
//! Arguments: `particles dense|sparse COUNT THREADS STEPS` (prints the state hash and the median
//! and minimum wall time of each phase), `mixed FRAMES` (radii 0.05-60 with a concentrated
//! emitter: the check case and the pair phase's time), `silk CHAINS SUBSTEPS THREADS STEPS` (sprig's
//! silk), `silk-plain ...` (the plain silk step of `benches/common/plain_silk.rs`, the same
//! arguments) or `silk-vs ...` (both, frame by frame alternately, medians and their ratio).

#[path = "../benches/common/mod.rs"]
mod common;

use std::hash::Hasher;

fn arg<T: std::str::FromStr>(args: &[String], index: usize, what: &str) -> T {
    args.get(index).and_then(|value| value.parse().ok()).unwrap_or_else(|| panic!("argument {index}: {what}"))
}

/// The silk modes' arguments, `CHAINS SUBSTEPS THREADS STEPS`, and a pool of that many threads.
struct SilkArgs {
    chains: usize,
    substeps: u32,
    threads: usize,
    steps: u32,
    pool: rayon::ThreadPool,
}

impl SilkArgs {
    fn parse(args: &[String]) -> Self {
        let threads: usize = arg(args, 4, "threads");
        Self {
            chains: arg(args, 2, "chain count"),
            substeps: arg(args, 3, "substeps"),
            threads,
            steps: arg(args, 5, "steps"),
            pool: rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("thread pool"),
        }
    }
}

/// CPU time of the process so far, seconds (Linux; 0 elsewhere).
fn cpu_time() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else { return 0.0 };
    let fields: Vec<&str> = stat.rsplit(')').next().unwrap_or("").split_whitespace().collect();
    let ticks = |index: usize| fields.get(index).and_then(|value| value.parse::<f64>().ok()).unwrap_or(0.0);
    (ticks(11) + ticks(12)) / 100.0
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let verbose = std::env::var_os("SIM_STEPS_VERBOSE").is_some();
    let mut hasher = std::collections::hash_map::DefaultHasher::new();
    match args.get(1).map(String::as_str) {
        Some("particles") => {
            let fraction =
                if args.get(2).map(String::as_str) == Some("sparse") { common::SPARSE } else { common::DENSE };
            let count: usize = arg(&args, 3, "particle count");
            let threads: usize = arg(&args, 4, "threads");
            let steps: usize = arg(&args, 5, "steps");
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("thread pool");
            let (mut system, floor) =
                common::particle_system(count, fraction, sprig_runtime::sim::particles::Binning::SortGather);
            // Per timed step: emit and sort, pairs, integrate, total (wall, ms).
            let mut phases: Vec<[f64; 4]> = Vec::with_capacity(steps);
            let cpu_start = pool.install(|| {
                let mut last = cpu_time();
                let mut cpu_start = last;
                for step in 0..30 + steps {
                    if step == 30 {
                        cpu_start = cpu_time();
                    }
                    let started = std::time::Instant::now();
                    system.step(&common::particle_frame(), &floor);
                    let total = started.elapsed().as_secs_f64();
                    if step >= 30 {
                        let times = system.last_phase_times();
                        phases.push([times.emit_and_sort, times.pairs, times.integrate, total].map(|s| s * 1e3));
                    }
                    if verbose && (step + 1) % 100 == 0 {
                        let now = cpu_time();
                        eprintln!("steps {:5}: {:.2} ms CPU per step", step + 1, (now - last) * 1e3 / 100.0);
                        last = now;
                    }
                }
                cpu_start
            });
            let cpu_per_step = (cpu_time() - cpu_start) * 1e3 / steps.max(1) as f64;
            system.hash_state(&mut hasher);
            println!("alive {} hash {:016x}", system.front().len(), hasher.finish());
            let stats = system.last_stats();
            let column = |index: usize| {
                let mut values: Vec<f64> = phases.iter().map(|phase| phase[index]).collect();
                values.sort_by(f64::total_cmp);
                (values.first().copied().unwrap_or(0.0), values.get(values.len() / 2).copied().unwrap_or(0.0))
            };
            let [sort, pairs, integrate, total] = [0, 1, 2, 3].map(column);
            println!(
                "median (min) ms: emit+sort {:.3} ({:.3}) pairs {:.3} ({:.3}) integrate {:.3} ({:.3}) | TOTAL {:.3} ({:.3}) | CPU {:.3} ms/step | contacts/particle {:.2}",
                sort.1,
                sort.0,
                pairs.1,
                pairs.0,
                integrate.1,
                integrate.0,
                total.1,
                total.0,
                cpu_per_step,
                stats.particle_contacts as f64 / stats.alive.max(1) as f64
            );
        }
        Some("mixed") => {
            // The check's mixed-radii case (radii 0.05-60, a concentrated emitter), timed.
            let frames: usize = arg(&args, 2, "frames");
            let started = std::time::Instant::now();
            let report = sprig_runtime::check::cases::particles::mixed_radii(
                &sprig_runtime::sim::particles::ParticleSettings::default(),
                [0.05, 60.0],
                3000.0,
                frames,
            );
            println!("{report}");
            println!("{frames} frames with brute-force checks in {:.2} s", started.elapsed().as_secs_f64());
            let mut system = common::mixed_radii_system(120);
            let mut times = Vec::new();
            for _ in 0..frames {
                system.step(&common::mixed_frame(), &sprig_runtime::sim::field::NoTerrain);
                times.push(system.last_phase_times().pairs * 1e3);
            }
            times.sort_by(f64::total_cmp);
            let stats = system.last_stats();
            println!(
                "alive {} contacts {} pair tests {} | pair phase median {:.3} ms",
                stats.alive,
                stats.particle_contacts,
                stats.pair_candidates,
                times[times.len() / 2]
            );
        }
        Some("silk") => {
            let SilkArgs { chains, substeps, steps, pool, .. } = SilkArgs::parse(&args);
            let (mut system, anchors) = common::silk_system(chains, substeps);
            pool.install(|| {
                for frame in 0..steps {
                    common::silk_step(&mut system, &anchors, frame);
                }
            });
            system.hash_state(&mut hasher);
            println!("hash {:016x}", hasher.finish());
        }
        Some("silk-plain") => {
            let SilkArgs { chains, substeps, steps, pool, .. } = SilkArgs::parse(&args);
            let (mut system, anchors) = common::plain_silk_system(chains, substeps);
            pool.install(|| {
                for frame in 0..steps {
                    common::plain_silk_step(&mut system, &anchors, frame);
                }
            });
            println!("tip {:?}", system.positions(0).last());
        }
        Some("silk-vs") => {
            // sprig's and the plain step's frames alternately, each timed: medians and minima.
            let SilkArgs { chains, substeps, threads, steps, pool } = SilkArgs::parse(&args);
            let (mut sprig, anchors) = common::silk_system(chains, substeps);
            let (mut plain, _) = common::plain_silk_system(chains, substeps);
            let (mut sprig_times, mut plain_times) = (Vec::new(), Vec::new());
            pool.install(|| {
                for frame in 0..steps {
                    let started = std::time::Instant::now();
                    common::silk_step(&mut sprig, &anchors, frame);
                    let middle = std::time::Instant::now();
                    common::plain_silk_step(&mut plain, &anchors, frame);
                    let done = std::time::Instant::now();
                    sprig_times.push((middle - started).as_secs_f64() * 1e3);
                    plain_times.push((done - middle).as_secs_f64() * 1e3);
                }
            });
            let gap = (0..chains)
                .flat_map(|chain| sprig.positions(chain).into_iter().zip(plain.positions(chain)))
                .map(|(a, b)| a.distance(b))
                .fold(0.0, f64::max);
            let summary = |times: &mut Vec<f64>| {
                times.sort_by(f64::total_cmp);
                (times[times.len() / 2], times[0])
            };
            let ((sprig_median, sprig_min), (plain_median, plain_min)) =
                (summary(&mut sprig_times), summary(&mut plain_times));
            println!(
                "silk {chains} chains, {substeps} substeps, {threads} threads, {steps} frames: sprig median {sprig_median:.3} (min {sprig_min:.3}) ms, plain median {plain_median:.3} (min {plain_min:.3}) ms, ratio of medians {:.3}, of minima {:.3}; largest gap {gap:.1e} m",
                sprig_median / plain_median,
                sprig_min / plain_min
            );
        }
        _ => panic!(
            "usage: sim_steps particles dense|sparse COUNT THREADS STEPS | mixed FRAMES | silk|silk-plain|silk-vs CHAINS SUBSTEPS THREADS STEPS"
        ),
    }
}
