//! Loading build outputs: every layout the pipeline writes reads back exactly, and every way a
//! file can be wrong gives a typed error naming it.

mod support;

use sprig_runtime::format::plant::SEGMENT_LIST_VERSION;
use sprig_runtime::format::sdf::{self, SdfPayload};
use sprig_runtime::load::{self, DdsLayout, DdsTexels, LoadError, LoadOptions};
use support::*;

fn pattern(count: usize, level: usize) -> Vec<u8> {
    (0..count).map(|k| ((k * 37 + level * 50) & 0xFF) as u8).collect()
}

fn chain_texels(width: u32, height: u32, mips: u32) -> Vec<u8> {
    level_sizes(width, height, mips)
        .iter()
        .enumerate()
        .flat_map(|(level, (w, h))| pattern((w * h) as usize, level))
        .collect()
}

#[test]
fn legacy_and_dx10_a8_read_back_every_level_exactly() {
    let out = BuildOut::new();
    let texels = chain_texels(100, 60, 7);
    for (name, bytes, layout) in [
        ("legacy.dds", a8_legacy_dds(100, 60, 7, &texels), DdsLayout::A8Legacy),
        ("dx10.dds", a8_dx10_dds(100, 60, 7, &texels), DdsLayout::A8Dx10),
    ] {
        let path = out.write(name, &bytes);
        let texture = load::read_dds(&path).expect("read");
        assert_eq!((texture.layout, texture.width, texture.height, texture.mip_count), (layout, 100, 60, 7));
        assert_eq!(texture.texels, DdsTexels::A8(texels.clone()));
        let (offset, w, h) = texture.level_range(6);
        assert_eq!((w, h), (1, 1));
        assert_eq!(offset, texels.len() - 1);
    }
}

#[test]
fn r32f_reads_back_bit_exactly_and_rgba_keeps_its_byte_order() {
    let out = BuildOut::new();
    let values: Vec<f32> = (0..48).map(|k| (k as f32 - 20.0) * 0.731).collect();
    let path = out.write("f.dds", &r32f_dds(8, 6, 1, &values));
    let texture = load::read_dds(&path).expect("read");
    assert_eq!(texture.texels, DdsTexels::R32F(values));
    let pixels: Vec<u8> = (0..4 * 3 * 2).map(|k| k as u8).collect();
    let path = out.write("c.dds", &rgba_dds(3, 2, &pixels));
    let texture = load::read_dds(&path).expect("read");
    assert_eq!(texture.layout, DdsLayout::Rgba8);
    assert_eq!(texture.texels, DdsTexels::Rgba8(pixels));
}

#[test]
fn truncated_dds_files_say_how_many_bytes_are_missing() {
    let out = BuildOut::new();
    let full = a8_legacy_dds(16, 8, 5, &chain_texels(16, 8, 5));
    for (cut, what) in [(full.len() - 1, "the texels"), (100, "the DDS header")] {
        let path = out.write("cut.dds", &full[..cut]);
        match load::read_dds(&path) {
            Err(error @ LoadError::Truncated { .. }) => {
                assert_names(&path, &error);
                assert!(error.to_string().contains(what), "{error}");
            }
            other => panic!("expected a truncation error, got {other:?}"),
        }
    }
    let dx10 = a8_dx10_dds(4, 4, 1, &[0; 16]);
    let path = out.write("dx10.dds", &dx10[..140]);
    assert!(matches!(load::read_dds(&path), Err(LoadError::Truncated { what: "the DX10 header", .. })));
    let mut long = full.clone();
    long.push(0);
    let path = out.write("long.dds", &long);
    assert!(matches!(load::read_dds(&path), Err(LoadError::Dds { .. })));
    let path = out.write("not.dds", b"PNG!");
    assert!(matches!(load::read_dds(&path), Err(LoadError::Dds { .. })));
}

