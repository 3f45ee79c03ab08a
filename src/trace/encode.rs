//! The bytes of the stage's files: pretty JSON ending in a newline, and uncompressed TGA.

use std::io::Cursor;

use anyhow::Result;
use serde::Serialize;

/// Pretty JSON with a final newline (deterministic for the same value).
pub(super) fn json_bytes<T: Serialize>(value: &T) -> Result<Vec<u8>> {
    let mut bytes = serde_json::to_vec_pretty(value)?;
    bytes.push(b'\n');
    Ok(bytes)
}

/// An uncompressed 32-bit TGA, top row first.
pub fn encode_tga_rgba(width: usize, height: usize, rgba: &[u8]) -> Result<Vec<u8>> {
    let mut bytes = Vec::new();
    image::codecs::tga::TgaEncoder::new(Cursor::new(&mut bytes)).disable_rle().encode(
        rgba,
        width as u32,
        height as u32,
        image::ExtendedColorType::Rgba8,
    )?;
    Ok(bytes)
}
