//! Runs one transform on one standard mask a few times and prints the CPU time per pixel: a
//! development tool for `valgrind --tool=callgrind` and for quick checks on a busy machine
//! (`cargo run --release --example sdf_time -- dead-reckoning circle 4096 5`). Benchmarks that
//! are reported live in `benches/sdf.rs`.

use std::time::Instant;

use sprig::sdf::shapes::Shape;
use sprig::sdf::{Method, signed_field};

fn main() {
    let arguments: Vec<String> = std::env::args().skip(1).collect();
    let method = match arguments.first().map(String::as_str) {
        Some("exact") => Method::Exact,
        _ => Method::DeadReckoning,
    };
    let shape = Shape::ALL
        .into_iter()
        .find(|shape| Some(shape.name()) == arguments.get(1).map(String::as_str))
        .unwrap_or(Shape::Circle);
    let size: usize = arguments.get(2).and_then(|text| text.parse().ok()).unwrap_or(1024);
    let runs: usize = arguments.get(3).and_then(|text| text.parse().ok()).unwrap_or(5);
    let mask = shape.mask(size);
    let mut wall = Vec::new();
    for _ in 0..runs {
        let started = Instant::now();
        let field = signed_field(&mask, method);
        wall.push(started.elapsed().as_secs_f64());
        std::hint::black_box(field);
    }
    wall.sort_by(f64::total_cmp);
    let median = wall[wall.len() / 2];
    println!(
        "{} {} {size}: median {:.2} ms, {:.2} ns/px (min {:.2} ms)",
        method.name(),
        shape.name(),
        median * 1e3,
        median * 1e9 / (size * size) as f64,
        wall[0] * 1e3
    );
}
