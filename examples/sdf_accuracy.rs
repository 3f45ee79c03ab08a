//! Dead reckoning against the exact transform on the standard masks: max and mean error and the
//! 8-bit codes that differ in the band (spread 8). A development tool; `sprig sdf-report` is the
//! reported measurement.

use sprig::sdf::shapes::Shape;
use sprig::sdf::{dead_reckoning, exact};
use sprig_runtime::format::sdf::encode_a8;

fn main() {
    let size: usize = std::env::args().nth(1).and_then(|text| text.parse().ok()).unwrap_or(1024);
    for shape in Shape::ALL {
        let mask = shape.mask(size);
        let reference = exact::signed_field(&mask);
        let approximate = dead_reckoning::signed_field(&mask);
        let (mut max, mut sum, mut codes, mut band_max) = (0.0f32, 0.0f64, 0usize, 0.0f32);
        for (&a, &b) in approximate.values.iter().zip(&reference.values) {
            let error = (a - b).abs();
            max = max.max(error);
            sum += f64::from(error);
            if b.abs() <= 8.0 {
                band_max = band_max.max(error);
                codes += usize::from(encode_a8(a, 8.0) != encode_a8(b, 8.0));
            }
        }
        println!(
            "{:10} {size}: max {max:.4} px, mean {:.6} px, band max {band_max:.4} px, band codes differing {codes}",
            shape.name(),
            sum / reference.values.len() as f64
        );
    }
}
