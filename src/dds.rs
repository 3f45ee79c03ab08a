//! DDS writers for the formats sprig emits: A8 (legacy `DDPF_ALPHA` or DX10 `A8_UNORM`),
//! R32_FLOAT (DX10) and RGBA8 (legacy), each with an optional mip chain.
//!
//! The container is `ddsfile`'s, but every pixel-format field is set here to the documented value:
//! `ddsfile` 0.6 writes `DDPF_RGB | DDPF_ALPHAPIXELS` (0x41) for legacy A8, which Microsoft's
//! loaders reject and `ddsfile` cannot read back, and `DDPF_FOURCC | DDPF_RGB` (0x44) for DX10
//! files, which some readers decode into wrong pixels without an error. The layouts follow
//! DirectXTex's `DDS.h` / `EncodeDDSHeader`; the tests in `tests/dds_header.rs` pin the bytes.
//!
//! Layout written (little-endian): the 4-byte magic, the 124-byte header with `DDSD_PITCH` (pitch =
//! width x bytes per texel) and, with more than one level, `DDSD_MIPMAPCOUNT` plus
//! `DDSCAPS_COMPLEX | DDSCAPS_MIPMAP`; for DX10 formats the 20-byte `DDS_HEADER_DXT10` (dimension
//! TEXTURE2D, array size 1, alpha mode 0); then level 0, level 1, ... each
//! `max(1, W >> i) x max(1, H >> i)` texels, top row first, rows unpadded.

use ddsfile::{
    AlphaMode, Caps, D3D10ResourceDimension, D3DFormat, Dds, DxgiFormat, FourCC, NewD3dParams, NewDxgiParams,
    PixelFormatFlags,
};
use thiserror::Error;

/// `DXGI_FORMAT_A8_UNORM`.
pub const DXGI_A8_UNORM: u32 = 65;
/// `DXGI_FORMAT_R32_FLOAT`.
pub const DXGI_R32_FLOAT: u32 = 41;

/// Why a texture could not be encoded. These are caller bugs or impossible sizes, never bad user
/// bytes: the pipeline validates sizes before it gets here.
#[derive(Debug, Error, PartialEq, Eq)]
pub enum DdsError {
    #[error("a DDS texture needs at least one texel, got {width}x{height}")]
    Empty { width: u32, height: u32 },
    #[error("{levels} mip levels given, but a {width}x{height} chain has at most {max}")]
    TooManyLevels { levels: usize, max: u32, width: u32, height: u32 },
    #[error("no levels given")]
    NoLevels,
    #[error("mip level {level} holds {found} texels, but a {width}x{height} level needs {expected}")]
    LevelSize { level: usize, width: u32, height: u32, expected: usize, found: usize },
    #[error("the texture is too large for a DDS header")]
    TooLarge,
    #[error("ddsfile refused the texture: {0}")]
    Container(String),
}

/// The header kind of an A8 texture.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum A8Header {
    /// Legacy header, `DDPF_ALPHA`, 8 bits, alpha mask 0xFF: what texconv writes for A8 by default,
    /// and what OpenImageIO and ffmpeg decode.
    Legacy,
    /// DX10 header with `DXGI_FORMAT_A8_UNORM` (65).
    Dx10,
}

/// Encodes an A8 texture. `levels[0]` is `width x height` bytes; each further level is the next mip
/// level (at most a full chain down to 1x1). Pass one level for no mips.
pub fn encode_a8<L: AsRef<[u8]>>(width: u32, height: u32, levels: &[L], header: A8Header) -> Result<Vec<u8>, DdsError> {
    check_byte_levels(width, height, levels, 1)?;
    finish(a8_container(width, height, levels.len(), header)?, width, 1, levels)
}

/// [`encode_a8`] of one level whose texels `fill` writes straight into the file's buffer (given
/// zeroed, `width x height` bytes, top row first): no separate texel buffer and no copy.
pub fn encode_a8_in_place(
    width: u32,
    height: u32,
    header: A8Header,
    fill: impl FnOnce(&mut [u8]),
) -> Result<Vec<u8>, DdsError> {
    let head = a8_head(width, height, header)?;
    let texels = width as usize * height as usize;
    // Fresh zeroed pages from the allocator: no zeroing pass before `fill` writes every texel.
    let mut out = crate::huge_pages::zeroed(head.len() + texels);
    out[..head.len()].copy_from_slice(&head);
    fill(&mut out[head.len()..]);
    Ok(out)
}

