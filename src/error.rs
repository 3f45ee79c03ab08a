//! Error kinds that decide the exit code: bad input is 2, a failed build or check is 1.

use std::fmt;
use std::path::Path;

/// Exit code of a run whose work failed (a conversion, a check).
pub const EXIT_FAILED: u8 = 1;
/// Exit code of bad usage or bad input (arguments, manifests, unreadable or invalid files).
pub const EXIT_BAD_INPUT: u8 = 2;

/// Something wrong with what the user gave sprig. Wrapped in `anyhow` context like any error; the
/// exit code is 2 when one of these is anywhere in the chain.
#[derive(Debug)]
pub struct InputError(pub String);

impl fmt::Display for InputError {
    fn fmt(&self, formatter: &mut fmt::Formatter<'_>) -> fmt::Result {
        formatter.write_str(&self.0)
    }
}

impl std::error::Error for InputError {}

/// Builds an input error as an `anyhow::Error`.
pub fn input_error(message: impl Into<String>) -> anyhow::Error {
    anyhow::Error::new(InputError(message.into()))
}

/// The error of a file the user named that cannot be read (bad input): "PATH: cannot read:
/// ERROR". Made for `map_err`: `std::fs::read(path).map_err(cannot_read(path))`.
pub fn cannot_read(path: &Path) -> impl FnOnce(std::io::Error) -> anyhow::Error {
    move |error| input_error(format!("{}: cannot read: {error}", path.display()))
}

/// The exit code for an error that ended a command.
pub fn exit_code_for(error: &anyhow::Error) -> u8 {
    if error.chain().any(|cause| cause.is::<InputError>()) { EXIT_BAD_INPUT } else { EXIT_FAILED }
}
