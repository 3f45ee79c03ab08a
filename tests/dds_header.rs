//! sprig's DDS files against the documented layout (DirectXTex `DDS.h`, `EncodeDDSHeader`), byte
//! by byte, and read back by `ddsfile`. `tests/dds_readers.rs` checks them with independent tools.

use sprig::dds::{self, A8Header, DdsError};

fn u32_at(bytes: &[u8], offset: usize) -> u32 {
    u32::from_le_bytes(bytes[offset..offset + 4].try_into().expect("4 bytes"))
}

/// The 128-byte legacy header (magic included), written out field by field from Microsoft's
/// `DDS_HEADER` and `DDS_PIXELFORMAT` reference.
#[allow(clippy::too_many_arguments)]
fn documented_header(
    flags: u32,
    height: u32,
    width: u32,
    pitch: u32,
    mip_count: u32,
    format_flags: u32,
    fourcc: u32,
    bit_count: u32,
    masks: [u32; 4],
    caps: u32,
) -> Vec<u8> {
    let mut fields = vec![0x2053_4444, 124, flags, height, width, pitch, 0, mip_count];
    fields.extend([0; 11]);
    fields.extend([32, format_flags, fourcc, bit_count]);
    fields.extend(masks);
    fields.extend([caps, 0, 0, 0, 0]);
    fields.iter().flat_map(|field: &u32| field.to_le_bytes()).collect()
}

fn dx10_extension(dxgi_format: u32) -> Vec<u8> {
    [dxgi_format, 3, 0, 1, 0].iter().flat_map(|field| field.to_le_bytes()).collect()
}

const DX10: u32 = 0x3031_5844;

fn chain(width: u32, height: u32, levels: u32, texel_bytes: usize) -> Vec<Vec<u8>> {
    (0..levels)
        .map(|level| {
            let (w, h) = ((width >> level).max(1), (height >> level).max(1));
            (0..(w * h) as usize * texel_bytes).map(|i| (i * 37 + level as usize * 50) as u8).collect()
        })
        .collect()
}

#[test]
fn legacy_a8_without_mips_has_the_documented_header() {
    let level = chain(16, 8, 1, 1);
    let bytes = dds::encode_a8(16, 8, &level, A8Header::Legacy).expect("encode");
    let header = documented_header(0x100F, 8, 16, 16, 0, 0x2, 0, 8, [0, 0, 0, 0xFF], 0x1000);
    assert_eq!(header.len(), 128);
    assert_eq!(&bytes[..128], &header[..]);
    assert_eq!(&bytes[128..], &level[0][..]);
}

#[test]
fn legacy_a8_with_a_full_chain_has_the_documented_header_and_level_layout() {
    let levels = chain(16, 8, 5, 1);
    let bytes = dds::encode_a8(16, 8, &levels, A8Header::Legacy).expect("encode");
    let header = documented_header(0x2100F, 8, 16, 16, 5, 0x2, 0, 8, [0, 0, 0, 0xFF], 0x401008);
    assert_eq!(&bytes[..128], &header[..]);
    // The research note's hex dump of the same header (gen_a8_dds.py, 16x8, 5 mips).
    assert_eq!(
        &bytes[..32],
        &[
            0x44, 0x44, 0x53, 0x20, 0x7c, 0, 0, 0, 0x0f, 0x10, 0x02, 0, 8, 0, 0, 0, 0x10, 0, 0, 0, 0x10, 0, 0, 0, 0, 0,
            0, 0, 5, 0, 0, 0
        ]
    );
    assert_eq!(bytes.len(), 128 + 128 + 32 + 8 + 2 + 1);
    assert_eq!(&bytes[128..], &levels.concat()[..]);
}

#[test]
fn dx10_a8_without_mips_has_fourcc_only_and_format_65() {
    let level = chain(16, 8, 1, 1);
    let bytes = dds::encode_a8(16, 8, &level, A8Header::Dx10).expect("encode");
    let mut expected = documented_header(0x100F, 8, 16, 16, 0, 0x4, DX10, 0, [0; 4], 0x1000);
    expected.extend(dx10_extension(dds::DXGI_A8_UNORM));
    assert_eq!(&bytes[..148], &expected[..]);
    assert_eq!(&bytes[148..], &level[0][..]);
    assert_eq!(dds::header_len(A8Header::Dx10), 148);
}

