//! The one place the runtime reads files. Every error names the file and what is wrong with it.

use std::path::{Path, PathBuf};

use thiserror::Error;

/// Why a build output could not be loaded.
#[derive(Debug, Error)]
pub enum LoadError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: not valid JSON for this format: {message}")]
    Json { path: PathBuf, message: String },
    #[error("{path}: format is {found:?}, expected {expected:?}")]
    WrongFormat { path: PathBuf, found: String, expected: &'static str },
    #[error(
        "{path}: format version {found} is not supported (this runtime reads version {supported}); rebuild the assets"
    )]
    WrongVersion { path: PathBuf, found: u32, supported: u32 },
    #[error("{path}: {message}")]
    Invalid { path: PathBuf, message: String },
}

impl LoadError {
    pub fn invalid(path: &Path, message: impl Into<String>) -> Self {
        Self::Invalid { path: path.to_path_buf(), message: message.into() }
    }
}

/// Reads a whole file.
pub fn read_bytes(path: &Path) -> Result<Vec<u8>, LoadError> {
    std::fs::read(path).map_err(|source| LoadError::Io { path: path.to_path_buf(), source })
}

/// Reads and parses a JSON file, checking its `format` tag and version before the full parse so
/// that a file of another version gets a version error rather than a confusing field error.
pub fn read_json<T: serde::de::DeserializeOwned>(
    path: &Path,
    expected_format: &'static str,
    supported_version: u32,
) -> Result<T, LoadError> {
    let bytes = read_bytes(path)?;
    #[derive(serde::Deserialize)]
    struct Header {
        format: Option<String>,
        format_version: Option<u32>,
    }
    let header: Header = serde_json::from_slice(&bytes)
        .map_err(|error| LoadError::Json { path: path.to_path_buf(), message: error.to_string() })?;
    let found = header.format.unwrap_or_default();
    if found != expected_format {
        return Err(LoadError::WrongFormat { path: path.to_path_buf(), found, expected: expected_format });
    }
    let version = header.format_version.unwrap_or(0);
    if version != supported_version {
        return Err(LoadError::WrongVersion { path: path.to_path_buf(), found: version, supported: supported_version });
    }
    serde_json::from_slice(&bytes)
        .map_err(|error| LoadError::Json { path: path.to_path_buf(), message: error.to_string() })
}
