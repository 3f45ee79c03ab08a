//! The DDS reader: the 2D texel layouts the pipeline writes, and nothing else.

use std::path::Path;

use ddsfile::{D3D10ResourceDimension, Dds, DxgiFormat, PixelFormatFlags};

use super::error::LoadError;
use super::json::read_bytes;
use crate::format::sdf as sdf_format;

/// The texel layouts the pipeline writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DdsLayout {
    /// Legacy header, `DDPF_ALPHA`, 8 bits.
    A8Legacy,
    /// DX10 header, `DXGI_FORMAT_A8_UNORM`.
    A8Dx10,
    /// DX10 header, `DXGI_FORMAT_R32_FLOAT`.
    R32FDx10,
    /// Legacy `A8B8G8R8` (bytes R, G, B, A) or DX10 `R8G8B8A8_UNORM[_SRGB]`.
    Rgba8,
    /// Legacy `A8R8G8B8` or DX10 `B8G8R8A8_UNORM[_SRGB]`; converted to RGBA on load.
    Bgra8,
}

impl DdsLayout {
    fn bytes_per_texel(self) -> u64 {
        match self {
            Self::A8Legacy | Self::A8Dx10 => 1,
            Self::R32FDx10 | Self::Rgba8 | Self::Bgra8 => 4,
        }
    }

    pub(super) fn describe(self) -> &'static str {
        match self {
            Self::A8Legacy => "A8 (legacy header)",
            Self::A8Dx10 => "A8_UNORM (DX10 header)",
            Self::R32FDx10 => "R32_FLOAT (DX10 header)",
            Self::Rgba8 => "RGBA8",
            Self::Bgra8 => "BGRA8",
        }
    }
}

/// Texels of every mip level, level 0 first, each level top row first.
#[derive(Debug, Clone, PartialEq)]
pub enum DdsTexels {
    A8(Vec<u8>),
    R32F(Vec<f32>),
    /// Always in R, G, B, A byte order.
    Rgba8(Vec<u8>),
}

/// A 2D texture read from a DDS file.
#[derive(Debug, Clone, PartialEq)]
pub struct DdsTexture {
    pub layout: DdsLayout,
    pub width: u32,
    pub height: u32,
    pub mip_count: u32,
    pub texels: DdsTexels,
}

impl DdsTexture {
    /// Texel offset (in texels, not bytes) and size of `level`.
    pub fn level_range(&self, level: u32) -> (usize, u32, u32) {
        let mut offset = 0usize;
        for previous in 0..level {
            let (w, h) = sdf_format::level_size(self.width, self.height, previous);
            offset += w as usize * h as usize;
        }
        let (w, h) = sdf_format::level_size(self.width, self.height, level);
        (offset, w, h)
    }
}

const DDS_HEADER_BYTES: u64 = 128;
const DX10_HEADER_BYTES: u64 = 20;

/// Reads a 2D DDS texture in one of the layouts of [`DdsLayout`].
pub fn read_dds(path: &Path) -> Result<DdsTexture, LoadError> {
    let bytes = read_bytes(path)?;
    parse_dds(path, &bytes)
}

/// [`read_dds`] on bytes in memory; `path` only names them in errors.
pub fn parse_dds(path: &Path, bytes: &[u8]) -> Result<DdsTexture, LoadError> {
    let dds_error = |message: String| LoadError::Dds { path: path.to_path_buf(), message };
    let found = bytes.len() as u64;
    if found < 4 || &bytes[..4] != b"DDS " {
        return Err(dds_error("missing the \"DDS \" magic number".into()));
    }
    if found < DDS_HEADER_BYTES {
        return Err(LoadError::truncated(path, "the DDS header", DDS_HEADER_BYTES, found));
    }
    let dx10 = bytes[80..84] == PixelFormatFlags::FOURCC.bits().to_le_bytes() && &bytes[84..88] == b"DX10";
    let header_bytes = DDS_HEADER_BYTES + if dx10 { DX10_HEADER_BYTES } else { 0 };
    if dx10 && found < header_bytes {
        return Err(LoadError::truncated(path, "the DX10 header", header_bytes, found));
    }
    let dds = Dds::read(bytes).map_err(|error| dds_error(error.to_string()))?;
    let layout = classify(&dds).map_err(dds_error)?;
    if let Some(header10) = &dds.header10 {
        if header10.resource_dimension != D3D10ResourceDimension::Texture2D {
            return Err(dds_error(format!("resource dimension {:?}, expected Texture2D", header10.resource_dimension)));
        }
        if header10.array_size > 1 || !header10.misc_flag.is_empty() {
            return Err(dds_error("texture arrays and cube maps are not build outputs".into()));
        }
    }
    if !dds.header.caps2.is_empty() || dds.header.depth.is_some_and(|depth| depth > 1) {
        return Err(dds_error("cube maps and volume textures are not build outputs".into()));
    }
    let (width, height) = (dds.header.width, dds.header.height);
    if width == 0 || height == 0 {
        return Err(dds_error(format!("size {width}x{height}")));
    }
    let mip_count = dds.header.mip_map_count.unwrap_or(1).max(1);
    let full = sdf_format::full_mip_count(width, height);
    if mip_count > full {
        return Err(dds_error(format!("{mip_count} mip levels, but a {width}x{height} chain has at most {full}")));
    }
    let texel_count: u64 = (0..mip_count)
        .map(|level| {
            let (w, h) = sdf_format::level_size(width, height, level);
            u64::from(w) * u64::from(h)
        })
        .fold(0, u64::saturating_add);
    // Saturating: a header claiming 4 Gi x 4 Gi texels is refused as truncated, never wrapped
    // into a size that matches the file (fuzz/regressions/runtime_dds/).
    let payload = texel_count.saturating_mul(layout.bytes_per_texel());
    let expected = header_bytes.saturating_add(payload);
    if found < expected {
        return Err(LoadError::truncated(path, "the texels", expected, found));
    }
    if found > expected {
        return Err(dds_error(format!(
            "{} bytes after the last mip level (expected {expected} in all)",
            found - expected
        )));
    }
    let data = &dds.data;
    let texels = match layout {
        DdsLayout::A8Legacy | DdsLayout::A8Dx10 => DdsTexels::A8(data.clone()),
        DdsLayout::R32FDx10 => DdsTexels::R32F(
            data.chunks_exact(4).map(|chunk| f32::from_le_bytes([chunk[0], chunk[1], chunk[2], chunk[3]])).collect(),
        ),
        DdsLayout::Rgba8 => DdsTexels::Rgba8(data.clone()),
        DdsLayout::Bgra8 => {
            DdsTexels::Rgba8(data.chunks_exact(4).flat_map(|bgra| [bgra[2], bgra[1], bgra[0], bgra[3]]).collect())
        }
    };
    Ok(DdsTexture { layout, width, height, mip_count, texels })
}

