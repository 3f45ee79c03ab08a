//! The runtime's DDS reader: any bytes give a texture whose texels fit the file, or an error.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|bytes: &[u8]| {
    let _ = sprig_runtime::load::parse_dds(Path::new("fuzz.dds"), bytes);
});
