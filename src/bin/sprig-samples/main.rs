//! `sprig-samples DIR`: regenerates the committed sample sources in `assets-src/` (masks, plant
//! paintings, traces). Deterministic: the same bytes on every run and machine.

mod masks;
mod plants;

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};

fn main() -> ExitCode {
    let Some(folder) = std::env::args_os().nth(1).map(PathBuf::from) else {
        eprintln!("usage: sprig-samples ASSETS_SRC_DIR");
        return ExitCode::from(2);
    };
    match masks::generate(&folder.join("masks")).and_then(|()| plants::generate(&folder.join("plants"))) {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("sprig-samples: error: {error:#}");
            ExitCode::FAILURE
        }
    }
}

/// Creates `folder` (and its parents).
fn create_folder(folder: &Path) -> Result<()> {
    std::fs::create_dir_all(folder).with_context(|| format!("{}: cannot create", folder.display()))
}

/// Writes `bytes` to `path`.
fn write_file(path: &Path, bytes: impl AsRef<[u8]>) -> Result<()> {
    std::fs::write(path, bytes).with_context(|| format!("{}: cannot write", path.display()))
}