/// Names the texel layout, refusing everything the pipeline does not write. In particular a
/// legacy 8-bit file flagged `DDPF_RGB | DDPF_ALPHAPIXELS` (what `ddsfile`'s writer emits for A8) is
/// refused: DirectX's loaders reject it.
fn classify(dds: &Dds) -> Result<DdsLayout, String> {
    if let Some(header10) = &dds.header10 {
        return match header10.dxgi_format {
            DxgiFormat::A8_UNorm => Ok(DdsLayout::A8Dx10),
            DxgiFormat::R32_Float => Ok(DdsLayout::R32FDx10),
            DxgiFormat::R8G8B8A8_UNorm | DxgiFormat::R8G8B8A8_UNorm_sRGB => Ok(DdsLayout::Rgba8),
            DxgiFormat::B8G8R8A8_UNorm | DxgiFormat::B8G8R8A8_UNorm_sRGB => Ok(DdsLayout::Bgra8),
            other => Err(format!("DXGI format {other:?} is not one the pipeline writes")),
        };
    }
    let format = &dds.header.spf;
    let flags = format.flags;
    if flags.contains(PixelFormatFlags::FOURCC) {
        return Err(format!("compressed format {:?} is not one the pipeline writes", format.fourcc));
    }
    if flags == PixelFormatFlags::ALPHA {
        return match (format.rgb_bit_count, format.a_bit_mask) {
            // DDPF_ALPHA files keep the bit count in the RGB field, which `ddsfile` only reads
            // with DDPF_RGB; a mask of 0xFF is what identifies 8 bits here.
            (_, Some(0xFF)) => Ok(DdsLayout::A8Legacy),
            (_, mask) => Err(format!("alpha-only texture with mask {mask:?}, expected 0xFF")),
        };
    }
    if flags == PixelFormatFlags::RGB | PixelFormatFlags::ALPHA_PIXELS {
        let masks = (format.rgb_bit_count, format.r_bit_mask, format.g_bit_mask, format.b_bit_mask, format.a_bit_mask);
        return match masks {
            (Some(32), Some(0xFF), Some(0xFF00), Some(0xFF_0000), Some(0xFF00_0000)) => Ok(DdsLayout::Rgba8),
            (Some(32), Some(0xFF_0000), Some(0xFF00), Some(0xFF), Some(0xFF00_0000)) => Ok(DdsLayout::Bgra8),
            (Some(8), Some(0), Some(0), Some(0), Some(0xFF)) => {
                Err("8-bit alpha flagged DDPF_RGB | DDPF_ALPHAPIXELS; an A8 file must be flagged DDPF_ALPHA only"
                    .into())
            }
            other => Err(format!("uncompressed layout {other:?} is not one the pipeline writes")),
        };
    }
    Err(format!("pixel format flags {:#x} are not ones the pipeline writes", flags.bits()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_header_whose_size_overflows_is_refused_not_wrapped() {
        // Found by the runtime_dds fuzz target: 4294967264 x 4294902752 texels of 16 bytes.
        let bytes = include_bytes!("../../../fuzz/regressions/runtime_dds/size-overflow.dds");
        let error = parse_dds(Path::new("x.dds"), bytes).expect_err("refused");
        assert!(matches!(error, LoadError::Truncated { .. } | LoadError::Dds { .. }), "{error}");
    }
}
