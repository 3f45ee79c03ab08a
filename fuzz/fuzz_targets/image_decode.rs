//! TGA and PNG decoding through sprig's entry point, with a pixel limit: any bytes give an image
//! within the limit or an error, never a panic or an allocation beyond the limit's worth.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;

/// 1 Mpixel: an RGBA decode is at most 4 MiB (plus the decoder's own buffers).
const MAX_PIXELS: u64 = 1 << 20;

fuzz_target!(|bytes: &[u8]| {
    // TGA has no magic number: the name picks the decoder, so try both.
    for name in ["fuzz.tga", "fuzz.png"] {
        if let Ok(image) = sprig::image_io::decode(bytes, Path::new(name), MAX_PIXELS) {
            assert!(u64::from(image.width()) * u64::from(image.height()) <= MAX_PIXELS);
        }
    }
});
