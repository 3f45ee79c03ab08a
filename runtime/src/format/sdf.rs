//! The signed distance field sidecar: the JSON file written beside every field output
//! (`terrain.dds` gets `terrain.dds.json`), which tells a reader how to decode the texels.
//!
//! Sign and edge convention (the same in the CLI, the README and here): the edge lies halfway between
//! the centres of pixels of different classes. An inside pixel stores its Euclidean distance to the
//! nearest outside pixel centre minus 0.5; an outside pixel stores minus (its distance to the
//! nearest inside pixel centre minus 0.5). Positive inside, in pixels of the stored level. Beyond the
//! image border counts as outside.

use serde::{Deserialize, Serialize};

use super::ContentHash;

/// The `format` tag of an SDF sidecar.
pub const SDF_SIDECAR_FORMAT: &str = "sprig-sdf";
/// Bumped whenever the meaning or layout of the sidecar or its payload changes.
pub const SDF_SIDECAR_VERSION: u32 = 3;

/// The 8-bit encoding, as text for humans; [`encode_a8`] and [`decode_a8`] are its definition.
pub const A8_ENCODE_FORMULA: &str = "byte = clamp(floor(127.5 + 127.5 * d / spread + 0.5), 0, 255)";
pub const A8_DECODE_FORMULA: &str = "d = (byte - 127.5) * spread / 127.5";
/// How the mip levels of an A8 payload are encoded, as text for readers without this crate.
pub const LEVEL_SPREAD_RULE: &str = "mip level k (level 0 = full size) holds distances in its own pixels \
(level-0 pixels / 2^k) and is encoded with spread_k = spread / 2^k, listed in level_spreads: decode level k with \
d_k = (byte - 127.5) * spread_k / 127.5; d_k * 2^k is the distance in level-0 pixels, so every level's bytes \
encode the same level-0 distance scale";
pub const SIGN_CONVENTION: &str = "positive inside, negative outside, in pixels of the stored level; \
the edge lies halfway between the centres of pixels of different classes; beyond the image border is outside";

/// Which file holds the texels and how they are stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SdfPayload {
    /// 32-bit little-endian Portable Float Map, rows bottom to top (lossless distances).
    PfmF32,
    /// 8-bit grayscale TGA holding the A8 encoding, top row first.
    TgaL8,
    /// DDS with a legacy header (`DDPF_ALPHA`, 8 bits), A8 encoding.
    DdsA8,
    /// DDS with a DX10 header, `DXGI_FORMAT_A8_UNORM` (65), A8 encoding.
    DdsA8Dx10,
    /// DDS with a DX10 header, `DXGI_FORMAT_R32_FLOAT` (41): lossless distances for the runtime's
    /// float-against-A8 comparison.
    DdsR32F,
}

impl SdfPayload {
    /// True when the texels hold the A8 encoding rather than raw distances.
    pub fn is_quantised(self) -> bool {
        matches!(self, Self::TgaL8 | Self::DdsA8 | Self::DdsA8Dx10)
    }
}

/// How the distances were computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SdfMethod {
    DeadReckoning,
    Exact,
    BruteForce,
}

/// The source channel the coverage was read from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum SdfChannel {
    Alpha,
    /// Rec. 709 luma.
    Luma,
    /// Rec. 601 luma.
    Luma601,
    Red,
    Green,
    Blue,
}

