//! Sample masks for the distance-field stage: a terrain silhouette, thin features and holes, and an
//! antialiased shape.

use std::path::Path;

use anyhow::{Context, Result};

/// Writes the sample masks into `folder`.
pub fn generate(folder: &Path) -> Result<()> {
    std::fs::create_dir_all(folder).with_context(|| format!("{}: cannot create", folder.display()))?;
    let (width, height) = (2048u32, 1024u32);
    // Rolling hills: inside below a sum of sines.
    let terrain = image::GrayImage::from_fn(width, height, |x, y| {
        let t = x as f64 / width as f64 * std::f64::consts::TAU;
        let ground =
            0.62 * height as f64 + 90.0 * (1.3 * t).sin() + 40.0 * (3.7 * t + 1.0).sin() + 15.0 * (9.1 * t).sin();
        image::Luma([if (y as f64 + 0.5) > ground { 255 } else { 0 }])
    });
    terrain.save(folder.join("terrain.tga")).context("terrain.tga")?;
    Ok(())
}
