//! Steps the benchmark's garden a given number of times, for instruction counts that the machine's
//! load cannot blur: `valgrind --tool=callgrind target/release/examples/plants_profile 200 100`
//! against `... 200 0` gives the cost of 100 steps of 200 plants of 50 segments.

use std::sync::Arc;

use glam::Vec2;
use sprig_runtime::sim::plant::{ChainSpec, PlantModel};
use sprig_runtime::sim::terrain::{DistanceField, Terrain};
use sprig_runtime::sim::{Environment, WindField};
use sprig_runtime::world::{World, WorldSettings};

fn main() {
    let mut arguments = std::env::args().skip(1).map(|a| a.parse::<usize>().unwrap_or(0));
    let plants = arguments.next().unwrap_or(200).max(1);
    let steps = arguments.next().unwrap_or(100);
    let ground = 200.0f32;
    let (width, height) = (2048u32, 256u32);
    let distances = (0..width * height).map(|k| ((k / width) as f32 + 0.5 - ground).clamp(-8.0, 8.0)).collect();
    let Some(field) = DistanceField::from_distances(width, height, distances) else { return };
    let spec = ChainSpec {
        count: 50,
        length: 60.0,
        mass: 0.5,
        root_stiffness: 4e4,
        tip_stiffness: 40.0,
        zeta: 0.3,
        curl: 0.01,
        thickness: 3.0,
    };
    let spacing = 2000.0 / plants as f32;
    let models = (0..plants)
        .map(|k| {
            Arc::new(PlantModel::chain(
                "p",
                Vec2::new(20.0 + spacing * k as f32, ground),
                -1.5 + 0.001 * k as f32,
                &spec,
            ))
        })
        .collect();
    let environment = Environment {
        gravity: Vec2::new(0.0, 98.1),
        wind: Some(WindField { velocity: Vec2::new(30.0, 0.0), gust: 0.7, gust_period: 2.5, drag: 0.8 }),
    };
    let mut world = World::new(WorldSettings::default(), environment)
        .with_terrain(Terrain::new(field, 1.0, Vec2::ZERO))
        .with_plants(models);
    for _ in 0..120 + steps {
        world.step();
    }
    println!("{:016x}", world.state_hash());
}
