//! Every file of the TGA conformance set (`tests/data/tga/`: the TrueVision TGA 2.0 samples and
//! Pillow's test images, sources and licences in its README.md and NOTICE) decodes to its golden
//! image through sprig's decoder, or is refused with an error naming the file (the expected
//! failures).
//!
//! `tests/data/tga/sprig-made/` holds the flavours the `image` crate cannot read (colour-mapped
//! with alpha bits declared, 16-bit with an alpha bit), written by the writer below: raw and RLE,
//! bottom-left and top-left origins, odd sizes, TGA 2.0 footers. They decode to the writer's own
//! pixels, their colour matches OpenImageIO's decode, and their alpha matches Pillow's (recorded
//! offline in `sprig-made/pillow-alpha.json`; Pillow is not needed at test time).

use std::path::{Path, PathBuf};
use std::process::Command;

fn conformance_folder() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/tga")
}

#[test]
fn every_conformance_file_decodes_to_its_reference_or_is_refused_clearly() {
    let folder = conformance_folder();
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(folder.join("manifest.json")).expect("manifest")).expect("json");
    let files = manifest["files"].as_array().expect("files");
    assert_eq!(files.len(), 55);
    let (mut matched, mut refused, mut decoded_without_reference) = (0, 0, 0);
    for entry in files {
        let name = entry["file"].as_str().expect("file");
        let path = folder.join(name);
        let bytes = std::fs::read(&path).expect("read");
        let result = sprig::image_io::decode(&bytes, &path, 1 << 28);
        if entry["expect_error"].as_bool() == Some(true) {
            let error = result.expect_err(name);
            let file_name = path.file_name().and_then(|name| name.to_str()).expect("file name");
            assert!(format!("{error:#}").contains(file_name), "{name}: {error:#}");
            assert_eq!(sprig::error::exit_code_for(&error), 2, "{name}");
            refused += 1;
            continue;
        }
        let image = result.unwrap_or_else(|error| panic!("{name}: {error:#}"));
        let size = (u64::from(image.width()), u64::from(image.height()));
        let manifest_size = (entry["width"].as_u64().expect("width"), entry["height"].as_u64().expect("height"));
        assert_eq!(size, manifest_size, "{name}");
        let Some(reference) = entry["reference_png"].as_str() else {
            if name == "pillow-misc/rgba16.tga" {
                // 16-bit with an attribute bit. Pillow expects (172,0,255,255), (0,255,82,0): it
                // truncates v * 255 / 31 where sprig rounds (bit replication, as OpenImageIO:
                // 173), and it reads a set attribute bit as transparent, as GIMP does; sprig
                // reads it as alpha (1 = opaque), as the specification and Direct3D's A1R5G5B5.
                assert_eq!(image.to_rgba8().into_raw(), [173, 0, 255, 0, 0, 255, 82, 255], "{name}");
            }
            decoded_without_reference += 1;
            continue;
        };
        let expected = image::open(folder.join(reference)).expect("reference png").to_rgba8();
        let got = image.to_rgba8();
        assert_eq!(got.dimensions(), expected.dimensions(), "{name}");
        for (index, (a, b)) in got.pixels().zip(expected.pixels()).enumerate() {
            // As the manifest says: compare RGBA8, ignoring RGB where alpha is 0 in both.
            let same = if a[3] == 0 && b[3] == 0 { true } else { a == b };
            assert!(same, "{name}: pixel {index} is {a:?}, the reference {b:?}");
        }
        matched += 1;
    }
    assert_eq!(matched + refused + decoded_without_reference, 55);
    assert_eq!(refused, 2, "the two expected failures");
}

/// One flavour of the sprig-made set: how a pixel is stored, and what it must decode to.
#[derive(Clone, Copy)]
enum Flavour {
    /// 8-bit indices into a palette of `entry_bits` (16, 24 or 32), `alpha_bits` declared.
    ColourMapped { entry_bits: u8, alpha_bits: u8 },
    /// 16-bit ARGB1555 with one alpha bit declared; `attribute_zero` leaves every attribute bit 0.
    Truecolour16 { attribute_zero: bool },
}

/// A file of the set: flavour, size, compression, origin.
#[derive(Clone, Copy)]
struct MadeFile {
    flavour: Flavour,
    width: usize,
    height: usize,
    rle: bool,
    top_left: bool,
}

