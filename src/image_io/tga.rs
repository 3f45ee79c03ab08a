//! A small TGA decoder for the valid flavours the `image` crate refuses or misreads; every other
//! TGA goes through `image`:
//! - colour-mapped images (types 1 and 9) whose descriptor declares alpha bits (Illustrator-era
//!   tools write an 8-bit index into a 24-bit palette with "8 alpha bits"; `image` refuses it with
//!   "Unknown(8)"): the palette's own entries give the colour, and alpha when they carry one;
//! - 15/16-bit truecolour (types 2 and 10) with alpha bits declared: per the TGA 2.0
//!   specification the top ("attribute") bit of each 16-bit ARGB1555 value is alpha, which `image`
//!   drops. Old writers declare the bit and leave it 0 everywhere; an all-zero attribute bit is
//!   read as opaque, with a note.
//!
//! 5-bit channels expand by bit replication (`v << 3 | v >> 2`, i.e. round(v * 255 / 31)), as
//! OpenImageIO does. Rows come out top first whatever the file's origin.

use image::{DynamicImage, RgbImage, RgbaImage};

/// The 18-byte header, as far as this decoder needs it.
#[derive(Debug, Clone, Copy)]
pub(super) struct Header {
    id_length: usize,
    colormap_type: u8,
    image_type: u8,
    colormap_first: usize,
    colormap_length: usize,
    colormap_bits: u8,
    pub(super) width: u32,
    pub(super) height: u32,
    pixel_depth: u8,
    alpha_bits: u8,
    right_to_left: bool,
    top_to_bottom: bool,
}

impl Header {
    pub(super) fn parse(bytes: &[u8]) -> Option<Self> {
        let b = bytes.get(..18)?;
        let u16_at = |i: usize| usize::from(u16::from_le_bytes([b[i], b[i + 1]]));
        Some(Self {
            id_length: usize::from(b[0]),
            colormap_type: b[1],
            image_type: b[2],
            colormap_first: u16_at(3),
            colormap_length: u16_at(5),
            colormap_bits: b[7],
            width: u16_at(12) as u32,
            height: u16_at(14) as u32,
            pixel_depth: b[16],
            alpha_bits: b[17] & 0x0F,
            right_to_left: b[17] & 0x10 != 0,
            top_to_bottom: b[17] & 0x20 != 0,
        })
    }

    /// True for the flavours this decoder reads instead of `image`.
    pub(super) fn is_own_flavour(&self) -> bool {
        let colour_mapped = matches!(self.image_type, 1 | 9) && self.colormap_type == 1;
        let truecolour16 = matches!(self.image_type, 2 | 10) && matches!(self.pixel_depth, 15 | 16);
        self.alpha_bits > 0 && (colour_mapped || truecolour16)
    }

    /// Where the pixels of an uncompressed 8-bit grayscale image (type 3, no colour map, no
    /// alpha bits, left to right) start; `None` for every other kind.
    pub(super) fn raw_gray8_pixels(&self) -> Option<usize> {
        let plain =
            self.image_type == 3 && self.colormap_type == 0 && self.colormap_length == 0 && self.pixel_depth == 8;
        (plain && self.alpha_bits == 0 && !self.right_to_left).then_some(18 + self.id_length)
    }

    pub(super) fn top_to_bottom(&self) -> bool {
        self.top_to_bottom
    }

    fn rle(&self) -> bool {
        self.image_type >= 9
    }
}

/// The decoded image and notes about how it was read (for the user, never fatal).
pub(super) struct Decoded {
    pub(super) image: DynamicImage,
    pub(super) notes: Vec<String>,
}

/// One pixel as read: RGBA, and whether the format had an alpha bit or channel for it.
type Pixel = [u8; 4];

fn expand5(value: u16) -> u8 {
    let v = (value & 31) as u8;
    (v << 3) | (v >> 2)
}

/// Reads one colour value of `bits` (15, 16, 24 or 32) from `bytes`; 16-bit values keep their
/// attribute bit in alpha (0 or 255).
fn colour(bytes: &[u8], bits: u8) -> Pixel {
    match bits {
        15 | 16 => {
            let v = u16::from_le_bytes([bytes[0], bytes[1]]);
            [expand5(v >> 10), expand5(v >> 5), expand5(v), if v & 0x8000 != 0 { 255 } else { 0 }]
        }
        24 => [bytes[2], bytes[1], bytes[0], 255],
        _ => [bytes[2], bytes[1], bytes[0], bytes[3]],
    }
}

