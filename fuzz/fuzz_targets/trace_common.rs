//! What the trace targets share: a small painting with a branch in alpha, traced with the bytes
//! as its hand trace (the whole stage, so the work bounds are what is fuzzed).

use std::sync::OnceLock;

use sprig::trace::{PartInput, Source, TraceSettings, encode_tga_rgba, trace_part};

pub const WIDTH: usize = 64;
pub const HEIGHT: usize = 48;

/// A 64x48 painting: a soft horizontal bar of coverage with a gradient colour.
fn painting() -> Vec<u8> {
    let mut rgba = Vec::with_capacity(WIDTH * HEIGHT * 4);
    for y in 0..HEIGHT {
        for x in 0..WIDTH {
            let distance = (y as f64 - HEIGHT as f64 / 2.0).abs();
            let alpha = (1.0 - (distance - 4.0).clamp(0.0, 1.0)) * 255.0;
            rgba.extend_from_slice(&[(x * 4) as u8, 120, (y * 5) as u8, alpha as u8]);
        }
    }
    encode_tga_rgba(WIDTH, HEIGHT, &rgba).expect("painting")
}

/// Traces the painting with `bytes` as the hand trace `name` (its extension picks the format).
pub fn trace(name: &str, bytes: &[u8]) {
    static PAINTING: OnceLock<Vec<u8>> = OnceLock::new();
    let painting = PAINTING.get_or_init(painting);
    let input = PartInput {
        name: "fuzz",
        painting: Source { name: "fuzz.tga", bytes: painting },
        trace: Some(Source { name, bytes }),
        depth: None,
        preview: false,
    };
    let _ = trace_part(&input, &TraceSettings::default());
}
