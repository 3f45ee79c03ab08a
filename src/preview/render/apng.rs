//! PNG and animated PNG (APNG) encoding through the `png` crate: full colour and alpha, every
//! frame whole (no frame differencing), so any frame decodes on its own.

use rayon::prelude::*;

use super::RenderError;
use super::canvas::Canvas;

/// The delay between frames, `numerator / denominator` seconds, as APNG stores it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct FrameDelay {
    pub numerator: u16,
    pub denominator: u16,
}

impl FrameDelay {
    /// One frame per `1 / fps` seconds.
    pub fn per_second(fps: u32) -> Self {
        Self { numerator: 1, denominator: fps.clamp(1, u32::from(u16::MAX)) as u16 }
    }

    pub fn seconds(&self) -> f64 {
        f64::from(self.numerator) / f64::from(self.denominator.max(1))
    }
}

/// Whether the canvases carry alpha: RGBA when they do, RGB (smaller, faster) when opaque.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channels {
    Rgba,
    Rgb,
}

fn encoder<'a>(
    bytes: &'a mut Vec<u8>,
    width: u32,
    height: u32,
    channels: Channels,
    compression: png::Compression,
) -> png::Encoder<'a, &'a mut Vec<u8>> {
    let mut encoder = png::Encoder::new(bytes, width, height);
    encoder.set_color(match channels {
        Channels::Rgba => png::ColorType::Rgba,
        Channels::Rgb => png::ColorType::Rgb,
    });
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_compression(compression);
    encoder
}

fn pixels(canvas: &Canvas, channels: Channels) -> Vec<u8> {
    match channels {
        Channels::Rgba => canvas.to_rgba8(),
        Channels::Rgb => canvas.to_rgb8(),
    }
}

fn encode_error(error: png::EncodingError) -> RenderError {
    RenderError::Encode(error.to_string())
}

/// One still.
pub fn encode_png(canvas: &Canvas, channels: Channels) -> Result<Vec<u8>, RenderError> {
    let mut bytes = Vec::new();
    let mut writer = encoder(&mut bytes, canvas.width, canvas.height, channels, png::Compression::Fast)
        .write_header()
        .map_err(encode_error)?;
    writer.write_image_data(&pixels(canvas, channels)).map_err(encode_error)?;
    writer.finish().map_err(encode_error)?;
    Ok(bytes)
}

/// An animation that loops forever; every frame the same size, shown for `delay`. The first frame
/// is also the default image, so viewers without APNG show it as a still.
pub fn encode_apng(frames: &[Canvas], delay: FrameDelay, channels: Channels) -> Result<Vec<u8>, RenderError> {
    let first = frames.first().ok_or_else(|| RenderError::Options("an animation needs at least one frame".into()))?;
    let mut bytes = Vec::new();
    // Fastest (the Up filter and fdeflate's fastest mode): animations run to hundreds of frames
    // and the watch loop waits on them; the files are somewhat larger.
    let mut encoder = encoder(&mut bytes, first.width, first.height, channels, png::Compression::Fastest);
    encoder.set_animated(frames.len() as u32, 0).map_err(encode_error)?;
    encoder.set_frame_delay(delay.numerator, delay.denominator).map_err(encode_error)?;
    encoder.set_dispose_op(png::DisposeOp::None).map_err(encode_error)?;
    encoder.set_blend_op(png::BlendOp::Source).map_err(encode_error)?;
    let mut writer = encoder.write_header().map_err(encode_error)?;
    if frames.iter().any(|frame| (frame.width, frame.height) != (first.width, first.height)) {
        return Err(RenderError::Options("animation frames differ in size".into()));
    }
    // Frames are converted to bytes in parallel, a bounded batch at a time, and written in order.
    const BATCH: usize = 16;
    for batch in frames.chunks(BATCH) {
        let converted: Vec<Vec<u8>> = batch.par_iter().map(|frame| pixels(frame, channels)).collect();
        for data in &converted {
            writer.write_image_data(data).map_err(encode_error)?;
        }
    }
    writer.finish().map_err(encode_error)?;
    Ok(bytes)
}
