//! Portable Float Map: 32-bit little-endian, one channel ("Pf"), rows stored bottom to top as the
//! format defines; the lossless form of a field that every test and check compares.

use anyhow::Result;

use crate::error::input_error;

/// Encodes a row-major, top-row-first grayscale float image.
pub fn encode(width: usize, height: usize, values: &[f32]) -> Vec<u8> {
    let header = format!("Pf\n{width} {height}\n-1.0\n");
    let mut out = Vec::with_capacity(header.len() + values.len() * 4);
    out.extend_from_slice(header.as_bytes());
    for row in values.chunks_exact(width.max(1)).rev() {
        for value in row {
            out.extend_from_slice(&value.to_le_bytes());
        }
    }
    out
}

/// Decodes a one-channel PFM into (width, height, top-row-first values).
pub fn decode(bytes: &[u8]) -> Result<(usize, usize, Vec<f32>)> {
    let bad = |what: &str| input_error(format!("not a one-channel PFM file: {what}"));
    let mut fields = Vec::new();
    let mut position = 0;
    while fields.len() < 4 {
        while position < bytes.len() && bytes[position].is_ascii_whitespace() {
            position += 1;
        }
        let start = position;
        while position < bytes.len() && !bytes[position].is_ascii_whitespace() {
            position += 1;
        }
        if start == position {
            return Err(bad("truncated header"));
        }
        fields.push(std::str::from_utf8(&bytes[start..position]).map_err(|_| bad("header is not text"))?);
    }
    position += 1;
    if fields[0] != "Pf" {
        return Err(bad("magic is not Pf"));
    }
    let width: usize = fields[1].parse().map_err(|_| bad("bad width"))?;
    let height: usize = fields[2].parse().map_err(|_| bad("bad height"))?;
    let scale: f32 = fields[3].parse().map_err(|_| bad("bad scale"))?;
    let little_endian = scale < 0.0;
    let count = width.checked_mul(height).ok_or_else(|| bad("size overflows"))?;
    let data = bytes.get(position..).filter(|d| d.len() >= count * 4).ok_or_else(|| bad("truncated pixel data"))?;
    let mut values = vec![0.0f32; count];
    for (row_index, row) in data[..count * 4].chunks_exact((width * 4).max(1)).enumerate() {
        let target = height - 1 - row_index;
        for (x, sample) in row.chunks_exact(4).enumerate() {
            let raw = [sample[0], sample[1], sample[2], sample[3]];
            values[target * width + x] = if little_endian { f32::from_le_bytes(raw) } else { f32::from_be_bytes(raw) };
        }
    }
    Ok((width, height, values))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pfm_round_trips_and_stores_rows_bottom_to_top() {
        let values = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        let bytes = encode(3, 2, &values);
        let header = b"Pf\n3 2\n-1.0\n";
        assert_eq!(&bytes[..header.len()], header);
        // The first stored row is the bottom one: 4, 5, 6.
        assert_eq!(&bytes[header.len()..header.len() + 4], &4.0f32.to_le_bytes());
        assert_eq!(decode(&bytes).expect("decode"), (3, 2, values.to_vec()));
    }
}