/// Decodes a file whose header [`Header::is_own_flavour`] accepted. Errors say what is wrong
/// (the caller adds the file name).
pub(super) fn decode(bytes: &[u8], header: &Header) -> Result<Decoded, String> {
    let (width, height) = (header.width as usize, header.height as usize);
    let colour_mapped = matches!(header.image_type, 1 | 9);
    let mut cursor = 18 + header.id_length;
    // The palette, or none; an entry's bits say whether it has alpha.
    let (palette, entry_bits) = if header.colormap_type == 1 {
        let bits = header.colormap_bits;
        if !matches!(bits, 15 | 16 | 24 | 32) {
            return Err(format!("colour map entries of {bits} bits are not valid (15, 16, 24 or 32)"));
        }
        let entry = usize::from(bits).div_ceil(8);
        let size = entry * header.colormap_length;
        let table = bytes.get(cursor..cursor + size).ok_or("the colour map is truncated")?;
        cursor += size;
        (table.chunks_exact(entry).map(|e| colour(e, bits)).collect::<Vec<Pixel>>(), bits)
    } else {
        (Vec::new(), 0)
    };
    let (pixel_bytes, value_bits) = if colour_mapped {
        match header.pixel_depth {
            8 => (1, entry_bits),
            16 => (2, entry_bits),
            depth => return Err(format!("colour-map indices of {depth} bits are not supported (8 or 16)")),
        }
    } else {
        (2, header.pixel_depth)
    };
    let read_pixel = |raw: &[u8]| -> Result<Pixel, String> {
        if !colour_mapped {
            return Ok(colour(raw, value_bits));
        }
        let index =
            if pixel_bytes == 1 { usize::from(raw[0]) } else { usize::from(u16::from_le_bytes([raw[0], raw[1]])) };
        index
            .checked_sub(header.colormap_first)
            .and_then(|i| palette.get(i))
            .copied()
            .ok_or_else(|| format!("a pixel's colour-map index {index} is outside the colour map"))
    };
    let count = width * height;
    let mut stored: Vec<Pixel> = Vec::with_capacity(count);
    let data = &bytes[cursor.min(bytes.len())..];
    let mut at = 0;
    let take = |at: &mut usize, n: usize| -> Result<&[u8], String> {
        let slice = data.get(*at..*at + n).ok_or("the pixel data is truncated")?;
        *at += n;
        Ok(slice)
    };
    if header.rle() {
        // Packets may run across scan lines.
        while stored.len() < count {
            let packet = take(&mut at, 1)?[0];
            let run = usize::from(packet & 0x7F) + 1;
            if run > count - stored.len() {
                return Err("an RLE packet runs past the end of the image".into());
            }
            if packet & 0x80 != 0 {
                let pixel = read_pixel(take(&mut at, pixel_bytes)?)?;
                stored.extend(std::iter::repeat_n(pixel, run));
            } else {
                for _ in 0..run {
                    stored.push(read_pixel(take(&mut at, pixel_bytes)?)?);
                }
            }
        }
    } else {
        let raw = take(&mut at, count * pixel_bytes)?;
        for chunk in raw.chunks_exact(pixel_bytes) {
            stored.push(read_pixel(chunk)?);
        }
    }
    let has_alpha_values = matches!(value_bits, 16 | 32);
    let mut notes = Vec::new();
    let keep_alpha = if !has_alpha_values {
        if colour_mapped {
            notes.push(format!(
                "the header declares {} alpha bits but the colour map's entries are {value_bits}-bit colour without \
                 alpha: read as opaque",
                header.alpha_bits
            ));
        }
        false
    } else if value_bits == 16 && stored.iter().all(|p| p[3] == 0) {
        notes.push(
            "the header declares an alpha bit but every pixel's attribute bit is 0 (an old writer's habit): read \
             as opaque"
                .to_string(),
        );
        false
    } else {
        true
    };
    // Rows into top-first, left-to-right order.
    let mut pixels = Vec::with_capacity(count * 4);
    for y in 0..height {
        let row = if header.top_to_bottom { y } else { height - 1 - y };
        for x in 0..width {
            let column = if header.right_to_left { width - 1 - x } else { x };
            pixels.extend_from_slice(&stored[row * width + column]);
        }
    }
    let image = if keep_alpha {
        DynamicImage::ImageRgba8(RgbaImage::from_raw(header.width, header.height, pixels).ok_or("pixel count")?)
    } else {
        let rgb: Vec<u8> = pixels.chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).collect();
        DynamicImage::ImageRgb8(RgbImage::from_raw(header.width, header.height, rgb).ok_or("pixel count")?)
    };
    Ok(Decoded { image, notes })
}
