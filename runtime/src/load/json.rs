//! Reading files and the JSON formats, with the format tag and version checked first.

use std::path::Path;

use super::error::LoadError;

/// Reads a whole file.
pub fn read_bytes(path: &Path) -> Result<Vec<u8>, LoadError> {
    std::fs::read(path).map_err(LoadError::io(path))
}

/// Reads and parses a JSON file, checking its `format` tag and version before the full parse so
/// that a file of another version gets a version error rather than a confusing field error.
pub fn read_json<T: serde::de::DeserializeOwned>(
    path: &Path,
    expected_format: &'static str,
    supported_version: u32,
) -> Result<T, LoadError> {
    let bytes = read_bytes(path)?;
    parse_json(path, &bytes, expected_format, supported_version)
}

/// [`read_json`] on bytes already in memory; `path` only names them in errors.
pub fn parse_json<T: serde::de::DeserializeOwned>(
    path: &Path,
    bytes: &[u8],
    expected_format: &'static str,
    supported_version: u32,
) -> Result<T, LoadError> {
    #[derive(serde::Deserialize)]
    struct Header {
        format: Option<String>,
        format_version: Option<u32>,
    }
    let header: Header = serde_json::from_slice(bytes).map_err(LoadError::json(path))?;
    let found = header.format.unwrap_or_default();
    if found != expected_format {
        return Err(LoadError::WrongFormat { path: path.to_path_buf(), found, expected: expected_format });
    }
    let version = header.format_version.unwrap_or(0);
    if version != supported_version {
        return Err(LoadError::WrongVersion { path: path.to_path_buf(), found: version, supported: supported_version });
    }
    serde_json::from_slice(bytes).map_err(LoadError::json(path))
}