/// The bytes of a one-level A8 texture before its texels (magic and headers), for a writer that
/// sends the `width x height` texels after them on its own.
pub fn a8_head(width: u32, height: u32, header: A8Header) -> Result<Vec<u8>, DdsError> {
    let texels = (width as usize).checked_mul(height as usize).ok_or(DdsError::TooLarge)?;
    check_levels(width, height, &[texels], 1)?;
    header_bytes(a8_container(width, height, 1, header)?, width, 1, 0)
}

/// The container of an A8 texture of `levels` levels, every pixel-format field set.
fn a8_container(width: u32, height: u32, levels: usize, header: A8Header) -> Result<Dds, DdsError> {
    let mut dds = match header {
        A8Header::Legacy => legacy(width, height, levels, D3DFormat::A8)?,
        A8Header::Dx10 => dx10(width, height, levels, DxgiFormat::A8_UNorm)?,
    };
    if header == A8Header::Legacy {
        let format = &mut dds.header.spf;
        format.flags = PixelFormatFlags::ALPHA;
        format.fourcc = None;
        format.rgb_bit_count = Some(8);
        (format.r_bit_mask, format.g_bit_mask, format.b_bit_mask) = (None, None, None);
        format.a_bit_mask = Some(0xFF);
    }
    Ok(dds)
}

/// Encodes a one-channel 32-bit float texture with a DX10 header (`DXGI_FORMAT_R32_FLOAT`, 41).
/// Texels are stored little-endian; `levels` as for [`encode_a8`].
pub fn encode_r32f<L: AsRef<[f32]>>(width: u32, height: u32, levels: &[L]) -> Result<Vec<u8>, DdsError> {
    let lengths: Vec<usize> = levels.iter().map(|level| level.as_ref().len()).collect();
    check_levels(width, height, &lengths, 1)?;
    let dds = dx10(width, height, levels.len(), DxgiFormat::R32_Float)?;
    let mut out = header_bytes(dds, width, 4, lengths.iter().sum::<usize>() * 4)?;
    for level in levels {
        out.extend(level.as_ref().iter().flat_map(|value| value.to_le_bytes()));
    }
    Ok(out)
}

/// Encodes an RGBA texture with 8 bits per channel, bytes R, G, B, A in memory, under a legacy
/// header (`DDPF_RGB | DDPF_ALPHAPIXELS`, 32 bits, masks R 0xFF, G 0xFF00, B 0xFF0000,
/// A 0xFF000000: `D3DFMT_A8B8G8R8`, which loaders map to `DXGI_FORMAT_R8G8B8A8_UNORM`). Each level
/// holds `4 x w x h` bytes; `levels` as for [`encode_a8`].
pub fn encode_rgba8<L: AsRef<[u8]>>(width: u32, height: u32, levels: &[L]) -> Result<Vec<u8>, DdsError> {
    check_byte_levels(width, height, levels, 4)?;
    let mut dds = legacy(width, height, levels.len(), D3DFormat::A8B8G8R8)?;
    let format = &mut dds.header.spf;
    format.flags = PixelFormatFlags::RGB | PixelFormatFlags::ALPHA_PIXELS;
    format.fourcc = None;
    format.rgb_bit_count = Some(32);
    format.r_bit_mask = Some(0x0000_00FF);
    format.g_bit_mask = Some(0x0000_FF00);
    format.b_bit_mask = Some(0x00FF_0000);
    format.a_bit_mask = Some(0xFF00_0000);
    finish(dds, width, 4, levels)
}

/// Size of the header before the texels: 128 bytes for legacy files, 148 with the DX10 extension.
pub fn header_len(header: A8Header) -> usize {
    match header {
        A8Header::Legacy => 128,
        A8Header::Dx10 => 148,
    }
}

/// The largest number of levels a `width x height` texture may carry: a full chain to 1x1.
pub fn max_levels(width: u32, height: u32) -> u32 {
    sprig_runtime::format::sdf::full_mip_count(width, height)
}

/// Checks every level's length (in slice elements, `samples` per texel) against the chain.
fn check_levels(width: u32, height: u32, lengths: &[usize], samples: usize) -> Result<(), DdsError> {
    if width == 0 || height == 0 {
        return Err(DdsError::Empty { width, height });
    }
    if lengths.is_empty() {
        return Err(DdsError::NoLevels);
    }
    let max = max_levels(width, height);
    if lengths.len() > max as usize {
        return Err(DdsError::TooManyLevels { levels: lengths.len(), max, width, height });
    }
    for (index, &found) in lengths.iter().enumerate() {
        let (level_width, level_height) = sprig_runtime::format::sdf::level_size(width, height, index as u32);
        let expected = (level_width as usize)
            .checked_mul(level_height as usize)
            .and_then(|texels| texels.checked_mul(samples))
            .ok_or(DdsError::TooLarge)?;
        if found != expected {
            return Err(DdsError::LevelSize {
                level: index,
                width: level_width,
                height: level_height,
                expected,
                found,
            });
        }
    }
    Ok(())
}

