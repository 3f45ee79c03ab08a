//! Decoding source images (TGA and PNG through the `image` crate) and extracting one channel as
//! coverage. Errors name the file and say what is wrong; nothing here panics on bad bytes.

use std::io::Cursor;
use std::path::Path;

use anyhow::Result;
use image::{DynamicImage, ImageDecoder, ImageFormat, ImageReader};

use crate::error::input_error;
use crate::mask::Coverage;

/// The default pixel limit: 2^28 pixels (16384 x 16384).
pub const DEFAULT_MAX_PIXELS: u64 = 1 << 28;

/// Which channel of the source becomes coverage.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Channel {
    Alpha,
    Luma,
    Red,
    Green,
    Blue,
}

/// Decodes TGA or PNG bytes. `path` is only used in messages and to pick the format by extension
/// when the bytes do not say (TGA has no magic number).
pub fn decode(bytes: &[u8], path: &Path, max_pixels: u64) -> Result<DynamicImage> {
    let name = path.display();
    if bytes.is_empty() {
        return Err(input_error(format!("{name}: the file is empty")));
    }
    let format = match ImageFormat::from_path(path) {
        Ok(format @ (ImageFormat::Tga | ImageFormat::Png)) => format,
        _ => image::guess_format(bytes)
            .ok()
            .filter(|format| matches!(format, ImageFormat::Png))
            .ok_or_else(|| input_error(format!("{name}: not a TGA or PNG file (by extension or content)")))?,
    };
    let mut reader = ImageReader::new(Cursor::new(bytes));
    reader.set_format(format);
    let decoder =
        reader.into_decoder().map_err(|error| input_error(format!("{name}: cannot decode the header: {error}")))?;
    let (width, height) = decoder.dimensions();
    if width == 0 || height == 0 {
        return Err(input_error(format!("{name}: the image is {width}x{height}, which has no pixels")));
    }
    let pixels = u64::from(width) * u64::from(height);
    if pixels > max_pixels {
        return Err(input_error(format!(
            "{name}: the image is {width}x{height} ({pixels} pixels), over the limit of {max_pixels} pixels (--max-pixels)"
        )));
    }
    let image = DynamicImage::from_decoder(decoder)
        .map_err(|error| input_error(format!("{name}: cannot decode the pixels: {error}")))?;
    Ok(if format == ImageFormat::Tga && tga_alpha_is_undefined(bytes) { drop_alpha(image) } else { image })
}

/// TGA 2.0 files carry an "attributes type" in their extension area; 0, 1 and 2 say the alpha bits
/// hold no usable alpha (the TrueVision suite's `ctc32` stores alpha 0 in an opaque image).
fn tga_alpha_is_undefined(bytes: &[u8]) -> bool {
    const SIGNATURE: &[u8] = b"TRUEVISION-XFILE.\0";
    const ATTRIBUTES_TYPE_OFFSET: usize = 494;
    let Some(footer_start) = bytes.len().checked_sub(26) else { return false };
    let footer = &bytes[footer_start..];
    if &footer[8..] != SIGNATURE {
        return false;
    }
    let extension_offset = u32::from_le_bytes([footer[0], footer[1], footer[2], footer[3]]) as usize;
    if extension_offset == 0 {
        return false;
    }
    let Some(&attributes_type) = bytes.get(extension_offset + ATTRIBUTES_TYPE_OFFSET) else { return false };
    let extension_size = bytes.get(extension_offset..extension_offset + 2).map(|b| u16::from_le_bytes([b[0], b[1]]));
    extension_size == Some(495) && attributes_type <= 2
}

fn drop_alpha(image: DynamicImage) -> DynamicImage {
    match image {
        DynamicImage::ImageRgba8(_) => DynamicImage::ImageRgb8(image.to_rgb8()),
        DynamicImage::ImageLumaA8(_) => DynamicImage::ImageLuma8(image.to_luma8()),
        DynamicImage::ImageRgba16(_) => DynamicImage::ImageRgb16(image.to_rgb16()),
        DynamicImage::ImageLumaA16(_) => DynamicImage::ImageLuma16(image.to_luma16()),
        other => other,
    }
}

