//! Decoding source images (TGA and PNG through the `image` crate, and the TGA flavours it cannot
//! read through `tga.rs`) and extracting one channel as coverage. Errors name the file and say
//! what is wrong; nothing here panics on bad bytes.

mod tga;

use std::io::Cursor;
use std::path::Path;

use anyhow::Result;
use image::{DynamicImage, ImageDecoder, ImageFormat, ImageReader};

use crate::error::input_error;
use crate::mask::{Coverage, Mask};

/// The default pixel limit: 2^28 pixels (16384 x 16384).
pub const DEFAULT_MAX_PIXELS: u64 = 1 << 28;

/// How many pixels an image declares, read from the first bytes of the file (`head`; a few
/// hundred bytes are enough), without decoding it; `None` when the header does not say. TGA has
/// no signature, so the extension decides.
pub fn header_pixels(path: &Path, head: &[u8]) -> Option<u64> {
    let format = ImageFormat::from_path(path).ok()?;
    if format == ImageFormat::Tga {
        // The TGA header keeps width and height at bytes 12-15; a colour map may follow, so the
        // `image` crate's decoder could need more than `head`.
        let field = |at: usize| head.get(at..at + 2).map(|pair| u64::from(u16::from_le_bytes([pair[0], pair[1]])));
        return Some(field(12)? * field(14)?);
    }
    let (width, height) = ImageReader::with_format(Cursor::new(head), format).into_dimensions().ok()?;
    Some(u64::from(width) * u64::from(height))
}

/// Which channel of the source becomes coverage.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Channel {
    Alpha,
    /// Rec. 709 luma: 0.2126 R + 0.7152 G + 0.0722 B (what the `image` crate uses).
    Luma,
    /// Rec. 601 luma: 0.299 R + 0.587 G + 0.114 B (what Pillow, ImageMagick's Rec601Luma and
    /// most paint programs' "grayscale" use).
    Luma601,
    Red,
    Green,
    Blue,
}

/// Rec. 709 luma weights of R, G and B.
pub const REC709_WEIGHTS: [f64; 3] = [0.2126, 0.7152, 0.0722];
/// Rec. 601 luma weights of R, G and B.
pub const REC601_WEIGHTS: [f64; 3] = [0.299, 0.587, 0.114];

impl Channel {
    /// How coverage is computed from the stored values, as text for the sidecar.
    pub fn coverage_formula(self) -> &'static str {
        match self {
            Self::Alpha => "coverage = A / max",
            Self::Luma => {
                "coverage = (0.2126 R + 0.7152 G + 0.0722 B) / max (Rec. 709 luma of the stored values; gray: L / max)"
            }
            Self::Luma601 => {
                "coverage = (0.299 R + 0.587 G + 0.114 B) / max (Rec. 601 luma of the stored values; gray: L / max)"
            }
            Self::Red => "coverage = R / max",
            Self::Green => "coverage = G / max",
            Self::Blue => "coverage = B / max",
        }
    }
}

/// Decodes TGA or PNG bytes. `path` is only used in messages and to pick the format by extension
/// when the bytes do not say (TGA has no magic number).
pub fn decode(bytes: &[u8], path: &Path, max_pixels: u64) -> Result<DynamicImage> {
    decode_with_notes(bytes, path, max_pixels).map(|decoded| decoded.image)
}

/// A decoded image and notes on how it was read (a declared alpha bit that holds nothing, ...),
/// each starting with the file's name: for the user, never fatal.
#[derive(Debug)]
pub struct DecodedImage {
    pub image: DynamicImage,
    pub notes: Vec<String>,
}

