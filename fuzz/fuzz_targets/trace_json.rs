//! JSON hand traces through the whole trace stage: bounded work for any bytes.
#![no_main]

use libfuzzer_sys::fuzz_target;

#[path = "trace_common.rs"]
mod trace_common;

fuzz_target!(|bytes: &[u8]| trace_common::trace("fuzz.json", bytes));
