//! The 8-bit encoding of a field (`byte = clamp(floor(127.5 + 127.5 d / spread + 0.5), 0, 255)`,
//! defined once in [`sprig_runtime::format::sdf::encode_a8`]) applied to whole fields.

use rayon::prelude::*;
use sprig_runtime::format::sdf::{decode_a8, encode_a8};

use super::Field;

/// Encodes every texel; `spread` is in the field's own pixels.
pub fn encode_field(field: &Field, spread: f32) -> Vec<u8> {
    field.values.par_iter().map(|&distance| encode_a8(distance, spread)).collect()
}

/// Decodes bytes back into a field (what a shader sees).
pub fn decode_field(width: usize, height: usize, bytes: &[u8], spread: f32) -> Field {
    Field { width, height, values: bytes.iter().map(|&byte| decode_a8(byte, spread)).collect() }
}

#[cfg(test)]
mod tests {
    use super::*;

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