fn check_byte_levels<L: AsRef<[u8]>>(width: u32, height: u32, levels: &[L], samples: usize) -> Result<(), DdsError> {
    let lengths: Vec<usize> = levels.iter().map(|level| level.as_ref().len()).collect();
    check_levels(width, height, &lengths, samples)
}

fn level_count(levels: usize) -> Option<u32> {
    // One level: no DDSD_MIPMAPCOUNT, mip count field 0 (as NVTT writes it).
    (levels > 1).then_some(levels as u32)
}

fn legacy(width: u32, height: u32, levels: usize, format: D3DFormat) -> Result<Dds, DdsError> {
    Dds::new_d3d(NewD3dParams { height, width, depth: None, format, mipmap_levels: level_count(levels), caps2: None })
        .map_err(|error| DdsError::Container(error.to_string()))
}

fn dx10(width: u32, height: u32, levels: usize, format: DxgiFormat) -> Result<Dds, DdsError> {
    let mut dds = Dds::new_dxgi(NewDxgiParams {
        height,
        width,
        depth: None,
        format,
        mipmap_levels: level_count(levels),
        array_layers: None,
        caps2: None,
        is_cubemap: false,
        resource_dimension: D3D10ResourceDimension::Texture2D,
        alpha_mode: AlphaMode::Unknown,
    })
    .map_err(|error| DdsError::Container(error.to_string()))?;
    // FOURCC only, no bit count: with DDPF_RGB some readers take the legacy path and read the DX10
    // extension as texels.
    let format = &mut dds.header.spf;
    format.flags = PixelFormatFlags::FOURCC;
    format.fourcc = Some(FourCC(FourCC::DX10));
    format.rgb_bit_count = None;
    (format.r_bit_mask, format.g_bit_mask, format.b_bit_mask, format.a_bit_mask) = (None, None, None, None);
    Ok(dds)
}

/// Serialises the header with the fields every format shares, then appends the texels of every
/// level: one allocation of the whole file, each texel copied once.
fn finish<L: AsRef<[u8]>>(dds: Dds, width: u32, bytes_per_texel: u32, levels: &[L]) -> Result<Vec<u8>, DdsError> {
    let texels = levels.iter().map(|level| level.as_ref().len()).sum();
    let mut out = header_bytes(dds, width, bytes_per_texel, texels)?;
    for level in levels {
        out.extend_from_slice(level.as_ref());
    }
    Ok(out)
}

/// The magic and headers, in a buffer with room for `texel_bytes` more.
fn header_bytes(mut dds: Dds, width: u32, bytes_per_texel: u32, texel_bytes: usize) -> Result<Vec<u8>, DdsError> {
    dds.header.pitch = Some(width.checked_mul(bytes_per_texel).ok_or(DdsError::TooLarge)?);
    dds.header.linear_size = None;
    dds.header.depth = None;
    let mut caps = Caps::TEXTURE;
    if dds.header.mip_map_count.is_some() {
        caps |= Caps::COMPLEX | Caps::MIPMAP;
    }
    dds.header.caps = caps;
    // ddsfile allocates zeroed texels for the container; the texels are appended instead.
    dds.data = Vec::new();
    let mut out = Vec::with_capacity(148 + texel_bytes);
    dds.write(&mut out).map_err(|error| DdsError::Container(error.to_string()))?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn texels_filled_in_place_give_the_bytes_of_the_copied_level() {
        for (width, height) in [(1, 1), (3, 5), (17, 1), (1, 9), (64, 33)] {
            let level: Vec<u8> = (0..width * height).map(|index| (index * 131 % 251) as u8).collect();
            for header in [A8Header::Legacy, A8Header::Dx10] {
                let copied = encode_a8(width, height, &[&level], header).expect("encode");
                let in_place = encode_a8_in_place(width, height, header, |texels| {
                    assert!(texels.iter().all(|&texel| texel == 0), "given zeroed");
                    texels.copy_from_slice(&level);
                })
                .expect("encode in place");
                assert!(in_place == copied, "{width}x{height} {header:?}");
                assert_eq!(in_place.len(), header_len(header) + level.len());
            }
        }
        assert_eq!(encode_a8_in_place(0, 4, A8Header::Legacy, |_| ()), Err(DdsError::Empty { width: 0, height: 4 }));
    }
}
