//! The manifest loader: any text as `assets-src/sprig.toml` is planned into a graph or refused
//! with located diagnostics, never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use sprig::graph::manifest::ManifestSources;
use sprig::graph::plan::Graph;

fuzz_target!(|bytes: &[u8]| {
    let Ok(text) = std::str::from_utf8(bytes) else { return };
    let mut sources = ManifestSources::default();
    sources.add("assets-src/sprig.toml".into(), String::new(), text.to_owned());
    let _ = Graph::load_from(sources, sprig::graph::stages::builtin());
});