/// The sidecar itself.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SdfSidecar {
    /// Always [`SDF_SIDECAR_FORMAT`].
    pub format: String,
    /// Always [`SDF_SIDECAR_VERSION`] for files this crate writes or accepts.
    pub format_version: u32,
    /// File name of the payload, relative to the sidecar's folder.
    pub file: String,
    pub payload: SdfPayload,
    /// Size of level 0 in texels.
    pub width: u32,
    pub height: u32,
    /// Size of the mask the field was computed from (differs when the field was resampled).
    pub source_width: u32,
    pub source_height: u32,
    /// Output pixels per source pixel along x and y (1 unless resampled).
    pub scale: [f64; 2],
    /// Distance in level-0 output pixels that maps to the ends of the 8-bit range.
    pub spread: f32,
    pub encode: String,
    pub decode: String,
    pub sign_convention: String,
    pub method: SdfMethod,
    /// True when edge positions came from the mask's coverage (`--subpixel`).
    pub subpixel: bool,
    /// Channel of the source read as coverage, and the coverage at or above which a pixel is
    /// inside (always 0.5 with `subpixel`).
    pub channel: SdfChannel,
    /// How coverage was computed from the source's stored values (the luma weights, for luma).
    pub coverage: String,
    pub threshold: f32,
    /// Value stored everywhere (in level-0 pixels) when the mask has no inside pixel: minus the
    /// source's width plus height, rescaled like every distance. A full mask needs no special
    /// case: the outside beyond the border bounds every distance.
    pub empty_mask_value: f32,
    /// Hash of the source image's bytes.
    pub source_hash: ContentHash,
    /// Number of mip levels in the payload (1 = level 0 only). Each level is a field for its own
    /// resolution, sampled from the source-resolution field at the level's texel centres, with
    /// distances in that level's pixels (level-0 pixels / 2^level); A8 levels use
    /// [`level_spread`], so every level's bytes encode the same level-0 distance scale and
    /// trilinear filtering between levels stays consistent.
    pub mip_count: u32,
    /// The spread each stored level is encoded with, in that level's pixels: `spread / 2^k` for
    /// level k ([`level_spread`]), one entry per level.
    pub level_spreads: Vec<f32>,
    /// [`LEVEL_SPREAD_RULE`].
    pub level_spread_rule: String,
}

/// Encodes a signed distance (level pixels) into the A8 byte. NaN maps to the edge value 128 so a
/// bad input can never produce an undefined byte; the pipeline refuses NaN long before this.
pub fn encode_a8(distance: f32, spread: f32) -> u8 {
    let code = (127.5 + 127.5 * distance / spread + 0.5).floor();
    if code.is_nan() { 128 } else { code.clamp(0.0, 255.0) as u8 }
}

/// Decodes an A8 byte into a signed distance in level pixels.
pub fn decode_a8(byte: u8, spread: f32) -> f32 {
    (f32::from(byte) - 127.5) * spread / 127.5
}

/// The size of one A8 quantisation step in level pixels.
pub fn a8_step(spread: f32) -> f32 {
    2.0 * spread / 255.0
}

/// Spread of mip level `level` in that level's pixels, given the level-0 spread: a level half the
/// size measures distances in pixels twice as large.
pub fn level_spread(spread: f32, level: u32) -> f32 {
    spread / (1u64 << level.min(63)) as f32
}

/// Size of mip level `level` of a `width` x `height` texture.
pub fn level_size(width: u32, height: u32, level: u32) -> (u32, u32) {
    ((width >> level).max(1), (height >> level).max(1))
}

/// Number of levels in a full chain down to 1x1.
pub fn full_mip_count(width: u32, height: u32) -> u32 {
    32 - width.max(height).max(1).leading_zeros()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a8_round_trip_is_within_half_a_step() {
        let spread = 8.0;
        for i in -2000..=2000 {
            let distance = i as f32 * 0.004;
            let decoded = decode_a8(encode_a8(distance, spread), spread);
            assert!((decoded - distance).abs() <= a8_step(spread) / 2.0 + 1e-5, "{distance} -> {decoded}");
        }
    }

    #[test]
    fn a8_rounds_rather_than_truncates() {
        // 127.5 + 127.5 * d / 8 = 200.9 must become 201, not 200.
        let distance = (200.9 - 127.5) * 8.0 / 127.5;
        assert_eq!(encode_a8(distance, 8.0), 201);
        assert_eq!(encode_a8(0.0, 8.0), 128);
        assert_eq!(encode_a8(-1e9, 8.0), 0);
        assert_eq!(encode_a8(1e9, 8.0), 255);
        assert_eq!(encode_a8(f32::NAN, 8.0), 128);
    }

    #[test]
    fn full_mip_chain_counts_levels_to_one_by_one() {
        assert_eq!(full_mip_count(1, 1), 1);
        assert_eq!(full_mip_count(16, 8), 5);
        assert_eq!(full_mip_count(100, 60), 7);
        assert_eq!(level_size(100, 60, 6), (1, 1));
    }
}