/// [`decode`], keeping the notes.
pub fn decode_with_notes(bytes: &[u8], path: &Path, max_pixels: u64) -> Result<DecodedImage> {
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
    if format == ImageFormat::Tga
        && let Some(header) = tga::Header::parse(bytes).filter(tga::Header::is_own_flavour)
    {
        check_size(header.width, header.height, path, max_pixels)?;
        let decoded = tga::decode(bytes, &header)
            .map_err(|problem| input_error(format!("{name}: cannot decode the pixels: {problem}")))?;
        let image = if tga_alpha_is_undefined(bytes) { drop_alpha(decoded.image) } else { decoded.image };
        let notes = decoded.notes.into_iter().map(|note| format!("{name}: {note}")).collect();
        return Ok(DecodedImage { image, notes });
    }
    let mut reader = ImageReader::new(Cursor::new(bytes));
    reader.set_format(format);
    let decoder =
        reader.into_decoder().map_err(|error| input_error(format!("{name}: cannot decode the header: {error}")))?;
    let (width, height) = decoder.dimensions();
    check_size(width, height, path, max_pixels)?;
    let image = DynamicImage::from_decoder(decoder)
        .map_err(|error| input_error(format!("{name}: cannot decode the pixels: {error}")))?;
    let image = if format == ImageFormat::Tga && tga_alpha_is_undefined(bytes) { drop_alpha(image) } else { image };
    Ok(DecodedImage { image, notes: Vec::new() })
}

/// Refuses an image with no pixels or more than `max_pixels`, before its pixels are decoded.
fn check_size(width: u32, height: u32, path: &Path, max_pixels: u64) -> Result<()> {
    let name = path.display();
    if width == 0 || height == 0 {
        return Err(input_error(format!("{name}: the image is {width}x{height}, which has no pixels")));
    }
    let pixels = u64::from(width) * u64::from(height);
    if pixels > max_pixels {
        return Err(input_error(format!(
            "{name}: the image is {width}x{height} ({pixels} pixels), over the limit of {max_pixels} pixels (--max-pixels)"
        )));
    }
    Ok(())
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
    check_channel(image, channel, path)?;
    let values = per_pixel(image, channel, |coverage| coverage);
    Ok(Coverage { width: image.width() as usize, height: image.height() as usize, values })
}

/// The mask of [`coverage`] thresholded at `threshold` (inside where coverage >= threshold),
/// computed without the float coverage image: the same pixels as
/// `coverage(..)?.threshold(threshold)`.
pub fn mask(image: &DynamicImage, channel: Channel, threshold: f32, path: &Path) -> Result<Mask> {
    check_channel(image, channel, path)?;
    let inside = match image {
        // One sample per pixel: coverage grows with the sample, so one cut-off decides.
        DynamicImage::ImageLuma8(buffer) => inside_from_bytes(buffer.as_raw(), 1, 0, threshold),
        DynamicImage::ImageLumaA8(buffer) if channel == Channel::Alpha => {
            inside_from_bytes(buffer.as_raw(), 2, 1, threshold)
        }
        DynamicImage::ImageLumaA8(buffer) => inside_from_bytes(buffer.as_raw(), 2, 0, threshold),
        DynamicImage::ImageRgba8(buffer) if channel == Channel::Alpha => {
            inside_from_bytes(buffer.as_raw(), 4, 3, threshold)
        }
        _ => per_pixel(image, channel, |coverage| coverage >= threshold),
    };
    Ok(Mask::new(image.width() as usize, image.height() as usize, inside))
}

/// The mask of an uncompressed 8-bit grayscale TGA (the kind most mask tools write) read
/// straight from the file's bytes, with its number of inside pixels counted on the way, or `None`
/// for any other file (decode those with [`decode`] and [`mask`], which also give the errors).
/// The same pixels as that route gives.
pub fn raw_gray_tga_mask(
    bytes: &[u8],
    path: &Path,
    threshold: f32,
    max_pixels: u64,
    max_side: u32,
) -> Option<(Mask, usize)> {
    if ImageFormat::from_path(path).ok()? != ImageFormat::Tga {
        return None;
    }
    let header = tga::Header::parse(bytes)?;
    let (width, height) = (header.width, header.height);
    let start = header.raw_gray8_pixels()?;
    let pixels = u64::from(width) * u64::from(height);
    if pixels == 0 || pixels > max_pixels || width > max_side || height > max_side {
        return None;
    }
    let (width, height) = (width as usize, height as usize);
    let stored = bytes.get(start..)?.get(..width * height)?;
    let cut = inside_cut(threshold);
    // Zeroed by the allocator (fresh pages), then every value written once; on huge pages, as a
    // 16 MiB mask on small ones costs 4,096 page faults.
    let mut inside = crate::huge_pages::zeroed::<bool>(width * height);
    // Rows are stored bottom first unless the descriptor says otherwise.
    let top_to_bottom = header.top_to_bottom();
    // In parallel: the kernel's zeroing of the mask's fresh pages, and the faults mapping the
    // source, are most of the decode, and are shared by the threads that touch them.
    use rayon::prelude::*;
    let count = inside
        .par_chunks_mut(width)
        .enumerate()
        .with_min_len(DECODE_PART_PIXELS.div_ceil(width))
        .map(|(y, out)| {
            let stored_row = if top_to_bottom { y } else { height - 1 - y };
            threshold_row(out, &stored[stored_row * width..][..width], cut)
        })
        .sum();
    Some((Mask::new(width, height, inside), count))
}

