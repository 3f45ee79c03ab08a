//! Sample masks for the distance-field stage, written as uncompressed TGA (Pillow, among others,
//! misreads the RLE packets that cross scan lines which `image` writes): a terrain
//! silhouette (2048x1024), a mask of thin features and holes, and an antialiased plant.

use std::path::Path;

use anyhow::{Context, Result};
use sprig::image_io::encode_tga_gray;
use sprig::sdf::shapes::{self, Plant};

/// Writes the sample masks into `folder`.
pub fn generate(folder: &Path) -> Result<()> {
    crate::create_folder(folder)?;
    let (width, height) = (2048u32, 1024u32);
    // Rolling hills with an overhang and a cave: inside below a sum of sines, minus an ellipse.
    let terrain = image::GrayImage::from_fn(width, height, |x, y| {
        let (fx, fy) = (x as f64 + 0.5, y as f64 + 0.5);
        let t = fx / f64::from(width) * std::f64::consts::TAU;
        let ground =
            0.62 * f64::from(height) + 90.0 * (1.3 * t).sin() + 40.0 * (3.7 * t + 1.0).sin() + 15.0 * (9.1 * t).sin();
        let cave = ((fx - 1400.0) / 160.0).powi(2) + ((fy - 820.0) / 60.0).powi(2) < 1.0;
        image::Luma([if fy > ground && !cave { 255 } else { 0 }])
    });
    save(&terrain, &folder.join("terrain.tga"))?;

    // Thin features and holes: the plant (stalks about 3 px wide), 1 px lines at several angles,
    // a ring, and a block pierced by 1, 2 and 3 px holes.
    let size = 1024u32;
    let plant = Plant::new();
    let thin = image::GrayImage::from_fn(size, size, |x, y| {
        let (fx, fy) = (f64::from(x) + 0.5, f64::from(y) + 0.5);
        let in_plant = plant.signed_distance(fx / f64::from(size), fy / f64::from(size)) >= 0.0;
        let line = |angle: f64, cx: f64, cy: f64, length: f64| {
            let (sin, cos) = angle.to_radians().sin_cos();
            let (dx, dy) = (fx - cx, fy - cy);
            (dx * -sin + dy * cos).abs() <= 0.5 && (dx * cos + dy * sin).abs() <= length
        };
        let lines = line(0.0, 160.0, 80.0, 120.0)
            || line(23.7, 160.0, 140.0, 120.0)
            || line(45.0, 160.0, 220.0, 100.0)
            || line(90.0, 320.0, 160.0, 110.0);
        let ring = ((fx - 850.0).hypot(fy - 150.0) - 70.0).abs() <= 6.0;
        let block = (760.0..960.0).contains(&fx) && (860.0..1000.0).contains(&fy);
        let hole = |cx: f64, cy: f64, side: f64| (fx - cx).abs() < side / 2.0 && (fy - cy).abs() < side / 2.0;
        let holes = (0..6).any(|k| {
            let cx = 790.0 + 28.0 * f64::from(k);
            hole(cx, 900.0, 1.0) || hole(cx, 940.0, 2.0) || hole(cx, 975.0, 3.0)
        });
        image::Luma([if in_plant || lines || ring || (block && !holes) { 255 } else { 0 }])
    });
    save(&thin, &folder.join("thin-features.tga"))?;

    // The plant antialiased: 8 x 8 supersampled coverage as 8-bit gray.
    let (coverage, _) = shapes::silhouette_coverage(size as usize, 8);
    let antialiased = image::GrayImage::from_fn(size, size, |x, y| {
        image::Luma([(coverage.at(x as usize, y as usize) * 255.0).round() as u8])
    });
    save(&antialiased, &folder.join("antialiased.tga"))?;
    Ok(())
}

fn save(image: &image::GrayImage, path: &Path) -> Result<()> {
    let (width, height) = (image.width() as usize, image.height() as usize);
    let bytes =
        encode_tga_gray(width, height, image.as_raw()).with_context(|| format!("{}: cannot encode", path.display()))?;
    crate::write_file(path, bytes)
}