#[test]
fn an_a8_file_flagged_rgb_is_refused_as_directx_would() {
    let out = BuildOut::new();
    let path = out.write("bad.dds", &a8_unpatched_dds(4, 4, &[9; 16]));
    let error = load::read_dds(&path).expect_err("must refuse");
    assert!(error.to_string().contains("DDPF_ALPHA"), "{error}");
}

fn write_a8_field(out: &BuildOut, width: u32, height: u32, mips: u32, spread: f32) -> std::path::PathBuf {
    let values = field_levels(width, height, mips, &|x, y| 20.0 - ((x - 16.0).powi(2) + (y - 12.0).powi(2)).sqrt());
    let bytes = encode_levels(width, height, mips, spread, &values);
    out.write("sdf/t.dds", &a8_legacy_dds(width, height, mips, &bytes));
    out.write_json("sdf/t.dds.json", &sidecar("t.dds", SdfPayload::DdsA8, width, height, spread, mips))
}

#[test]
fn an_a8_field_decodes_every_level_with_its_own_spread() {
    let out = BuildOut::new();
    let path = write_a8_field(&out, 32, 24, 3, 8.0);
    let field = load::load_field(&path).expect("load");
    assert_eq!(field.levels.len(), 3);
    for (level, field) in field.levels.iter().enumerate() {
        let spread = sdf::level_spread(8.0, level as u32);
        assert_eq!(field.quantisation_step(), Some(sdf::a8_step(spread)));
        let scale = (1 << level) as f32;
        let (w, _) = sdf::level_size(32, 24, level as u32);
        for (k, &d) in field.distances().iter().enumerate() {
            let (x, y) = (((k as u32 % w) as f32 + 0.5) * scale, ((k as u32 / w) as f32 + 0.5) * scale);
            let exact = (20.0 - ((x - 16.0).powi(2) + (y - 12.0).powi(2)).sqrt()) / scale;
            if exact.abs() < spread {
                assert!((d - exact).abs() <= sdf::a8_step(spread) / 2.0 + 1e-5, "level {level} texel {k}");
            }
        }
    }
}

#[test]
fn sidecar_and_dds_disagreements_are_named() {
    let out = BuildOut::new();
    let path = write_a8_field(&out, 32, 24, 3, 8.0);
    let cases = [
        (sidecar("t.dds", SdfPayload::DdsA8, 32, 20, 8.0, 3), "the size"),
        (sidecar("t.dds", SdfPayload::DdsA8, 32, 24, 8.0, 2), "the mip count"),
        (sidecar("t.dds", SdfPayload::DdsA8Dx10, 32, 24, 8.0, 3), "the texel layout"),
        (sidecar("t.dds", SdfPayload::DdsR32F, 32, 24, 8.0, 3), "the texel layout"),
    ];
    for (bad, what) in cases {
        out.write_json("sdf/t.dds.json", &bad);
        match load::load_field(&path) {
            Err(error @ LoadError::Mismatch { .. }) => {
                assert!(error.to_string().contains(what), "{error}");
                assert_names(&path, &error);
            }
            other => panic!("expected a mismatch on {what}, got {other:?}"),
        }
    }
}

