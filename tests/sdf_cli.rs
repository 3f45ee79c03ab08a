//! `sprig sdf` end to end: outputs and sidecars, and bad input refused with exit 2 and nothing
//! written.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use sprig_runtime::format::sdf::{SdfPayload, SdfSidecar};

fn sprig(arguments: &[&str], folder: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_sprig")).args(arguments).current_dir(folder).output().expect("run sprig")
}

fn stderr(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

/// A 40x30 8-bit gray TGA holding a disc.
fn write_disc(folder: &Path, name: &str) -> PathBuf {
    let image = image::GrayImage::from_fn(40, 30, |x, y| {
        let inside = (x as f32 - 17.3).hypot(y as f32 - 14.6) < 9.0;
        image::Luma([if inside { 255 } else { 0 }])
    });
    let path = folder.join(name);
    image.save(&path).expect("save");
    path
}

fn files_in(folder: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(folder)
        .expect("list")
        .map(|entry| entry.expect("entry").file_name().into_string().expect("utf8"))
        .collect();
    names.sort();
    names
}

#[test]
fn every_output_kind_is_written_with_a_sidecar_that_describes_it() {
    let folder = tempfile::tempdir().expect("temp");
    write_disc(folder.path(), "disc.tga");
    let output = sprig(
        &["sdf", "disc.tga", "-o", "out/d.pfm", "-o", "out/d.tga", "-o", "out/d.dds", "-o", "out/d.r32f.dds", "--mips"],
        folder.path(),
    );
    assert!(output.status.success(), "{}", stderr(&output));
    let out = folder.path().join("out");
    assert_eq!(
        files_in(&out),
        ["d.dds", "d.dds.json", "d.pfm", "d.pfm.json", "d.r32f.dds", "d.r32f.dds.json", "d.tga", "d.tga.json"]
    );
    let sidecar: SdfSidecar =
        serde_json::from_slice(&std::fs::read(out.join("d.dds.json")).expect("read")).expect("sidecar parses");
    assert_eq!((sidecar.payload, sidecar.width, sidecar.height, sidecar.mip_count), (SdfPayload::DdsA8, 40, 30, 6));
    assert_eq!(sidecar.file, "d.dds");
    assert!(sidecar.source_hash.is_well_formed());
    let pfm: SdfSidecar = serde_json::from_slice(&std::fs::read(out.join("d.pfm.json")).expect("read")).expect("parse");
    assert_eq!((pfm.payload, pfm.mip_count), (SdfPayload::PfmF32, 1));

    // The TGA decodes to the same bytes the PFM encodes to.
    let (width, height, values) = sprig::pfm::decode(&std::fs::read(out.join("d.pfm")).expect("pfm")).expect("decode");
    let tga = image::open(out.join("d.tga")).expect("tga").to_luma8();
    assert_eq!((tga.width() as usize, tga.height() as usize), (width, height));
    for (byte, value) in tga.as_raw().iter().zip(values) {
        assert_eq!(*byte, sprig_runtime::format::sdf::encode_a8(value, 8.0));
    }
}

#[test]
fn outputs_are_byte_identical_across_runs_and_thread_counts() {
    let folder = tempfile::tempdir().expect("temp");
    write_disc(folder.path(), "disc.tga");
    let mut runs = Vec::new();
    for threads in ["1", "2", "3"] {
        for method in ["dead-reckoning", "exact"] {
            let name = format!("{method}-{threads}.dds");
            let output = Command::new(env!("CARGO_BIN_EXE_sprig"))
                .args(["sdf", "disc.tga", "--mips", "--method", method, "-o", &name])
                .current_dir(folder.path())
                .env("RAYON_NUM_THREADS", threads)
                .output()
                .expect("run");
            assert!(output.status.success(), "{}", stderr(&output));
            runs.push((method, std::fs::read(folder.path().join(&name)).expect("read")));
        }
    }
    for method in ["dead-reckoning", "exact"] {
        let bytes: Vec<_> = runs.iter().filter(|(m, _)| *m == method).map(|(_, bytes)| bytes).collect();
        assert!(bytes.windows(2).all(|pair| pair[0] == pair[1]), "{method}");
    }
}

#[test]
fn bad_input_exits_2_names_the_problem_and_writes_nothing() {
    let folder = tempfile::tempdir().expect("temp");
    let disc = write_disc(folder.path(), "disc.tga");
    let bytes = std::fs::read(&disc).expect("read");
    std::fs::write(folder.path().join("truncated.tga"), &bytes[..bytes.len() / 2]).expect("write");
    std::fs::write(folder.path().join("empty.tga"), b"").expect("write");
    std::fs::write(folder.path().join("garbage.png"), b"not a png at all").expect("write");
    let mut zero_sized = bytes[..18].to_vec();
    zero_sized[12..16].copy_from_slice(&[0, 0, 0, 0]);
    std::fs::write(folder.path().join("zero.tga"), &zero_sized).expect("write");
    let cases: &[(&[&str], &str)] = &[
        (&["sdf", "missing.tga", "-o", "out/f.tga"], "missing.tga"),
        (&["sdf", "truncated.tga", "-o", "out/f.tga"], "truncated.tga"),
        (&["sdf", "empty.tga", "-o", "out/f.tga"], "empty.tga: the file is empty"),
        (&["sdf", "garbage.png", "-o", "out/f.tga"], "garbage.png"),
        (&["sdf", "zero.tga", "-o", "out/f.tga"], "zero.tga"),
        (&["sdf", "disc.tga", "-o", "out/f.tga", "--max-pixels", "100"], "over the limit of 100 pixels"),
        (&["sdf", "disc.tga", "-o", "out/f.png"], "unknown output extension"),
        (&["sdf", "disc.tga", "-o", "out/f.tga", "--spread", "0"], "--spread 0"),
        (&["sdf", "disc.tga", "-o", "out/f.tga", "--spread", "-3"], "--spread -3"),
        (&["sdf", "disc.tga", "-o", "out/f.tga", "--spread", "NaN"], "--spread NaN"),
        (&["sdf", "disc.tga", "-o", "out/f.tga", "--threshold", "1.5"], "--threshold 1.5"),
        (&["sdf", "disc.tga", "-o", "out/f.tga", "--threshold", "-0.1"], "--threshold -0.1"),
        (&["sdf", "disc.tga", "-o", "out/f.tga", "--size", "80x60"], "only shrinks"),
        (&["sdf", "disc.tga", "-o", "out/f.tga", "--size", "20x3"], "aspect ratio"),
        (&["sdf", "disc.tga", "-o", "out/f.tga", "--downsample", "0"], "--downsample 0"),
        (&["sdf", "disc.tga", "-o", "out/f.tga", "--channel", "red"], "grayscale"),
        (&["sdf", "disc.tga", "-o", "out/f.tga", "--channel", "alpha"], "no alpha channel"),
        (&["sdf", "disc.tga", "-o", "out/f.tga", "-o", "out/f.tga"], "given twice"),
        (&["sdf", "disc.tga", "-o", "out/f.tga", "--size", "banana"], "WxH"),
    ];
    for (arguments, message) in cases {
        let output = sprig(arguments, folder.path());
        assert_eq!(output.status.code(), Some(2), "{arguments:?}: {}", stderr(&output));
        assert!(stderr(&output).contains(message), "{arguments:?}: {}", stderr(&output));
        assert!(!stderr(&output).contains("panicked"), "{arguments:?}: {}", stderr(&output));
        assert!(!folder.path().join("out").exists(), "{arguments:?} wrote something");
    }
}

#[test]
fn a_failed_run_leaves_an_existing_output_untouched() {
    let folder = tempfile::tempdir().expect("temp");
    write_disc(folder.path(), "disc.tga");
    std::fs::write(folder.path().join("f.tga"), b"previous").expect("write");
    let output = sprig(&["sdf", "disc.tga", "-o", "f.tga", "-o", "g.bmp"], folder.path());
    assert_eq!(output.status.code(), Some(2));
    assert_eq!(std::fs::read(folder.path().join("f.tga")).expect("read"), b"previous");
    assert_eq!(files_in(folder.path()), ["disc.tga", "f.tga"]);
}

#[test]
fn a_rerun_replaces_old_outputs_and_leaves_only_them() {
    let folder = tempfile::tempdir().expect("temp");
    write_disc(folder.path(), "disc.tga");
    let mut first = Vec::new();
    for name in ["f.dds", "f.tga"] {
        assert!(sprig(&["sdf", "disc.tga", "-o", name], folder.path()).status.success());
        first.push(std::fs::read(folder.path().join(name)).expect("read"));
        // Old outputs of another size are swapped out whole (the rerun's replace path).
        std::fs::write(folder.path().join(name), b"old").expect("write");
        std::fs::write(folder.path().join(format!("{name}.json")), b"old and longer than it").expect("write");
        assert!(sprig(&["sdf", "disc.tga", "-o", name], folder.path()).status.success());
        assert!(std::fs::read(folder.path().join(name)).expect("read") == *first.last().expect("first"), "{name}");
        let sidecar = std::fs::read_to_string(folder.path().join(format!("{name}.json"))).expect("sidecar");
        assert!(sidecar.contains(&format!("\"file\": \"{name}\"")), "{name}: {sidecar}");
    }
    assert_eq!(files_in(folder.path()), ["disc.tga", "f.dds", "f.dds.json", "f.tga", "f.tga.json"]);
}

#[test]
fn downsampling_reports_fidelity_and_rescales_distances_to_output_pixels() {
    let folder = tempfile::tempdir().expect("temp");
    let image = image::GrayImage::from_fn(256, 256, |x, y| {
        image::Luma([if (x as f32 - 127.7).hypot(y as f32 - 130.2) < 80.0 { 255 } else { 0 }])
    });
    image.save(folder.path().join("big.tga")).expect("save");
    let output = sprig(&["sdf", "big.tga", "--downsample", "8", "-o", "small.pfm", "--json"], folder.path());
    assert!(output.status.success(), "{}", stderr(&output));
    let summary: serde_json::Value = serde_json::from_slice(&output.stdout).expect("json summary");
    assert_eq!((summary["width"].as_u64(), summary["height"].as_u64()), (Some(32), Some(32)));
    let differing = summary["fidelity"]["float"]["differing_pixels"].as_u64().expect("fidelity");
    // A smooth disc survives 8x shrinking: only pixels right at the edge may flip.
    assert!(differing < 200, "{differing}");
    let (_, _, values) =
        sprig::pfm::decode(&std::fs::read(folder.path().join("small.pfm")).expect("pfm")).expect("pfm");
    // Texel (16, 16) has its centre at source (132, 132), 80 - 4.3 px inside: 9.46 output px.
    let centre = values[16 * 32 + 16];
    let expected = (80.0 - (132.0f32 - 127.7).hypot(132.0 - 130.2)) / 8.0;
    assert!((centre - expected).abs() < 0.1, "{centre} vs {expected}");
}
