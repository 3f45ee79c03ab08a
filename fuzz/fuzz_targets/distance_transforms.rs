//! The distance transforms on small arbitrary masks: the exact transform equals the brute-force
//! reference, and dead reckoning stays within its documented 0.1 px of the exact one.
#![no_main]

use libfuzzer_sys::fuzz_target;
use sprig::mask::Mask;
use sprig::sdf::{dead_reckoning, exact, reference::signed_field_reference};

fuzz_target!(|bytes: &[u8]| {
    let [width, height, bits @ ..] = bytes else { return };
    let (width, height) = (usize::from(width % 24) + 1, usize::from(height % 24) + 1);
    let mask = Mask::from_fn(width, height, |x, y| {
        let index = y * width + x;
        bits.get(index / 8).is_some_and(|byte| byte >> (index % 8) & 1 == 1)
    });
    let exact_field = exact::signed_field(&mask);
    let brute_force = signed_field_reference(&mask);
    let approximate = dead_reckoning::signed_field(&mask);
    for ((&a, &e), &b) in approximate.values.iter().zip(&exact_field.values).zip(&brute_force.values) {
        assert!((e - b).abs() <= 1e-4, "exact {e} vs brute force {b} on {width}x{height}");
        assert!((a - e).abs() <= 0.1, "dead reckoning {a} vs exact {e} on {width}x{height}");
    }
});
