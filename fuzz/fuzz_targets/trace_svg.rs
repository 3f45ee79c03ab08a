//! SVG hand traces through the whole trace stage: bounded work for any bytes (run with
//! `-rss_limit_mb` and `-timeout`, as `make fuzz` does).
#![no_main]

use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;

#[path = "trace_common.rs"]
mod trace_common;

static PAINTING: OnceLock<Vec<u8>> = OnceLock::new();

fuzz_target!(|bytes: &[u8]| {
    let painting = PAINTING.get_or_init(trace_common::painting);
    trace_common::trace(painting, "fuzz.svg", bytes);
});
