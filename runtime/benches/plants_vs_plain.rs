//! sprig's plant step against the plain one of `benches/common/plain_plant.rs` (which computes the
//! same thing: `tests/plain_references.rs`), step by step alternately in one process so that both
//! see the same machine load: the sample plants (every plant of the sample scenes, when a build
//! folder is there: `make assets`, or `SPRIG_BUILD_OUT=DIR`) and the generated forest of the
//! plant benchmarks (200 and 2,000 plants of 50 segments on ground, in a gusty wind that bends
//! them into it, and the large one again without its ground). Prints, per workload and thread count, the median and the fastest step of each
//! (wall time, and the process's CPU time), and the median of the per-step ratios sprig / plain.
//!
//! `cargo bench -p sprig-runtime --bench plants_vs_plain [-- STEPS]` (300 timed steps by default).

mod common;

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use common::plain_plant::PlainPlant;
use cpu_time::ProcessTime;
use glam::Vec2;
use rayon::prelude::*;
use sprig_runtime::load::{self, LoadOptions};
use sprig_runtime::sim::Environment;
use sprig_runtime::sim::plant::{Plant, PlantModel};
use sprig_runtime::sim::terrain::Terrain;
use sprig_runtime::world::{World, WorldSettings};

const H: f32 = 1.0 / 60.0;

/// Plants, their environment and ground.
struct Workload {
    name: String,
    models: Vec<Arc<PlantModel>>,
    environment: Environment,
    terrain: Option<Terrain>,
}

/// The plants of every sample scene in the build folder, fully grown where the scene plants them,
/// in the scene's own gravity, wind and terrain.
fn sample_workloads() -> Vec<Workload> {
    let folder = std::env::var_os("SPRIG_BUILD_OUT")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../build-out"));
    let Ok(entries) = std::fs::read_dir(folder.join("scenes")) else {
        println!("no sample scenes in {} (run `make assets`): timing the forest only", folder.display());
        return Vec::new();
    };
    let mut paths: Vec<PathBuf> = entries
        .filter_map(|entry| entry.ok().map(|entry| entry.path()))
        .filter(|path| path.to_string_lossy().ends_with(".scene.json"))
        .collect();
    paths.sort();
    let mut workloads = Vec::new();
    for path in paths {
        let scene = load::load_scene(&path, Some(&folder), LoadOptions::default()).expect("a sample scene");
        let world = World::from_scene(&scene, WorldSettings::default());
        let Some(plants) = &world.plants else { continue };
        let models = plants
            .plants
            .iter()
            .map(|plant| {
                let mut model = (*plant.model).clone();
                model.segments.iter_mut().for_each(|segment| segment.growth_start = f64::NEG_INFINITY);
                Arc::new(model)
            })
            .collect();
        workloads.push(Workload {
            name: format!("sample scene {}", scene.scene.name),
            models,
            environment: world.environment.clone(),
            terrain: world.terrain.clone(),
        });
    }
    workloads
}

fn forest(plants: usize) -> Workload {
    let spacing = 2000.0 / plants as f32;
    let models = (0..plants)
        .map(|k| {
            let root = Vec2::new(20.0 + spacing * k as f32, common::PLANT_GROUND);
            Arc::new(PlantModel::chain("p", root, -1.5 + 0.001 * k as f32, &common::plant_spec()))
        })
        .collect();
    Workload {
        name: format!("forest of {plants} x {}", common::PLANT_SEGMENTS),
        models,
        environment: common::plant_environment(),
        terrain: Some(common::plant_ground()),
    }
}

fn median(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}

/// Times one step of every plant, as wall and process CPU seconds.
fn timed(step: impl FnOnce()) -> (f64, f64) {
    let (wall, cpu) = (Instant::now(), ProcessTime::now());
    step();
    (wall.elapsed().as_secs_f64(), cpu.elapsed().as_secs_f64())
}

fn compare(workload: &Workload, threads: usize, steps: usize) {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("pool");
    let mut sprig: Vec<Plant> = workload.models.iter().map(|model| Plant::new(model.clone(), 0.0)).collect();
    let mut plain: Vec<PlainPlant> = workload.models.iter().map(|model| PlainPlant::new(model)).collect();
    let (environment, terrain) = (&workload.environment, workload.terrain.as_ref());
    let segments: usize = workload.models.iter().map(|model| model.segments.len()).sum();
    let mut step_sprig = |time: f64| {
        if threads == 1 {
            sprig.iter_mut().for_each(|plant| plant.step(H, time, environment, terrain));
        } else {
            sprig.par_iter_mut().for_each(|plant| plant.step(H, time, environment, terrain));
        }
    };
    let mut step_plain = |time: f64| {
        if threads == 1 {
            plain.iter_mut().for_each(|plant| plant.step(H, time, environment, terrain));
        } else {
            plain.par_iter_mut().for_each(|plant| plant.step(H, time, environment, terrain));
        }
    };
    let warm_up = common::PLANT_WARM_UP;
    let [mut sprig_wall, mut sprig_cpu, mut plain_wall, mut plain_cpu, mut wall_ratio, mut cpu_ratio] =
        std::array::from_fn(|_| Vec::with_capacity(steps));
    pool.install(|| {
        for n in 0..warm_up + steps {
            let time = n as f64 * f64::from(H);
            // Alternate which goes first, so that neither always follows the other's cache state.
            let ((sw, sc), (pw, pc)) = if n % 2 == 0 {
                let s = timed(|| step_sprig(time));
                (s, timed(|| step_plain(time)))
            } else {
                let p = timed(|| step_plain(time));
                (timed(|| step_sprig(time)), p)
            };
            if n >= warm_up {
                sprig_wall.push(sw);
                sprig_cpu.push(sc);
                plain_wall.push(pw);
                plain_cpu.push(pc);
                wall_ratio.push(sw / pw);
                cpu_ratio.push(sc / pc.max(1e-9));
            }
        }
    });
    let ms = |values: &mut Vec<f64>| {
        let fastest = values.iter().copied().fold(f64::INFINITY, f64::min);
        format!("{:.3} ms (fastest {:.3})", 1e3 * median(values), 1e3 * fastest)
    };
    println!(
        "{} ({segments} segments), {threads} thread(s), {steps} steps:\n  wall: sprig {}, plain {}, \
         sprig / plain per step median {:.3}\n  CPU:  sprig {}, plain {}, sprig / plain per step median {:.3}",
        workload.name,
        ms(&mut sprig_wall),
        ms(&mut plain_wall),
        median(&mut wall_ratio),
        ms(&mut sprig_cpu),
        ms(&mut plain_cpu),
        median(&mut cpu_ratio),
    );
}

fn main() {
    // `cargo bench` passes `--bench`; a number among the arguments is the step count.
    let steps = std::env::args().skip(1).find_map(|arg| arg.parse().ok()).unwrap_or(300);
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!("load average at the start: {}", load.split_whitespace().take(3).collect::<Vec<_>>().join(" "));
    let mut workloads = sample_workloads();
    // The large forest again in the air: the same joints without the terrain push-out.
    let mut floating = forest(2000);
    (floating.name, floating.terrain) = (format!("{} without ground", floating.name), None);
    workloads.extend([forest(200), forest(2000), floating]);
    for workload in &workloads {
        for threads in [1, 2] {
            compare(workload, threads, steps);
        }
    }
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!("load average at the end: {}", load.split_whitespace().take(3).collect::<Vec<_>>().join(" "));
}
