//! sprig's DDS files read by a decoder nobody here wrote: OpenImageIO (Debian's
//! `openimageio-tools`, which `.ci/run` installs) must list every mip level of a legacy A8 file
//! and decode each one to exactly sprig's bytes. When the tools are missing the test says so and
//! checks nothing else.

use std::path::Path;
use std::process::Command;

use sprig::sdf::{OutputKind, OutputRequest, SdfSettings, convert};

fn tool_available(name: &str) -> bool {
    Command::new(name).arg("--help").output().is_ok()
}

/// A 100x60 disc (non-power-of-two, 7 levels) converted with mips, and its level bytes.
fn disc_dds(header_dx10: bool) -> (Vec<u8>, Vec<Vec<u8>>) {
    let image = image::GrayImage::from_fn(100, 60, |x, y| {
        image::Luma([if (x as f32 - 41.3).hypot(y as f32 - 30.6) < 21.0 { 255 } else { 0 }])
    });
    let mut tga = Vec::new();
    image.write_to(&mut std::io::Cursor::new(&mut tga), image::ImageFormat::Tga).expect("encode");
    let settings = SdfSettings { mips: true, dx10: header_dx10, ..Default::default() };
    let request = OutputRequest { kind: OutputKind::Dds, file_name: "disc.dds".into() };
    let conversion = convert(&tga, Path::new("disc.tga"), &settings, &[request]).expect("convert");
    let bytes = conversion.files[0].payload.clone();
    let header = if header_dx10 { 148 } else { 128 };
    let mut levels = Vec::new();
    let mut offset = header;
    for level in 0..7 {
        let (w, h) = ((100usize >> level).max(1), (60usize >> level).max(1));
        levels.push(bytes[offset..offset + w * h].to_vec());
        offset += w * h;
    }
    assert_eq!(offset, bytes.len());
    (bytes, levels)
}

#[test]
fn openimageio_decodes_every_mip_level_of_sprigs_a8_dds_exactly() {
    if !tool_available("oiiotool") || !tool_available("iinfo") {
        // `.ci/run` installs the tools and sets this, so that CI cannot pass by skipping.
        assert!(
            std::env::var_os("SPRIG_REQUIRE_PEER_TOOLS").is_none(),
            "openimageio-tools is not installed but SPRIG_REQUIRE_PEER_TOOLS is set"
        );
        eprintln!(
            "SKIPPED: openimageio-tools (iinfo, oiiotool) is not installed, so sprig's DDS files were NOT \
             checked by an independent reader; install it with `apt-get install openimageio-tools`"
        );
        return;
    }
    let folder = tempfile::tempdir().expect("temp");
    let (bytes, levels) = disc_dds(false);
    let path = folder.path().join("disc.dds");
    std::fs::write(&path, &bytes).expect("write");
    let info = Command::new("iinfo").arg("-v").arg(&path).output().expect("iinfo");
    let info = String::from_utf8_lossy(&info.stdout);
    assert!(info.contains("1 channel"), "{info}");
    assert!(info.contains("MIP-map levels: 100x60 50x30 25x15 12x7 6x3 3x1 1x1"), "{info}");
    for (level, expected) in levels.iter().enumerate() {
        let out = folder.path().join(format!("level{level}.png"));
        let status = Command::new("oiiotool")
            .arg(&path)
            .args(["--selectmip", &level.to_string(), "-d", "uint8", "-o"])
            .arg(&out)
            .status()
            .expect("oiiotool");
        assert!(status.success(), "oiiotool failed on level {level}");
        let decoded = image::open(&out).expect("decoded level").to_luma8();
        assert_eq!(decoded.as_raw(), expected, "level {level} differs");
    }
}

#[test]
fn the_dx10_file_carries_the_texels_openimageio_validated_in_the_legacy_file() {
    // No reader here decodes A8 under a DX10 header: its payload must be the
    // legacy file's byte for byte, and ddsfile must report the DXGI format.
    let (legacy, _) = disc_dds(false);
    let (dx10, _) = disc_dds(true);
    assert_eq!(&dx10[148..], &legacy[128..]);
    let parsed = ddsfile::Dds::read(&dx10[..]).expect("read");
    assert_eq!(parsed.get_dxgi_format(), Some(ddsfile::DxgiFormat::A8_UNorm));
    assert_eq!(parsed.get_num_mipmap_levels(), 7);
}