impl MadeFile {
    fn name(&self) -> String {
        let flavour = match self.flavour {
            Flavour::ColourMapped { entry_bits, alpha_bits } => format!("cm8-pal{entry_bits}-alpha{alpha_bits}"),
            Flavour::Truecolour16 { attribute_zero: false } => "tc16-alpha1".into(),
            Flavour::Truecolour16 { attribute_zero: true } => "tc16-alpha1-all-zero".into(),
        };
        let compression = if self.rle { "rle" } else { "raw" };
        let origin = if self.top_left { "tl" } else { "bl" };
        format!("{flavour}-{compression}-{origin}-{}x{}.tga", self.width, self.height)
    }
}

/// The palette of the colour-mapped files: 12 entries, RGBA (alpha ignored for 24-bit entries,
/// 0 or 255 for 16-bit ones).
fn palette_rgba(index: usize, entry_bits: u8) -> [u8; 4] {
    let i = index as u8;
    match entry_bits {
        16 => {
            let (r, g, b) = ((i * 5) % 32, (31 - i * 2) % 32, (i * 3 + 1) % 32);
            let expand = |v: u8| (v << 3) | (v >> 2);
            [expand(r), expand(g), expand(b), if i.is_multiple_of(3) { 0 } else { 255 }]
        }
        _ => [i.wrapping_mul(21), 250 - i * 17, i * 7 + 3, i.wrapping_mul(23).wrapping_add(5)],
    }
}

/// Stored bytes of one palette entry.
fn palette_bytes(rgba: [u8; 4], entry_bits: u8) -> Vec<u8> {
    match entry_bits {
        16 => {
            let v = (u16::from(rgba[3] >> 7) << 15)
                | (u16::from(rgba[0] >> 3) << 10)
                | (u16::from(rgba[1] >> 3) << 5)
                | u16::from(rgba[2] >> 3);
            v.to_le_bytes().to_vec()
        }
        24 => vec![rgba[2], rgba[1], rgba[0]],
        _ => vec![rgba[2], rgba[1], rgba[0], rgba[3]],
    }
}

const PALETTE_LENGTH: usize = 12;

/// Pixel (x, y) of the image (y from the top): its stored bytes and its decoded RGBA. Pairs of
/// equal pixels give the RLE encoder runs.
fn pixel(file: &MadeFile, x: usize, y: usize) -> (Vec<u8>, [u8; 4]) {
    match file.flavour {
        Flavour::ColourMapped { entry_bits, .. } => {
            let index = (x / 2 + 5 * y) % PALETTE_LENGTH;
            let mut rgba = palette_rgba(index, entry_bits);
            if entry_bits == 24 {
                rgba[3] = 255;
            }
            (vec![index as u8], rgba)
        }
        Flavour::Truecolour16 { attribute_zero } => {
            let (r, g, b) = (((x / 2) * 5 + y) % 32, (y * 7 + 3) % 32, ((x / 3) * 9) % 32);
            let alpha = !attribute_zero && !(x / 2 + y).is_multiple_of(3);
            let v = (u16::from(alpha) << 15) | ((r as u16) << 10) | ((g as u16) << 5) | b as u16;
            let expand = |v: usize| ((v << 3) | (v >> 2)) as u8;
            let a = if attribute_zero || alpha { 255 } else { 0 };
            (v.to_le_bytes().to_vec(), [expand(r), expand(g), expand(b), a])
        }
    }
}

/// Run-length packets over the whole pixel stream (packets may cross scan lines, as the
/// specification allows).
fn rle_encode(stream: &[Vec<u8>]) -> Vec<u8> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < stream.len() {
        let mut run = 1;
        while i + run < stream.len() && run < 128 && stream[i + run] == stream[i] {
            run += 1;
        }
        if run >= 2 {
            out.push(0x80 | (run - 1) as u8);
            out.extend_from_slice(&stream[i]);
            i += run;
            continue;
        }
        let start = i;
        while i < stream.len() && i - start < 128 && (i + 1 >= stream.len() || stream[i + 1] != stream[i]) {
            i += 1;
        }
        if i == start {
            i += 1;
        }
        out.push((i - start - 1) as u8);
        for value in &stream[start..i] {
            out.extend_from_slice(value);
        }
    }
    out
}

