//! Where the coverage-aware transform is farthest from the true edge on the silhouette (a
//! development tool).
fn main() {
    let size: usize = std::env::args().nth(1).and_then(|t| t.parse().ok()).unwrap_or(256);
    let shape = sprig::sdf::shapes::antialiased_silhouette(size, 8, 8);
    let field = sprig::sdf::subpixel::signed_field(&shape.coverage);
    let mut worst: Vec<(f32, usize)> = field
        .values
        .iter()
        .zip(&shape.true_distance)
        .enumerate()
        .filter(|(_, (_, t))| t.abs() <= 8.0)
        .map(|(i, (v, t))| ((v - t).abs(), i))
        .collect();
    worst.sort_by(|a, b| b.0.total_cmp(&a.0));
    for &(error, i) in &worst[..12] {
        let (x, y) = (i % size, i / size);
        println!(
            "({x},{y}) err {error:.3} got {:.3} true {:.3} cov {:.3}",
            field.values[i], shape.true_distance[i], shape.coverage.values[i]
        );
    }
    let over = worst.iter().filter(|(e, _)| *e > 0.5).count();
    println!("{over} pixels over 0.5 of {}", worst.len());
}
