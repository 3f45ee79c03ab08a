//! Pinned behaviour: the sample project built with `sprig build --all` must produce the same
//! output bytes (the content hashes of `build-out/manifest.json`), and every sample scene must
//! reach the same `World::state_hash` after a fixed number of steps, as recorded in
//! `tests/data/goldens/`. A change that stays self-consistent (both writer and reader move) is
//! caught here. After an intended change, regenerate with `SPRIG_BLESS=1 cargo test --test goldens`
//! and say why in the commit.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

mod graph_support;
use graph_support::copy_tree;

use sprig_runtime::load::{LoadOptions, load_scene};
use sprig_runtime::world::{World, WorldSettings};

/// Steps after which each scene's state hash is recorded (60 Hz: a step, a second, ten seconds).
const CHECKPOINTS: [u64; 3] = [1, 60, 600];

fn golden_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/goldens").join(name)
}

fn blessing() -> bool {
    std::env::var_os("SPRIG_BLESS").is_some_and(|value| value == "1")
}

/// Compares `actual` with the golden file, or rewrites the file under `SPRIG_BLESS=1`.
fn assert_golden(name: &str, actual: &BTreeMap<String, String>) {
    let path = golden_path(name);
    let mut text = serde_json::to_string_pretty(actual).expect("json");
    text.push('\n');
    if blessing() {
        std::fs::create_dir_all(path.parent().expect("folder")).expect("create tests/data/goldens");
        std::fs::write(&path, text).expect("write golden");
        return;
    }
    let expected: BTreeMap<String, String> = serde_json::from_slice(
        &std::fs::read(&path).unwrap_or_else(|error| panic!("{}: {error} (bless with SPRIG_BLESS=1)", path.display())),
    )
    .expect("golden json");
    let mut differences = Vec::new();
    for key in expected.keys().chain(actual.keys().filter(|key| !expected.contains_key(*key))) {
        let (want, got) = (expected.get(key), actual.get(key));
        if want != got {
            differences.push(format!("  {key}: golden {want:?}, now {got:?}"));
        }
    }
    assert!(
        differences.is_empty(),
        "{} differs from this build (regenerate with SPRIG_BLESS=1 only for an intended change):\n{}",
        path.display(),
        differences.join("\n")
    );
}

/// The committed samples, built into a temporary project with every asset.
fn build_samples() -> tempfile::TempDir {
    let project = tempfile::tempdir().expect("temporary folder");
    copy_tree(&Path::new(env!("CARGO_MANIFEST_DIR")).join("assets-src"), &project.path().join("assets-src"));
    let output = Command::new(env!("CARGO_BIN_EXE_sprig"))
        .args(["build", "--all", "--message-format", "json", "-C"])
        .arg(project.path())
        .output()
        .expect("run sprig build");
    assert!(output.status.success(), "sprig build failed: {}", String::from_utf8_lossy(&output.stderr));
    project
}

#[test]
fn the_sample_build_and_its_scenes_match_the_goldens() {
    let project = build_samples();
    let build_out = project.path().join("build-out");

    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(build_out.join("manifest.json")).expect("manifest")).expect("json");
    let outputs: BTreeMap<String, String> = manifest["outputs"]
        .as_array()
        .expect("outputs")
        .iter()
        .map(|output| {
            let path = output["path"].as_str().expect("path");
            let hash = output["hash"].as_str().expect("hash");
            // Independent of the manifest: the file on disk has the recorded hash.
            let bytes = std::fs::read(build_out.join(path)).expect("built file");
            assert_eq!(hash, format!("blake3:{}", blake3::hash(&bytes).to_hex()), "{path}");
            (path.to_string(), hash.to_string())
        })
        .collect();
    assert!(outputs.len() > 20, "the sample build writes every stage's outputs");
    assert_golden("build-outputs.json", &outputs);

    let mut scenes: Vec<PathBuf> = std::fs::read_dir(build_out.join("scenes"))
        .expect("scenes")
        .map(|entry| entry.expect("entry").path())
        .filter(|path| path.to_string_lossy().ends_with(".scene.json"))
        .collect();
    scenes.sort();
    assert_eq!(scenes.len(), 3, "hills, meadow and valley");
    let mut hashes = BTreeMap::new();
    for path in &scenes {
        let scene = load_scene(path, Some(&build_out), LoadOptions::ALL).expect("load scene");
        let mut world = World::from_scene(&scene, WorldSettings::default());
        assert!(world.build_errors.is_empty(), "{}: {:?}", path.display(), world.build_errors);
        for checkpoint in CHECKPOINTS {
            while world.steps() < checkpoint {
                world.step();
            }
            hashes.insert(format!("{}@{checkpoint}", scene.scene.name), format!("{:016x}", world.state_hash()));
        }
    }
    assert_golden("scene-state-hashes.json", &hashes);
}
