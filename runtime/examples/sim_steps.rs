//! Runs a benchmark workload for a number of steps and prints its state hash: the program that
//! callgrind counts instructions of (repeatable where wall time on a shared machine is not).
//!
//! ```sh
//! cargo build --release -p sprig-runtime --example sim_steps
//! valgrind --tool=callgrind --toggle-collect='*ParticleSystem*step*' \
//!     target/release/examples/sim_steps particles dense 50000 1 10
//! ```
//! Arguments: `particles dense|sparse COUNT THREADS STEPS` or `silk CHAINS SUBSTEPS THREADS STEPS`.

#[path = "../benches/common/mod.rs"]
mod common;

use std::hash::Hasher;

fn arg<T: std::str::FromStr>(args: &[String], index: usize, what: &str) -> T {
    args.get(index).and_then(|value| value.parse().ok()).unwrap_or_else(|| panic!("argument {index}: {what}"))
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
            pool.install(|| {
                let mut last = cpu_time();
                for step in 0..30 + steps {
                    system.step(&common::particle_frame(), &floor);
                    if verbose && (step + 1) % 100 == 0 {
                        let now = cpu_time();
                        eprintln!("steps {:5}: {:.2} ms CPU per step", step + 1, (now - last) * 1e3 / 100.0);
                        last = now;
                    }
                }
            });
            system.hash_state(&mut hasher);
            println!("alive {} hash {:016x}", system.front().len(), hasher.finish());
        }
        Some("silk") => {
            let chains: usize = arg(&args, 2, "chain count");
            let substeps: u32 = arg(&args, 3, "substeps");
            let threads: usize = arg(&args, 4, "threads");
            let steps: u32 = arg(&args, 5, "steps");
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("thread pool");
            let (mut system, anchors) = common::silk_system(chains, substeps);
            pool.install(|| {
                for frame in 0..steps {
                    common::silk_step(&mut system, &anchors, frame);
                }
            });
            system.hash_state(&mut hasher);
            println!("hash {:016x}", hasher.finish());
        }
        _ => panic!("usage: sim_steps particles dense|sparse COUNT THREADS STEPS | silk CHAINS SUBSTEPS THREADS STEPS"),
    }
}