/// Pixels a thread decodes at least at a time: one 2 MiB page of the mask.
const DECODE_PART_PIXELS: usize = 2 << 20;

/// Writes `sample >= cut` of every sample of `row` into `out` and returns how many are inside.
/// A function of its own so that `cut` is a value the loop vectorises over (as a closure's
/// capture, every store through `out` might change it).
fn threshold_row(out: &mut [bool], row: &[u8], cut: u16) -> usize {
    // A cut of 256 leaves every pixel outside, as `out` already is.
    let Ok(cut) = u8::try_from(cut) else { return 0 };
    for (out, &value) in out.iter_mut().zip(row) {
        *out = value >= cut;
    }
    // The row is still in cache.
    crate::mask::count_true(out)
}

/// The smallest 8-bit sample whose coverage (`sample / 255`) is at least `threshold`; 256 when
/// none is. Coverage grows with the sample, so `sample >= cut` is the thresholded coverage.
fn inside_cut(threshold: f32) -> u16 {
    (0..=255u16).find(|&sample| unit(f64::from(sample), 255.0) >= threshold).unwrap_or(256)
}

/// `inside` for 8-bit samples, one channel (`offset`) of `stride` per pixel.
fn inside_from_bytes(samples: &[u8], stride: usize, offset: usize, threshold: f32) -> Vec<bool> {
    let cut = inside_cut(threshold);
    if stride == 1 {
        samples.iter().map(|&value| u16::from(value) >= cut).collect()
    } else {
        samples.chunks_exact(stride).map(|pixel| u16::from(pixel[offset]) >= cut).collect()
    }
}

fn check_channel(image: &DynamicImage, channel: Channel, path: &Path) -> Result<()> {
    let color = image.color();
    if channel == Channel::Alpha && !color.has_alpha() {
        return Err(input_error(format!("{}: --channel alpha, but the image has no alpha channel", path.display())));
    }
    if matches!(channel, Channel::Red | Channel::Green | Channel::Blue) && !color.has_color() {
        return Err(input_error(
            format!("{}: --channel {channel:?}, but the image is grayscale", path.display()).to_lowercase(),
        ));
    }
    Ok(())
}

/// `then(coverage)` of every pixel through `channel`.
fn per_pixel<R>(image: &DynamicImage, channel: Channel, then: impl Fn(f32) -> R) -> Vec<R> {
    match image {
        DynamicImage::ImageLuma8(buffer) => channel_values(buffer.as_raw(), 1, channel, 255.0, then),
        DynamicImage::ImageLumaA8(buffer) => channel_values(buffer.as_raw(), 2, channel, 255.0, then),
        DynamicImage::ImageRgb8(buffer) => channel_values(buffer.as_raw(), 3, channel, 255.0, then),
        DynamicImage::ImageRgba8(buffer) => channel_values(buffer.as_raw(), 4, channel, 255.0, then),
        DynamicImage::ImageLuma16(buffer) => channel_values(buffer.as_raw(), 1, channel, 65535.0, then),
        DynamicImage::ImageLumaA16(buffer) => channel_values(buffer.as_raw(), 2, channel, 65535.0, then),
        DynamicImage::ImageRgb16(buffer) => channel_values(buffer.as_raw(), 3, channel, 65535.0, then),
        DynamicImage::ImageRgba16(buffer) => channel_values(buffer.as_raw(), 4, channel, 65535.0, then),
        other => {
            let rgba = other.to_rgba32f();
            channel_values(rgba.as_raw(), 4, channel, 1.0, then)
        }
    }
}