#[test]
fn bad_sidecar_values_and_versions_are_refused() {
    let out = BuildOut::new();
    let path = write_a8_field(&out, 32, 24, 1, 8.0);
    for spread in [0.0, -1.0, -1e-30] {
        out.write_json("sdf/t.dds.json", &sidecar("t.dds", SdfPayload::DdsA8, 32, 24, spread, 1));
        assert!(matches!(load::load_field(&path), Err(LoadError::OutOfRange { .. })), "spread {spread}");
    }
    // JSON has no NaN: serde_json writes it as null, which the reader refuses with its position.
    out.write_json("sdf/t.dds.json", &sidecar("t.dds", SdfPayload::DdsA8, 32, 24, f32::NAN, 1));
    let error = load::load_field(&path).expect_err("null spread");
    assert!(matches!(error, LoadError::Json { .. }) && error.to_string().contains("line"), "{error}");
    let mut other_version = sidecar("t.dds", SdfPayload::DdsA8, 32, 24, 8.0, 1);
    other_version.format_version = 99;
    out.write_json("sdf/t.dds.json", &other_version);
    assert!(matches!(load::load_field(&path), Err(LoadError::WrongVersion { found: 99, .. })));
    let mut other_format = sidecar("t.dds", SdfPayload::DdsA8, 32, 24, 8.0, 1);
    other_format.format = "sprig-scene".into();
    out.write_json("sdf/t.dds.json", &other_format);
    assert!(matches!(load::load_field(&path), Err(LoadError::WrongFormat { .. })));
    out.write_json("sdf/t.dds.json", &sidecar("t.tga", SdfPayload::TgaL8, 32, 24, 8.0, 1));
    let error = load::load_field(&path).expect_err("tga is not a runtime format");
    assert!(error.to_string().contains("not a runtime format"), "{error}");
    out.write_json("sdf/t.dds.json", &sidecar("../t.dds", SdfPayload::DdsA8, 32, 24, 8.0, 1));
    let error = load::load_field(&path).expect_err("escapes");
    assert!(error.to_string().contains("leaves the build folder"), "{error}");
}

#[test]
fn float_fields_with_impossible_distances_are_refused() {
    let out = BuildOut::new();
    for bad in [f32::NAN, f32::INFINITY, 1e6] {
        let mut values = vec![1.0f32; 16];
        values[6] = bad;
        out.write("sdf/f.dds", &r32f_dds(4, 4, 1, &values));
        let path = out.write_json("sdf/f.dds.json", &sidecar("f.dds", SdfPayload::DdsR32F, 4, 4, 8.0, 1));
        match load::load_field(&path) {
            Err(error @ LoadError::OutOfRange { .. }) => {
                assert!(error.to_string().contains("texel (2, 1)"), "{error}");
                assert_names(&out.path("sdf/f.dds"), &error);
            }
            other => panic!("expected out of range for {bad}, got {other:?}"),
        }
    }
}

