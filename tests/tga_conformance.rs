//! Every file of the TGA conformance set (`tests/data/tga/`: the TrueVision TGA 2.0 samples and
//! Pillow's test images, sources and licences in its README.md and NOTICE) decodes to its golden
//! image through sprig's decoder, or is refused with an error naming the file: the expected
//! failures, and the one documented gap of the `image` crate.

use std::path::{Path, PathBuf};

/// Files `image` 0.25 cannot decode although they are valid: 16-bit truecolor with 8 alpha bits
/// ("does not support the color type Unknown(16)"). sprig must refuse them cleanly.
const KNOWN_GAPS: [&str; 1] = ["pillow-misc/rgba16.tga"];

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
        if entry["expect_error"].as_bool() == Some(true) || KNOWN_GAPS.contains(&name) {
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
    assert_eq!(refused, 3, "two expected failures and one documented gap");
}