/// Picks the default channel: alpha when the image has one, else luma.
pub fn default_channel(image: &DynamicImage) -> Channel {
    if image.color().has_alpha() { Channel::Alpha } else { Channel::Luma }
}

/// Extracts one channel as coverage in [0, 1]. Asking for alpha from an image without alpha, or for
/// a colour channel of a gray image, is an input error naming the file.
pub fn coverage(image: &DynamicImage, channel: Channel, path: &Path) -> Result<Coverage> {
    let color = image.color();
    if channel == Channel::Alpha && !color.has_alpha() {
        return Err(input_error(format!("{}: --channel alpha, but the image has no alpha channel", path.display())));
    }
    if matches!(channel, Channel::Red | Channel::Green | Channel::Blue) && !color.has_color() {
        return Err(input_error(
            format!("{}: --channel {channel:?}, but the image is grayscale", path.display()).to_lowercase(),
        ));
    }
    let width = image.width() as usize;
    let height = image.height() as usize;
    let values = match image {
        DynamicImage::ImageLuma8(buffer) => channel_values(buffer.as_raw(), 1, channel, 255.0),
        DynamicImage::ImageLumaA8(buffer) => channel_values(buffer.as_raw(), 2, channel, 255.0),
        DynamicImage::ImageRgb8(buffer) => channel_values(buffer.as_raw(), 3, channel, 255.0),
        DynamicImage::ImageRgba8(buffer) => channel_values(buffer.as_raw(), 4, channel, 255.0),
        DynamicImage::ImageLuma16(buffer) => channel_values(buffer.as_raw(), 1, channel, 65535.0),
        DynamicImage::ImageLumaA16(buffer) => channel_values(buffer.as_raw(), 2, channel, 65535.0),
        DynamicImage::ImageRgb16(buffer) => channel_values(buffer.as_raw(), 3, channel, 65535.0),
        DynamicImage::ImageRgba16(buffer) => channel_values(buffer.as_raw(), 4, channel, 65535.0),
        other => {
            let rgba = other.to_rgba32f();
            channel_values(rgba.as_raw(), 4, channel, 1.0)
        }
    };
    Ok(Coverage { width, height, values })
}

/// Reads `channel` out of interleaved samples with `stride` samples per pixel (1 = L, 2 = LA,
/// 3 = RGB, 4 = RGBA), scaled by `1 / max`. Luma is Rec. 709 on the stored values, as `image` does.
fn channel_values<T: Copy + Into<f64>>(samples: &[T], stride: usize, channel: Channel, max: f64) -> Vec<f32> {
    let has_color = stride >= 3;
    let pick = |pixel: &[T]| -> f64 {
        let value = |i: usize| pixel[i].into();
        match channel {
            Channel::Alpha => value(stride - 1),
            Channel::Luma if has_color => 0.2126 * value(0) + 0.7152 * value(1) + 0.0722 * value(2),
            Channel::Luma => value(0),
            Channel::Red => value(0),
            Channel::Green => value(1),
            Channel::Blue => value(2),
        }
    };
    samples.chunks_exact(stride).map(|pixel| ((pick(pixel) / max).clamp(0.0, 1.0)) as f32).collect()
}

/// Encodes 8-bit grayscale pixels (top row first) as an uncompressed TGA with a top-left origin.
pub fn encode_tga_gray(width: usize, height: usize, pixels: &[u8]) -> Result<Vec<u8>> {
    let mut out = Vec::with_capacity(18 + pixels.len());
    image::codecs::tga::TgaEncoder::new(&mut out).disable_rle().encode(
        pixels,
        width as u32,
        height as u32,
        image::ExtendedColorType::L8,
    )?;
    Ok(out)
}
