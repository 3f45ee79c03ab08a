//! The 8-bit encoding of a field (`byte = clamp(floor(127.5 + 127.5 d / spread + 0.5), 0, 255)`,
//! defined once in [`sprig_runtime::format::sdf::encode_a8`]) applied to whole fields.

use rayon::prelude::*;
use sprig_runtime::format::sdf::decode_a8;

use super::Field;
use super::lanes::Vectors;

/// Encodes every texel; `spread` is in the field's own pixels.
pub fn encode_field(field: &Field, spread: f32) -> Vec<u8> {
    const CHUNK: usize = 1 << 16;
    let vectors = Vectors::best();
    let mut bytes = vec![0u8; field.values.len()];
    bytes.par_chunks_mut(CHUNK).zip(field.values.par_chunks(CHUNK)).for_each(|(bytes, values)| {
        encode_chunk(bytes, values, spread, vectors);
    });
    bytes
}

/// Encodes `values` into `bytes` (of the same length) on this thread: for callers that hand
/// over a field row by row.
pub fn encode_into(bytes: &mut [u8], values: &[f32], spread: f32) {
    assert_eq!(bytes.len(), values.len(), "one byte per value");
    encode_chunk(bytes, values, spread, Vectors::best());
}

#[allow(unsafe_code)]
fn encode_chunk(bytes: &mut [u8], values: &[f32], spread: f32, vectors: Vectors) {
    #[cfg(target_arch = "x86_64")]
    if vectors == Vectors::Avx2 {
        // SAFETY: `Vectors::best` gives AVX2 only on a CPU that has it.
        return unsafe { encode_chunk_avx2(bytes, values, spread) };
    }
    let _ = vectors;
    encode_chunk_lanes(bytes, values, spread);
}

/// [`encode_chunk_lanes`] in 256-bit steps.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn encode_chunk_avx2(bytes: &mut [u8], values: &[f32], spread: f32) {
    for (byte, &distance) in bytes.iter_mut().zip(values) {
        *byte = encode_by_floor(distance, spread);
    }
}

fn encode_chunk_lanes(bytes: &mut [u8], values: &[f32], spread: f32) {
    for (byte, &distance) in bytes.iter_mut().zip(values) {
        *byte = encode(distance, spread);
    }
}

/// [`encode`] for targets with a rounding instruction (SSE4.1 and later), in a form that
/// vectorises: the clamped code rounded down, then its integer read from the low mantissa bits
/// of `2^23 + code` (exact for 0..=255), instead of a saturating float-to-integer cast.
#[inline(always)]
fn encode_by_floor(distance: f32, spread: f32) -> u8 {
    let code = 127.5 + 127.5 * distance / spread + 0.5;
    let clamped = if code > 0.0 { if code < 255.0 { code } else { 255.0 } } else { 0.0 };
    let byte = (clamped.floor() + 8_388_608.0).to_bits() as u8;
    if code.is_nan() { 128 } else { byte }
}

/// [`sprig_runtime::format::sdf::encode_a8`] without its call to the library's `floor` (SSE2 has
/// no rounding instruction, so `floor` is a function call per texel): the same code, then a
/// saturating cast, which truncates toward zero and clamps to 0..=255. For every code that is
/// `clamp(floor(code), 0, 255)`: codes below 0 become 0 either way. The same bytes for every
/// `f32` (tested below).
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
    fn both_vector_paths_give_the_bytes_of_the_runtime_definition() {
        let mut random = sprig_runtime::sim::rng::SplitMix64::new(0x5eed_00a9);
        // An odd count, so the vector loops have a tail; every kind of float, and the band.
        let values: Vec<f32> = (0..100_003)
            .map(|index| match index % 3 {
                0 => f32::from_bits(random.next_u64() as u32),
                1 => (random.next_u64() % 4_000_000) as f32 * 1e-5 - 20.0,
                _ => [0.0, -0.0, f32::INFINITY, f32::NEG_INFINITY, f32::NAN][index % 5],
            })
            .collect();
        let mut paths = vec![Vectors::Baseline];
        if Vectors::avx2_available() {
            paths.push(Vectors::Avx2);
        }
        for spread in [0.5, 8.0, 8.0 / 1024.0] {
            let want: Vec<u8> = values.iter().map(|&distance| encode_a8(distance, spread)).collect();
            for &vectors in &paths {
                let mut got = vec![0u8; values.len()];
                encode_chunk(&mut got, &values, spread, vectors);
                assert!(got == want, "{vectors:?} at spread {spread}");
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
