//! The runtime's JSON loaders and scene validation: the first byte picks the format (scene,
//! plant, segment list, SDF sidecar), the rest is the file. A scene is loaded from a real file in
//! a private folder, so its references and the whole validation run.
#![no_main]

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use libfuzzer_sys::fuzz_target;
use sprig_runtime::format::{plant, scene, sdf};
use sprig_runtime::load::{LoadOptions, load_field, load_plant, load_scene, parse_json, validate_segment_list};

static FOLDER: OnceLock<PathBuf> = OnceLock::new();

fn folder() -> &'static Path {
    FOLDER.get_or_init(|| {
        let folder = std::env::temp_dir().join(format!("sprig-fuzz-runtime-json-{}", std::process::id()));
        std::fs::create_dir_all(&folder).expect("fuzz folder");
        folder
    })
}

fuzz_target!(|bytes: &[u8]| {
    let Some((&selector, file)) = bytes.split_first() else { return };
    let path = Path::new("fuzz.json");
    match selector % 4 {
        0 => {
            let scene_path = folder().join("fuzz.scene.json");
            std::fs::write(&scene_path, file).expect("write");
            let _ = load_scene(&scene_path, Some(folder()), LoadOptions::ALL);
            let _ = parse_json::<scene::Scene>(path, file, scene::SCENE_FORMAT, scene::SCENE_VERSION);
        }
        1 => {
            let plant_path = folder().join("fuzz.plant.json");
            std::fs::write(&plant_path, file).expect("write");
            let _ = load_plant(&plant_path, LoadOptions::ALL);
        }
        2 => {
            if let Ok(list) =
                parse_json::<plant::SegmentList>(path, file, plant::SEGMENT_LIST_FORMAT, plant::SEGMENT_LIST_VERSION)
            {
                let _ = validate_segment_list(path, &list);
            }
        }
        _ => {
            let sidecar_path = folder().join("fuzz.dds.json");
            std::fs::write(&sidecar_path, file).expect("write");
            let _ = load_field(&sidecar_path);
            let _ = parse_json::<sdf::SdfSidecar>(path, file, sdf::SDF_SIDECAR_FORMAT, sdf::SDF_SIDECAR_VERSION);
        }
    }
});
