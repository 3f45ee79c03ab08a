//! The particle step computes bit for bit what it computed before its state was packed into
//! records (it was twelve arrays, one per field): the state hashes of the benchmark workloads
//! after some frames were recorded with that layout (commit ceaa7be) and must not change, at one
//! and at two threads, for the sort and gather on one grid, the size classes and the multi-cell
//! binning.

#[path = "../benches/common/mod.rs"]
mod common;

use std::hash::Hasher;

use sprig_runtime::sim::StateHasher;
use sprig_runtime::sim::field::NoTerrain;
use sprig_runtime::sim::particles::{Binning, ParticleSystem};

/// The world's state hasher (FNV-1a) behind the `std::hash::Hasher` the system feeds.
struct Fnv(StateHasher);

impl Hasher for Fnv {
    fn finish(&self) -> u64 {
        self.0.finish()
    }

    fn write(&mut self, bytes: &[u8]) {
        self.0.write_bytes(bytes);
    }
}

fn hash(system: &ParticleSystem) -> u64 {
    let mut hasher = Fnv(StateHasher::default());
    system.hash_state(&mut hasher);
    hasher.finish()
}

/// The state hash of `workload` after `frames` frames on `threads` threads.
fn hash_after(workload: &str, threads: usize, frames: usize) -> u64 {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("thread pool");
    pool.install(|| match workload {
        "mixed" => {
            let mut system = common::mixed_radii_system(0);
            for _ in 0..frames {
                system.step(&common::mixed_frame(), &NoTerrain);
            }
            hash(&system)
        }
        _ => {
            let (count, fraction, binning) = match workload {
                "sparse" => (20_000, common::SPARSE, Binning::SortGather),
                "dense" => (10_000, common::DENSE, Binning::SortGather),
                _ => (3_000, common::DENSE, Binning::MultiCell),
            };
            let (mut system, floor) = common::particle_system(count, fraction, binning);
            for _ in 0..frames {
                system.step(&common::particle_frame(), &floor);
            }
            hash(&system)
        }
    })
}

#[test]
fn the_packed_step_reproduces_the_twelve_array_steps_state_hashes() {
    let recorded = [
        ("sparse", 40, 0x78a6_8c62_5e84_15d4_u64),
        ("dense", 40, 0x87ee_5cf9_4148_ca86),
        ("multi-cell", 40, 0xa902_a4e5_9095_48fe),
        ("mixed", 60, 0x29ce_e7b3_e9b4_475a),
    ];
    let mut found = Vec::new();
    for (workload, frames, expected) in recorded {
        for threads in [1, 2] {
            found.push((workload, threads, hash_after(workload, threads, frames), expected));
        }
    }
    let wrong: Vec<String> = found
        .iter()
        .filter(|(_, _, hash, expected)| hash != expected)
        .map(|(workload, threads, hash, expected)| {
            format!("{workload} on {threads} threads: {hash:#018x}, recorded {expected:#018x}")
        })
        .collect();
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
}