/// A stored value as coverage: `value / max` clamped to [0, 1].
#[inline]
fn unit(value: f64, max: f64) -> f32 {
    ((value / max).clamp(0.0, 1.0)) as f32
}

/// Reads `channel` out of interleaved samples with `stride` samples per pixel (1 = L, 2 = LA,
/// 3 = RGB, 4 = RGBA), scaled by `1 / max`, and passes it through `then`. Luma is Rec. 709 (or
/// Rec. 601) on the stored values, with no gamma conversion, as `image` does.
fn channel_values<T: Copy + Into<f64>, R>(
    samples: &[T],
    stride: usize,
    channel: Channel,
    max: f64,
    then: impl Fn(f32) -> R,
) -> Vec<R> {
    let has_color = stride >= 3;
    let pick = |pixel: &[T]| -> f64 {
        let value = |i: usize| pixel[i].into();
        match channel {
            Channel::Alpha => value(stride - 1),
            Channel::Luma | Channel::Luma601 if has_color => {
                let w = if channel == Channel::Luma { REC709_WEIGHTS } else { REC601_WEIGHTS };
                w[0] * value(0) + w[1] * value(1) + w[2] * value(2)
            }
            Channel::Luma | Channel::Luma601 => value(0),
            Channel::Red => value(0),
            Channel::Green => value(1),
            Channel::Blue => value(2),
        }
    };
    samples.chunks_exact(stride).map(|pixel| then(unit(pick(pixel), max))).collect()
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

/// The 18 bytes of [`encode_tga_gray`]'s file before its pixels, for a writer that sends the
/// `width x height` pixels (top row first) after them on its own.
pub fn tga_gray_head(width: usize, height: usize) -> Result<[u8; 18]> {
    let (Ok(stored_width), Ok(stored_height)) = (u16::try_from(width), u16::try_from(height)) else {
        anyhow::bail!("a {width}x{height} image does not fit a TGA file (sides up to 65535)");
    };
    let [width_low, width_high] = stored_width.to_le_bytes();
    let [height_low, height_high] = stored_height.to_le_bytes();
    // What `image`'s encoder writes for raw L8: no id or colour map, image type 3 (raw gray),
    // origin 0,0, 8 bits a pixel, rows from the top (descriptor bit 5).
    #[rustfmt::skip]
    let head = [0, 0, 3, 0, 0, 0, 0, 0, 0, 0, 0, 0, width_low, width_high, height_low, height_high, 8, 0x20];
    Ok(head)
}

/// [`encode_tga_gray`] of pixels that `fill` writes straight into the file's buffer (given
/// zeroed, `width x height` bytes, top row first): the same bytes, with no separate pixel buffer
/// and no copy.
pub fn encode_tga_gray_in_place(width: usize, height: usize, fill: impl FnOnce(&mut [u8])) -> Result<Vec<u8>> {
    let head = tga_gray_head(width, height)?;
    // Fresh zeroed pages from the allocator: no zeroing pass before `fill` writes every pixel.
    let mut out = crate::huge_pages::zeroed(head.len() + width * height);
    out[..head.len()].copy_from_slice(&head);
    fill(&mut out[head.len()..]);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Coverage of one RGB pixel through `channel`.
    fn one_pixel(rgb: [u8; 3], channel: Channel) -> f32 {
        let image = DynamicImage::ImageRgb8(image::RgbImage::from_raw(1, 1, rgb.to_vec()).expect("1x1"));
        coverage(&image, channel, Path::new("t.png")).expect("coverage").values[0]
    }

    #[test]
    fn header_pixels_reads_the_declared_size_of_tga_and_png_from_their_first_bytes() {
        let image = DynamicImage::ImageRgba8(image::RgbaImage::new(37, 53));
        for format in [ImageFormat::Tga, ImageFormat::Png] {
            let mut bytes = Vec::new();
            image.write_to(&mut Cursor::new(&mut bytes), format).expect("encode");
            let name = Path::new(if format == ImageFormat::Tga { "a.tga" } else { "a.png" });
            let head = &bytes[..bytes.len().min(512)];
            assert_eq!(header_pixels(name, head), Some(37 * 53), "{format:?}");
            assert_eq!(header_pixels(name, &bytes[..8]), None, "{format:?}: a cut header says nothing");
        }
        assert_eq!(header_pixels(Path::new("notes.txt"), b"hello"), None);
    }

    #[test]
    fn luma_is_rec709_and_luma601_is_rec601_on_the_stored_values() {
        for rgb in [[255, 0, 0], [0, 255, 0], [0, 0, 255], [10, 200, 30], [255, 255, 255], [17, 99, 241]] {
            let [r, g, b] = rgb.map(f64::from);
            let rec709 = ((0.2126 * r + 0.7152 * g + 0.0722 * b) / 255.0).clamp(0.0, 1.0) as f32;
            let rec601 = ((0.299 * r + 0.587 * g + 0.114 * b) / 255.0).clamp(0.0, 1.0) as f32;
            assert_eq!(one_pixel(rgb, Channel::Luma), rec709, "{rgb:?}");
            assert_eq!(one_pixel(rgb, Channel::Luma601), rec601, "{rgb:?}");
        }
        // Pure red: 0.2126 under Rec. 709, 0.299 under Rec. 601, so a 0.25 threshold splits them.
        assert!(one_pixel([255, 0, 0], Channel::Luma) < 0.25 && one_pixel([255, 0, 0], Channel::Luma601) > 0.25);
        // Gray images read L under either weighting.
        let gray = DynamicImage::ImageLuma8(image::GrayImage::from_raw(1, 1, vec![51]).expect("1x1"));
        for channel in [Channel::Luma, Channel::Luma601] {
            assert_eq!(coverage(&gray, channel, Path::new("g.png")).expect("gray").values, [0.2]);
        }
    }

    /// An uncompressed gray TGA of `pixels` (top row first), stored top first or bottom first,
    /// with an image id field.
    fn gray_tga(width: usize, pixels: &[u8], top_first: bool) -> Vec<u8> {
        let height = pixels.len() / width;
        let mut bytes = vec![3u8, 0, 3, 0, 0, 0, 0, 0, 0, 0, 0, 0];
        bytes.extend((width as u16).to_le_bytes());
        bytes.extend((height as u16).to_le_bytes());
        bytes.extend([8, if top_first { 0x20 } else { 0 }]);
        bytes.extend(b"id!");
        let rows: Vec<&[u8]> = pixels.chunks(width).collect();
        if top_first {
            rows.iter().for_each(|row| bytes.extend(*row));
        } else {
            rows.iter().rev().for_each(|row| bytes.extend(*row));
        }
        bytes
    }

    #[test]
    fn a_raw_gray_tga_read_straight_into_a_mask_matches_the_decoded_coverage() {
        let (width, height) = (13, 7);
        let pixels: Vec<u8> = (0..width * height).map(|i| (i * 37 % 256) as u8).collect();
        let path = Path::new("m.tga");
        for top_first in [true, false] {
            let bytes = gray_tga(width, &pixels, top_first);
            let image = decode(&bytes, path, DEFAULT_MAX_PIXELS).expect("decodes");
            for threshold in [0.0, 0.3, 0.5, 127.5 / 255.0, 128.0 / 255.0, 1.0] {
                let coverage = coverage(&image, Channel::Luma, path).expect("coverage");
                let want = coverage.threshold(threshold);
                assert_eq!(mask(&image, Channel::Luma, threshold, path).expect("mask"), want, "{threshold}");
                let (straight, count) =
                    raw_gray_tga_mask(&bytes, path, threshold, DEFAULT_MAX_PIXELS, 16384).expect("raw gray");
                assert_eq!(straight, want, "top first {top_first}, threshold {threshold}");
                let brute = want.inside.iter().filter(|&&inside| inside).count();
                assert_eq!(count, brute, "inside count, top first {top_first}, threshold {threshold}");
            }
            // Cut short, over a limit or not a TGA name: left to the decoder and its errors.
            assert_eq!(raw_gray_tga_mask(&bytes[..bytes.len() - 1], path, 0.5, DEFAULT_MAX_PIXELS, 16384), None);
            assert_eq!(raw_gray_tga_mask(&bytes, path, 0.5, 90, 16384), None);
            assert_eq!(raw_gray_tga_mask(&bytes, path, 0.5, DEFAULT_MAX_PIXELS, 12), None);
            assert_eq!(raw_gray_tga_mask(&bytes, Path::new("m.png"), 0.5, DEFAULT_MAX_PIXELS, 16384), None);
        }
    }

    /// Large enough that the rows are decoded in several parallel parts.
    #[test]
    fn a_raw_gray_tga_mask_decoded_in_parallel_parts_equals_the_decoded_coverage() {
        let (width, height) = (1500, 3001);
        assert!(width * height > 2 * DECODE_PART_PIXELS, "at least three parts");
        let pixels: Vec<u8> = (0..width * height).map(|i| (i * 7919 % 256) as u8).collect();
        let path = Path::new("m.tga");
        let pools = [1, 3].map(|threads| rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("pool"));
        for top_first in [true, false] {
            let bytes = gray_tga(width, &pixels, top_first);
            let image = decode(&bytes, path, DEFAULT_MAX_PIXELS).expect("decodes");
            let want = coverage(&image, Channel::Luma, path).expect("coverage").threshold(0.5);
            let brute = want.inside.iter().filter(|&&inside| inside).count();
            for pool in &pools {
                let (straight, count) =
                    pool.install(|| raw_gray_tga_mask(&bytes, path, 0.5, DEFAULT_MAX_PIXELS, 16384)).expect("raw gray");
                let threads = pool.current_num_threads();
                assert!(straight == want, "top first {top_first}, {threads} threads");
                assert_eq!(count, brute, "inside count, top first {top_first}, {threads} threads");
            }
        }
    }

    #[test]
    fn a_tga_filled_in_place_is_the_image_encoders_file_byte_for_byte() {
        for (width, height) in [(1, 1), (3, 1), (1, 5), (37, 53), (300, 2), (256, 257)] {
            let pixels: Vec<u8> = (0..width * height).map(|index| (index * 37 % 251) as u8).collect();
            let got = encode_tga_gray_in_place(width, height, |out| out.copy_from_slice(&pixels)).expect("in place");
            assert!(got == encode_tga_gray(width, height, &pixels).expect("encoder"), "{width}x{height}");
        }
        assert!(encode_tga_gray_in_place(65536, 1, |_| unreachable!("too wide")).is_err());
    }

    #[test]
    fn the_mask_of_every_channel_matches_its_thresholded_coverage() {
        let rgba: Vec<u8> = (0..4 * 50).map(|i| (i * 53 % 256) as u8).collect();
        let images = [
            DynamicImage::ImageRgba8(image::RgbaImage::from_raw(10, 5, rgba.clone()).expect("rgba")),
            DynamicImage::ImageLumaA8(image::GrayAlphaImage::from_raw(10, 5, rgba[..100].to_vec()).expect("la")),
            DynamicImage::ImageRgb8(image::RgbImage::from_raw(10, 5, rgba[..150].to_vec()).expect("rgb")),
        ];
        let path = Path::new("c.png");
        for image in &images {
            for channel in
                [Channel::Alpha, Channel::Luma, Channel::Luma601, Channel::Red, Channel::Green, Channel::Blue]
            {
                let Ok(coverage) = coverage(image, channel, path) else {
                    assert!(mask(image, channel, 0.5, path).is_err(), "{channel:?} refused alike");
                    continue;
                };
                for threshold in [0.0, 0.25, 0.5, 1.0] {
                    let got = mask(image, channel, threshold, path).expect("mask");
                    assert_eq!(got, coverage.threshold(threshold), "{:?} {channel:?} {threshold}", image.color());
                }
            }
        }
    }
}
