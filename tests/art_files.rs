//! Files as artists make them, through the `sprig` binary: coloured masks under either luma
//! weighting, and the DDS sidecar's description of every mip level.

use std::path::Path;
use std::process::Command;

fn sprig(folder: &Path, args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_sprig")).current_dir(folder).args(args).output().expect("sprig runs")
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).expect("read")).expect("json")
}

#[test]
fn luma_keeps_rec709_and_luma601_picks_rec601_in_the_mask_and_the_sidecar() {
    let folder = tempfile::tempdir().expect("temp");
    // A pure red disc on black: Rec. 709 luma 0.2126, Rec. 601 luma 0.299, so a threshold of
    // 0.25 keeps the disc only under Rec. 601.
    let image = image::RgbImage::from_fn(21, 17, |x, y| {
        let inside = (x as f32 - 10.0).hypot(y as f32 - 8.0) < 6.0;
        image::Rgb(if inside { [255, 0, 0] } else { [0, 0, 0] })
    });
    let disc_pixels = image.pixels().filter(|p| p[0] == 255).count() as u64;
    image.save(folder.path().join("red.png")).expect("png");
    let mut inside = Vec::new();
    for (channel, weights) in [("luma", "0.2126 R + 0.7152 G + 0.0722 B"), ("luma601", "0.299 R + 0.587 G + 0.114 B")] {
        let output = format!("{channel}.tga");
        let run = sprig(
            folder.path(),
            &["sdf", "red.png", "--channel", channel, "--threshold", "0.25", "-o", &output, "--json"],
        );
        assert!(run.status.success(), "{channel}: {}", String::from_utf8_lossy(&run.stderr));
        let summary: serde_json::Value = serde_json::from_slice(&run.stdout).expect("summary");
        inside.push(summary["inside_pixels"].as_u64().expect("inside_pixels"));
        let sidecar = json(&folder.path().join(format!("{output}.json")));
        assert_eq!(sidecar["channel"], channel);
        assert!(sidecar["coverage"].as_str().expect("coverage").contains(weights), "{sidecar}");
    }
    assert_eq!(inside, [0, disc_pixels]);
}