#[test]
fn bad_segment_parameters_are_refused_with_their_name() {
    let out = BuildOut::new();
    type Edit = fn(&mut sprig_runtime::format::plant::Segment);
    let cases: [(&str, Edit); 9] = [
        ("mass", |s| s.mass = f32::NAN),
        ("mass", |s| s.mass = -0.1),
        ("mass", |s| s.mass = 0.0),
        ("stiffness", |s| s.stiffness = -3.0),
        ("damping", |s| s.damping = f32::INFINITY),
        ("length", |s| s.length = -1.0),
        ("growth_tau", |s| s.growth_tau = 0.0),
        ("growth_tau", |s| s.growth_tau = -0.5),
        ("relative_angle", |s| s.relative_angle = f32::NAN),
    ];
    let path = out.path("parts/p.segments.json");
    for (field, edit) in cases {
        let mut list = stem_part("p", 6);
        edit(&mut list.branches[1].segments[2]);
        // Validated in memory: a NaN cannot even be written as JSON (see below).
        match load::validate_segment_list(&path, &list) {
            Err(error @ LoadError::OutOfRange { .. }) => {
                let text = error.to_string();
                assert!(text.contains(&format!("branch 1 (\"side\") segment 2 {field}")), "{text}");
                assert_names(&path, &error);
            }
            other => panic!("{field}: expected out of range, got {other:?}"),
        }
    }
    let mut list = stem_part("p", 6);
    list.branches[1].segments[2].stiffness = -3.0;
    let path = out.write_json("parts/p.segments.json", &list);
    assert!(matches!(load::load_segment_list(&path), Err(LoadError::OutOfRange { .. })));
    list.branches[1].segments[2].mass = f32::NAN;
    let path = out.write_json("parts/p.segments.json", &list);
    let error = load::load_segment_list(&path).expect_err("null mass");
    assert!(matches!(error, LoadError::Json { .. }) && error.to_string().contains("line"), "{error}");
    let mut list = stem_part("p", 6);
    list.branches[1].parent = Some(5);
    let path = out.write_json("parts/p.segments.json", &list);
    assert!(matches!(load::load_segment_list(&path), Err(LoadError::OutOfRange { .. })));
    let mut list = stem_part("p", 6);
    list.format_version = SEGMENT_LIST_VERSION + 1;
    let path = out.write_json("parts/p.segments.json", &list);
    assert!(matches!(load::load_segment_list(&path), Err(LoadError::WrongVersion { .. })));
    let path = out.write("parts/p.segments.json", br#"{"format": "sprig-segments", "format_version": 1, "extra": 1}"#);
    assert!(matches!(load::load_segment_list(&path), Err(LoadError::Json { .. })));
}

#[test]
fn a_zero_length_segment_is_valid() {
    let out = BuildOut::new();
    let mut list = stem_part("p", 6);
    list.branches[0].segments[3].length = 0.0;
    let path = out.write_json("parts/p.segments.json", &list);
    assert!(load::load_segment_list(&path).is_ok());
}

#[test]
fn a_terrain_only_scene_reads_nothing_else() {
    let out = BuildOut::new();
    let (field, float_field) = out.terrain_fields("ground", 64, 32, 8.0, &ground(20.0));
    // A broken plant beside the scene must not matter: nothing references it.
    out.write("plants/broken.plant.json", b"{not json");
    let mut scene = scene("bare");
    scene.terrain = Some(terrain_ref(field, Some(float_field)));
    let path = out.scene(&scene);
    let loaded = load::load_scene(&path, Some(out.dir.path()), LoadOptions::default()).expect("load");
    assert!(loaded.plants.is_empty());
    let names: Vec<String> =
        loaded.files_read.iter().map(|p| p.file_name().expect("name").to_string_lossy().into_owned()).collect();
    assert_eq!(names, ["bare.scene.json", "ground.dds.json", "ground.dds"]);
    let terrain = loaded.terrain.expect("terrain");
    assert!(terrain.float_field.is_none());
    let loaded = load::load_scene(&path, Some(out.dir.path()), LoadOptions::ALL).expect("load");
    assert_eq!(loaded.files_read.len(), 5);
    assert!(loaded.terrain.expect("terrain").float_field.is_some());
}

#[test]
fn a_plant_used_many_times_is_loaded_once() {
    let out = BuildOut::new();
    let fern = out.plant("fern", &[&stem_part("fern-stem", 8), &stem_part("fern-frond", 5)], 4);
    let mut scene = scene("garden");
    scene.plants = (0..3).map(|k| instance(&fern, 10.0 + 20.0 * k as f32, 100.0)).collect();
    let path = out.scene(&scene);
    let loaded = load::load_scene(&path, Some(out.dir.path()), LoadOptions::ALL).expect("load");
    assert_eq!(loaded.plants.len(), 1);
    assert_eq!(loaded.instance_plants, vec![0, 0, 0]);
    assert_eq!(loaded.plants[0].parts.len(), 2);
    assert!(loaded.plants[0].parts.iter().all(|part| part.strip.is_some()));
}

#[test]
fn references_that_leave_the_build_folder_are_refused() {
    let out = BuildOut::new();
    for reference in ["../../outside.plant.json", "/etc/passwd"] {
        let mut scene = scene("escape");
        scene.plants = vec![sprig_runtime::format::scene::PlantInstance {
            plant: reference.into(),
            position: [0.0, 0.0],
            scale: 1.0,
            planted_at: 0.0,
        }];
        let path = out.scene(&scene);
        let error = load::load_scene(&path, Some(out.dir.path()), LoadOptions::default()).expect_err("escape");
        assert!(matches!(error, LoadError::Invalid { .. }), "{error}");
        assert_names(&path, &error);
    }
}

#[test]
fn a_strip_texture_of_the_wrong_size_is_named() {
    let out = BuildOut::new();
    let part = stem_part("stem", 6);
    let fern = out.plant("fern", &[&part], 0);
    out.write(&format!("parts/{}", part.strip.file), &rgba_dds(8, 8, &[0; 256]));
    let mut scene = scene("s");
    scene.plants = vec![instance(&fern, 0.0, 0.0)];
    let path = out.scene(&scene);
    let error = load::load_scene(&path, Some(out.dir.path()), LoadOptions::ALL).expect_err("strip size");
    assert!(matches!(error, LoadError::Mismatch { what: "the strip size", .. }), "{error}");
    // Without textures the same scene loads.
    assert!(load::load_scene(&path, Some(out.dir.path()), LoadOptions::default()).is_ok());
}

#[test]
fn scene_values_are_validated() {
    let out = BuildOut::new();
    let fern = out.plant("fern", &[&stem_part("stem", 6)], 0);
    let mut bad = scene("s");
    bad.plants = vec![instance(&fern, 0.0, 0.0)];
    bad.plants[0].scale = -1.0;
    let path = out.scene(&bad);
    assert!(matches!(
        load::load_scene(&path, Some(out.dir.path()), LoadOptions::default()),
        Err(LoadError::OutOfRange { .. })
    ));
    let mut bad = scene("s");
    bad.wind.as_mut().expect("wind").gust_period = 0.0;
    let path = out.scene(&bad);
    assert!(matches!(
        load::load_scene(&path, Some(out.dir.path()), LoadOptions::default()),
        Err(LoadError::OutOfRange { .. })
    ));
}

#[test]
fn a_part_preset_scales_the_mass_stiffness_and_damping_of_its_segments_only() {
    use sprig_runtime::format::plant::{PartPreset, Plant};
    let out = BuildOut::new();
    let (stem, frond) = (stem_part("fern-stem", 8), stem_part("fern-frond", 5));
    let relative = out.plant("fern", &[&stem, &frond], 4);
    let plant_path = out.path(&relative);
    let mut plant: Plant = serde_json::from_slice(&std::fs::read(&plant_path).expect("read")).expect("parse");
    plant.parts[1].preset = PartPreset { mass_scale: 2.0, stiffness_scale: 0.25, damping_scale: 0.5 };
    out.write_json(&relative, &plant);
    let mut scene = scene("garden");
    scene.plants = vec![instance(&relative, 10.0, 100.0)];
    let loaded = load::load_scene(&out.scene(&scene), Some(out.dir.path()), LoadOptions::default()).expect("load");
    let model = loaded.plants[0].model(&scene.plants[0]);
    let traced = |list: &sprig_runtime::format::plant::SegmentList| {
        list.branches.iter().flat_map(|b| b.segments.clone()).collect::<Vec<_>>()
    };
    let (stem_segments, frond_segments) = (traced(&stem), traced(&frond));
    assert_eq!(model.segments.len(), stem_segments.len() + frond_segments.len());
    for (simulated, segment) in model.segments.iter().zip(&stem_segments) {
        assert_eq!(
            (simulated.mass, simulated.stiffness, simulated.damping),
            (segment.mass, segment.stiffness, segment.damping)
        );
    }
    for (simulated, segment) in model.segments[stem_segments.len()..].iter().zip(&frond_segments) {
        assert_eq!(
            (simulated.mass, simulated.stiffness, simulated.damping),
            (2.0 * segment.mass, 0.25 * segment.stiffness, 0.5 * segment.damping)
        );
    }

    for bad in [0.0, -1.0, f32::NAN, f32::INFINITY] {
        let mut edited = plant.clone();
        edited.parts[1].preset.damping_scale = bad;
        let lists = [stem.clone(), frond.clone()];
        let error = load::validate_plant(&plant_path, &edited, &lists).expect_err("bad preset");
        assert!(error.to_string().contains("part 1 preset.damping_scale"), "{error}");
        assert_names(&plant_path, &error);
    }
}