#[test]
fn dx10_a8_with_mips_carries_the_same_texels_as_the_legacy_file() {
    let levels = chain(100, 60, 7, 1);
    let legacy = dds::encode_a8(100, 60, &levels, A8Header::Legacy).expect("legacy");
    let dx10 = dds::encode_a8(100, 60, &levels, A8Header::Dx10).expect("dx10");
    let mut expected = documented_header(0x2100F, 60, 100, 100, 7, 0x4, DX10, 0, [0; 4], 0x401008);
    expected.extend(dx10_extension(dds::DXGI_A8_UNORM));
    assert_eq!(&dx10[..148], &expected[..]);
    assert_eq!(&dx10[148..], &legacy[128..]);
    // 100x60, 50x30, 25x15, 12x7, 6x3, 3x1, 1x1.
    assert_eq!(legacy.len() - 128, 6000 + 1500 + 375 + 84 + 18 + 3 + 1);
}

#[test]
fn r32_float_has_a_dx10_header_with_format_41_and_little_endian_texels() {
    let values = [0.5f32, -1.25, 3.0, 1e-3, -0.0, 7.5];
    let bytes = dds::encode_r32f(3, 2, &[&values[..]]).expect("encode");
    let mut expected = documented_header(0x100F, 2, 3, 12, 0, 0x4, DX10, 0, [0; 4], 0x1000);
    expected.extend(dx10_extension(dds::DXGI_R32_FLOAT));
    assert_eq!(&bytes[..148], &expected[..]);
    let texels: Vec<f32> = bytes[148..].chunks_exact(4).map(|b| f32::from_le_bytes(b.try_into().expect("4"))).collect();
    assert_eq!(texels, values);
}

#[test]
fn r32_float_with_mips_stores_every_level() {
    let levels: Vec<Vec<f32>> = (0..3).map(|level| vec![level as f32; (4 >> level) * (4 >> level)]).collect();
    let bytes = dds::encode_r32f(4, 4, &levels).expect("encode");
    assert_eq!(u32_at(&bytes, 8), 0x2100F);
    assert_eq!(u32_at(&bytes, 28), 3);
    assert_eq!(u32_at(&bytes, 108), 0x401008);
    assert_eq!(bytes.len(), 148 + 4 * (16 + 4 + 1));
}

#[test]
fn rgba8_has_a_legacy_header_with_rgba_masks() {
    let level = chain(5, 3, 1, 4);
    let bytes = dds::encode_rgba8(5, 3, &level).expect("encode");
    let masks = [0xFF, 0xFF00, 0xFF_0000, 0xFF00_0000];
    let expected = documented_header(0x100F, 3, 5, 20, 0, 0x41, 0, 32, masks, 0x1000);
    assert_eq!(&bytes[..128], &expected[..]);
    assert_eq!(&bytes[128..], &level[0][..]);
}

#[test]
fn ddsfile_reads_sprigs_files_back_with_the_right_format_and_data() {
    let levels = chain(16, 8, 5, 1);
    let legacy = ddsfile::Dds::read(&dds::encode_a8(16, 8, &levels, A8Header::Legacy).expect("a8")[..]).expect("read");
    assert_eq!(legacy.get_d3d_format(), Some(ddsfile::D3DFormat::A8));
    assert_eq!(legacy.get_num_mipmap_levels(), 5);
    assert_eq!(legacy.get_data(0).expect("data"), &levels.concat()[..]);

    let dx10 = ddsfile::Dds::read(&dds::encode_a8(16, 8, &levels, A8Header::Dx10).expect("a8")[..]).expect("read");
    assert_eq!(dx10.get_dxgi_format(), Some(ddsfile::DxgiFormat::A8_UNorm));

    let float = ddsfile::Dds::read(&dds::encode_r32f(2, 1, &[[1.0f32, 2.0]]).expect("r32f")[..]).expect("read");
    assert_eq!(float.get_dxgi_format(), Some(ddsfile::DxgiFormat::R32_Float));

    let rgba = ddsfile::Dds::read(&dds::encode_rgba8(2, 2, &chain(2, 2, 1, 4)).expect("rgba")[..]).expect("read");
    assert_eq!(rgba.get_d3d_format(), Some(ddsfile::D3DFormat::A8B8G8R8));
    assert_eq!(rgba.get_data(0).expect("data"), &chain(2, 2, 1, 4)[0][..]);
}

#[test]
fn wrong_level_sizes_and_overlong_chains_are_refused() {
    assert_eq!(
        dds::encode_a8(4, 4, &[vec![0u8; 15]], A8Header::Legacy),
        Err(DdsError::LevelSize { level: 0, width: 4, height: 4, expected: 16, found: 15 })
    );
    assert!(matches!(
        dds::encode_a8(4, 4, &chain(4, 4, 4, 1), A8Header::Legacy),
        Err(DdsError::TooManyLevels { levels: 4, max: 3, .. })
    ));
    assert!(matches!(dds::encode_rgba8(0, 4, &[Vec::<u8>::new()]), Err(DdsError::Empty { .. })));
    assert_eq!(dds::encode_r32f::<Vec<f32>>(4, 4, &[]), Err(DdsError::NoLevels));
}
