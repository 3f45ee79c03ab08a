//! Steps the benchmark's garden a given number of times, for instruction counts that the machine's
//! load cannot blur: `valgrind --tool=callgrind target/release/examples/plants_profile 200 100`
//! against `... 200 0` gives the cost of 100 steps of 200 plants of 50 segments.

#[path = "../benches/common/mod.rs"]
mod common;

fn main() {
    let mut arguments = std::env::args().skip(1).map(|a| a.parse::<usize>().unwrap_or(0));
    let plants = arguments.next().unwrap_or(200).max(1);
    let steps = arguments.next().unwrap_or(100);
    let mut world = common::plant_garden(plants);
    for _ in 0..steps {
        world.step();
    }
    println!("{:016x}", world.state_hash());
}
