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

/// Turns any error into an input error (exit code 2), keeping its whole chain in the message: for
/// failures that can only come from what the user gave (a manifest that cannot be read, whatever
/// the reason).
pub fn as_input_error(error: anyhow::Error) -> anyhow::Error {
    input_error(format!("{error:#}"))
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

/// Values longer than this many characters (a path, a name) are shown cut in messages.
pub const MAX_SHOWN_VALUE: usize = 160;

/// `message` with every run of characters between spaces longer than [`MAX_SHOWN_VALUE`] cut to
/// its start and end, saying how long it was: an enormous path in a message stays readable.
pub fn cut_long_values(message: &str) -> String {
    const HEAD: usize = 100;
    const TAIL: usize = 40;
    let cut = |value: &str| {
        let count = value.chars().count();
        if count <= MAX_SHOWN_VALUE {
            return value.to_owned();
        }
        let head: String = value.chars().take(HEAD).collect();
        let tail: String = value.chars().skip(count - TAIL).collect();
        format!("{head}...({} characters cut)...{tail}", count - HEAD - TAIL)
    };
    message
        .split('\n')
        .map(|line| line.split(' ').map(cut).collect::<Vec<_>>().join(" "))
        .collect::<Vec<_>>()
        .join("\n")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn long_values_keep_their_ends_and_say_how_much_was_cut() {
        let path = format!("a/{}/z.tga", "b".repeat(1000));
        let message = format!("{path}: cannot read\nsecond line {path}");
        let shown = cut_long_values(&message);
        let head = format!("a/{}", "b".repeat(98));
        let first = format!("{head}...(869 characters cut)...{}/z.tga:", "b".repeat(33));
        let second = format!("{head}...(868 characters cut)...{}/z.tga", "b".repeat(34));
        assert_eq!(shown, format!("{first} cannot read\nsecond line {second}"));
        assert_eq!(cut_long_values("short words stay as they are"), "short words stay as they are");
    }
}
