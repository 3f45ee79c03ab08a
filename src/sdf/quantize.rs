//! The 8-bit encoding of a field (`byte = clamp(floor(127.5 + 127.5 d / spread + 0.5), 0, 255)`,
//! defined once in [`sprig_runtime::format::sdf::encode_a8`]) applied to whole fields.

use rayon::prelude::*;
use sprig_runtime::format::sdf::decode_a8;

use super::Field;

/// Encodes every texel; `spread` is in the field's own pixels.
pub fn encode_field(field: &Field, spread: f32) -> Vec<u8> {
    const CHUNK: usize = 1 << 16;
    let mut bytes = vec![0u8; field.values.len()];
    bytes.par_chunks_mut(CHUNK).zip(field.values.par_chunks(CHUNK)).for_each(|(bytes, values)| {
        for (byte, &distance) in bytes.iter_mut().zip(values) {
            *byte = encode(distance, spread);
        }
    });
    bytes
}

/// [`sprig_runtime::format::sdf::encode_a8`] without its call to the library's `floor` (SSE2 has no rounding instruction, so
/// `floor` is a function call per texel): the same code, then a saturating cast, which truncates
/// toward zero and clamps to 0..=255. For every code that is `clamp(floor(code), 0, 255)`:
/// codes below 0 become 0 either way. The same bytes for every `f32` (tested below).
#[inline]
fn encode(distance: f32, spread: f32) -> u8 {
    let code = 127.5 + 127.5 * distance / spread + 0.5;
    if code.is_nan() { 128 } else { code as u8 }
}

/// Decodes bytes back into a field (what a shader sees).
pub fn decode_field(width: usize, height: usize, bytes: &[u8], spread: f32) -> Field {
    Field { width, height, values: bytes.iter().map(|&byte| decode_a8(byte, spread)).collect() }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sprig_runtime::format::sdf::encode_a8;

    #[test]
    fn the_inline_encoding_gives_the_bytes_of_the_runtime_definition_for_every_kind_of_float() {
        let mut random = sprig_runtime::sim::rng::SplitMix64::new(0x5eed_00a8);
        let specials = [0.0, -0.0, f32::INFINITY, f32::NEG_INFINITY, f32::NAN, f32::MIN_POSITIVE, f32::MAX, f32::MIN];
        for spread in [0.5, 1.0, 3.0, 8.0, 8.0 / 1024.0, 64.0] {
            let check = |distance: f32| {
                assert_eq!(encode(distance, spread), encode_a8(distance, spread), "{distance} at spread {spread}");
            };
            specials.iter().for_each(|&distance| check(distance));
            // Around every code boundary, and random bit patterns of every magnitude.
            for code in -3..=260 {
                let boundary = (code as f32 - 128.0) * spread / 127.5;
                let mut below = boundary;
                let mut above = boundary;
                for _ in 0..8 {
                    check(below);
                    check(above);
                    below = below.next_down();
                    above = above.next_up();
                }
            }
            for _ in 0..200_000 {
                check(f32::from_bits(random.next_u64() as u32));
                check((random.next_u64() % 4_000_000) as f32 * 1e-5 - 20.0);
            }
        }
    }

    #[test]
    fn quantisation_round_trip_is_within_half_a_code_inside_the_band() {
        let spread = 8.0;
        let values: Vec<f32> = (-4000..=4000).map(|i| i as f32 * 0.002137).collect();
        let field = Field { width: values.len(), height: 1, values };
        let decoded = decode_field(field.width, 1, &encode_field(&field, spread), spread);
        let half_code = sprig_runtime::format::sdf::a8_step(spread) / 2.0;
        for (&original, &round_trip) in field.values.iter().zip(&decoded.values) {
            if original.abs() <= spread {
                assert!((original - round_trip).abs() <= half_code + 1e-5, "{original} -> {round_trip}");
            } else {
                assert_eq!(round_trip.abs(), spread, "outside the band saturates at the spread");
            }
        }
    }
}