/// The file's bytes: header, palette, pixels (in the file's row order), TGA 2.0 footer without
/// an extension area.
fn write_tga(file: &MadeFile) -> Vec<u8> {
    let (image_type, depth, alpha_bits, palette) = match file.flavour {
        Flavour::ColourMapped { entry_bits, alpha_bits } => (1u8, 8u8, alpha_bits, Some(entry_bits)),
        Flavour::Truecolour16 { .. } => (2, 16, 1, None),
    };
    let image_type = if file.rle { image_type + 8 } else { image_type };
    let mut out = vec![0u8, u8::from(palette.is_some()), image_type];
    out.extend_from_slice(&0u16.to_le_bytes());
    out.extend_from_slice(&(if palette.is_some() { PALETTE_LENGTH as u16 } else { 0 }).to_le_bytes());
    out.push(palette.unwrap_or(0));
    out.extend_from_slice(&[0, 0, 0, 0]);
    out.extend_from_slice(&(file.width as u16).to_le_bytes());
    out.extend_from_slice(&(file.height as u16).to_le_bytes());
    out.push(depth);
    out.push(alpha_bits | if file.top_left { 0x20 } else { 0 });
    if let Some(entry_bits) = palette {
        for index in 0..PALETTE_LENGTH {
            out.extend(palette_bytes(palette_rgba(index, entry_bits), entry_bits));
        }
    }
    let mut stream = Vec::new();
    for row in 0..file.height {
        let y = if file.top_left { row } else { file.height - 1 - row };
        for x in 0..file.width {
            stream.push(pixel(file, x, y).0);
        }
    }
    if file.rle {
        out.extend(rle_encode(&stream));
    } else {
        out.extend(stream.concat());
    }
    out.extend_from_slice(&[0; 8]);
    out.extend_from_slice(b"TRUEVISION-XFILE.\0");
    out
}

fn made_files() -> Vec<MadeFile> {
    let flavours = [
        Flavour::ColourMapped { entry_bits: 24, alpha_bits: 8 },
        Flavour::ColourMapped { entry_bits: 32, alpha_bits: 8 },
        Flavour::ColourMapped { entry_bits: 16, alpha_bits: 1 },
        Flavour::Truecolour16 { attribute_zero: false },
        Flavour::Truecolour16 { attribute_zero: true },
    ];
    let mut files = Vec::new();
    for (index, flavour) in flavours.into_iter().enumerate() {
        for (variant, (rle, top_left)) in
            [(false, false), (false, true), (true, false), (true, true)].into_iter().enumerate()
        {
            let (width, height) = [(7, 5), (13, 3), (1, 9), (31, 17)][(index + variant) % 4];
            files.push(MadeFile { flavour, width, height, rle, top_left });
        }
    }
    files
}

fn made_folder() -> PathBuf {
    conformance_folder().join("sprig-made")
}

#[test]
fn the_sprig_made_files_are_what_the_writer_writes() {
    let folder = made_folder();
    let bless = std::env::var_os("SPRIG_BLESS").is_some();
    for file in made_files() {
        let path = folder.join(file.name());
        let bytes = write_tga(&file);
        if bless {
            std::fs::create_dir_all(&folder).expect("folder");
            std::fs::write(&path, &bytes).expect("write");
        }
        assert_eq!(std::fs::read(&path).unwrap_or_default(), bytes, "{} (SPRIG_BLESS=1 rewrites it)", file.name());
    }
}

#[test]
fn the_sprig_made_files_decode_to_the_writers_pixels_with_notes_where_alpha_holds_nothing() {
    for file in made_files() {
        let name = file.name();
        let path = made_folder().join(&name);
        let decoded = sprig::image_io::decode_with_notes(&write_tga(&file), &path, 1 << 28).expect(&name);
        let image = decoded.image;
        let expected: Vec<[u8; 4]> = (0..file.height)
            .flat_map(|y| (0..file.width).map(move |x| (x, y)))
            .map(|(x, y)| pixel(&file, x, y).1)
            .collect();
        let has_alpha = match file.flavour {
            Flavour::ColourMapped { entry_bits, .. } => entry_bits != 24,
            Flavour::Truecolour16 { attribute_zero } => !attribute_zero,
        };
        assert_eq!(image.color().has_alpha(), has_alpha, "{name}");
        let got: Vec<[u8; 4]> = image.to_rgba8().pixels().map(|p| p.0).collect();
        assert_eq!(got, expected, "{name}");
        let expect_note = matches!(
            file.flavour,
            Flavour::ColourMapped { entry_bits: 24, .. } | Flavour::Truecolour16 { attribute_zero: true }
        );
        assert_eq!(decoded.notes.len(), usize::from(expect_note), "{name}: {:?}", decoded.notes);
        assert!(decoded.notes.iter().all(|note| note.contains(&name) && note.contains("read as opaque")), "{name}");
        // The alpha of a 16-bit file is usable as coverage: 0 or 1 exactly.
        if has_alpha {
            let coverage = sprig::image_io::coverage(&image, sprig::image_io::Channel::Alpha, &path).expect("alpha");
            let alphas: Vec<f32> = expected.iter().map(|p| f32::from(p[3]) / 255.0).collect();
            assert_eq!(coverage.values, alphas, "{name}");
        }
    }
}

