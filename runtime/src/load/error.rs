//! Why a build output could not be loaded, always naming the file.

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
    #[error("{path}: truncated: {what} needs {expected} bytes, the file has {found}")]
    Truncated { path: PathBuf, what: &'static str, expected: u64, found: u64 },
    #[error("{path}: not a DDS file this runtime reads: {message}")]
    Dds { path: PathBuf, message: String },
    #[error("{path}: the sidecar says {what} is {sidecar}, but {file} has {found}")]
    Mismatch { path: PathBuf, what: &'static str, sidecar: String, file: String, found: String },
    #[error("{path}: {what} is {value}, allowed: {allowed}")]
    OutOfRange { path: PathBuf, what: String, value: String, allowed: &'static str },
    #[error("{path}: {message}")]
    Invalid { path: PathBuf, message: String },
}

/// `Ok` when `holds`; otherwise the error that `what` is `value`, and what is allowed.
pub(super) fn ensure(
    path: &Path,
    holds: bool,
    what: impl Into<String>,
    value: impl ToString,
    allowed: &'static str,
) -> Result<(), LoadError> {
    if holds { Ok(()) } else { Err(LoadError::out_of_range(path, what, value.to_string(), allowed)) }
}

/// A finite number above zero.
pub(super) fn positive(value: f32) -> bool {
    value > 0.0 && value.is_finite()
}

/// A finite number of at least zero.
pub(super) fn non_negative(value: f32) -> bool {
    value >= 0.0 && value.is_finite()
}

impl LoadError {
    pub fn invalid(path: &Path, message: impl Into<String>) -> Self {
        Self::Invalid { path: path.to_path_buf(), message: message.into() }
    }

    pub(super) fn io(path: &Path) -> impl FnOnce(std::io::Error) -> Self + '_ {
        move |source| Self::Io { path: path.to_path_buf(), source }
    }

    pub(super) fn json(path: &Path) -> impl FnOnce(serde_json::Error) -> Self + '_ {
        move |error| Self::Json { path: path.to_path_buf(), message: error.to_string() }
    }

    pub(super) fn truncated(path: &Path, what: &'static str, expected: u64, found: u64) -> Self {
        Self::Truncated { path: path.to_path_buf(), what, expected, found }
    }

    pub(super) fn out_of_range(path: &Path, what: impl Into<String>, value: String, allowed: &'static str) -> Self {
        Self::OutOfRange { path: path.to_path_buf(), what: what.into(), value, allowed }
    }

    /// `path` says `what` is `sidecar`, but `file` has `found`.
    pub(super) fn mismatch(path: &Path, what: &'static str, sidecar: String, file: &Path, found: String) -> Self {
        Self::Mismatch { path: path.to_path_buf(), what, sidecar, file: file.display().to_string(), found }
    }

    /// The file the error is about.
    pub fn path(&self) -> &Path {
        match self {
            Self::Io { path, .. }
            | Self::Json { path, .. }
            | Self::WrongFormat { path, .. }
            | Self::WrongVersion { path, .. }
            | Self::Truncated { path, .. }
            | Self::Dds { path, .. }
            | Self::Mismatch { path, .. }
            | Self::OutOfRange { path, .. }
            | Self::Invalid { path, .. } => path,
        }
    }
}