fn tool_available(name: &str) -> bool {
    Command::new(name).arg("--help").output().is_ok()
}

/// The RGB bytes of a binary PPM (P6, maxval 255).
fn ppm_rgb(bytes: &[u8]) -> (usize, usize, Vec<u8>) {
    let mut fields = Vec::new();
    let mut at = 0;
    while fields.len() < 4 {
        while bytes[at].is_ascii_whitespace() {
            at += 1;
        }
        let start = at;
        while !bytes[at].is_ascii_whitespace() {
            at += 1;
        }
        fields.push(String::from_utf8_lossy(&bytes[start..at]).into_owned());
    }
    assert_eq!((fields[0].as_str(), fields[3].as_str()), ("P6", "255"));
    let (width, height) = (fields[1].parse().expect("width"), fields[2].parse().expect("height"));
    (width, height, bytes[at + 1..].to_vec())
}

#[test]
fn openimageio_reads_the_same_colour_from_every_sprig_made_file() {
    if !tool_available("oiiotool") {
        assert!(
            std::env::var_os("SPRIG_REQUIRE_PEER_TOOLS").is_none(),
            "openimageio-tools is not installed but SPRIG_REQUIRE_PEER_TOOLS is set"
        );
        eprintln!("SKIPPED: oiiotool is not installed, so the sprig-made TGA files were NOT checked by it");
        return;
    }
    let scratch = tempfile::tempdir().expect("temp");
    for file in made_files() {
        let name = file.name();
        let path = made_folder().join(&name);
        let out = scratch.path().join(format!("{name}.ppm"));
        // OpenImageIO 2.4 reads these as RGB (it drops 16-bit attribute bits and palette alpha),
        // so it checks colour, row order and RLE; alpha is checked against Pillow below.
        let status = Command::new("oiiotool")
            .arg(&path)
            .args(["--ch", "R,G,B", "-d", "uint8", "-o"])
            .arg(&out)
            .output()
            .expect("oiiotool");
        assert!(status.status.success(), "{name}: {}", String::from_utf8_lossy(&status.stderr));
        let (width, height, rgb) = ppm_rgb(&std::fs::read(&out).expect("ppm"));
        assert_eq!((width, height), (file.width, file.height), "{name}");
        let image = sprig::image_io::decode(&std::fs::read(&path).expect("read"), &path, 1 << 28).expect(&name);
        assert_eq!(image.to_rgb8().into_raw(), rgb, "{name}");
    }
}

#[test]
fn pillow_reads_the_same_alpha_up_to_the_attribute_bit_polarity() {
    // Recorded offline with Pillow 13 (`sprig-made/pillow_alpha.py`): per file, the alpha bytes
    // top row first, as hex (255 where Pillow gives no alpha). Pillow (like GIMP) reads a 16-bit
    // attribute bit of 1 as transparent, sprig as opaque (the specification's "alpha", Direct3D's
    // A1R5G5B5), so there Pillow's alpha must be exactly the inverse of sprig's; where every bit
    // is 0 both read the file as opaque.
    let recorded: serde_json::Value =
        serde_json::from_slice(&std::fs::read(made_folder().join("pillow-alpha.json")).expect("pillow-alpha.json"))
            .expect("json");
    for file in made_files() {
        let name = file.name();
        let path = made_folder().join(&name);
        let image = sprig::image_io::decode(&std::fs::read(&path).expect("read"), &path, 1 << 28).expect(&name);
        let pillow = recorded[name.as_str()]["alpha"].as_str().expect("recorded");
        let attribute_bit_alpha = matches!(
            file.flavour,
            Flavour::ColourMapped { entry_bits: 16, .. } | Flavour::Truecolour16 { attribute_zero: false }
        );
        let ours: String = image
            .to_rgba8()
            .pixels()
            .map(|p| format!("{:02x}", if attribute_bit_alpha { 255 - p[3] } else { p[3] }))
            .collect();
        assert_eq!(ours, pillow, "{name}");
    }
}
