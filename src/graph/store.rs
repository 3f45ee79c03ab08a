//! Framing of sprig's own files in `build-out/.sprig/` (state, stat cache): a magic line, a format
//! version, a postcard payload and a blake3 checksum of the payload. A file that is missing,
//! truncated, corrupt or of another version is reported as such and never trusted.

use std::path::Path;

use serde::Serialize;
use serde::de::DeserializeOwned;

use super::disk::Disk;

/// Why a stored file could not be used.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Unusable {
    Missing,
    /// Present but unreadable: a message for the user.
    Invalid(String),
}

/// Reads a framed file; `magic` names the file type, `version` the payload layout.
pub fn load<T: DeserializeOwned>(disk: &dyn Disk, path: &Path, magic: &[u8], version: u32) -> Result<T, Unusable> {
    let bytes = match disk.read(path) {
        Ok(bytes) => bytes,
        Err(error) if error.kind() == std::io::ErrorKind::NotFound => return Err(Unusable::Missing),
        Err(error) => return Err(Unusable::Invalid(format!("cannot read it ({error})"))),
    };
    decode(&bytes, magic, version)
}

/// Decodes the bytes of a framed file.
pub fn decode<T: DeserializeOwned>(bytes: &[u8], magic: &[u8], version: u32) -> Result<T, Unusable> {
    decode_borrowed(bytes, magic, version)
}

/// [`decode`] into a value that may borrow strings from `bytes`.
pub fn decode_borrowed<'a, T: serde::Deserialize<'a>>(
    bytes: &'a [u8],
    magic: &[u8],
    version: u32,
) -> Result<T, Unusable> {
    let header = magic.len() + 4;
    if bytes.len() < header + 32 || !bytes.starts_with(magic) {
        return Err(Unusable::Invalid("not a sprig file of this kind".into()));
    }
    let found = u32::from_le_bytes([
        bytes[magic.len()],
        bytes[magic.len() + 1],
        bytes[magic.len() + 2],
        bytes[magic.len() + 3],
    ]);
    if found != version {
        return Err(Unusable::Invalid(format!("written in format {found}, this sprig uses {version}")));
    }
    let (payload, checksum) = bytes[header..].split_at(bytes.len() - header - 32);
    if blake3::hash(payload).as_bytes() != checksum {
        return Err(Unusable::Invalid("its checksum does not match (truncated or changed)".into()));
    }
    postcard::from_bytes(payload).map_err(|error| Unusable::Invalid(format!("cannot decode it ({error})")))
}

/// Encodes a framed file.
pub fn encode<T: Serialize>(value: &T, magic: &[u8], version: u32) -> anyhow::Result<Vec<u8>> {
    let payload = postcard::to_stdvec(value)?;
    let mut bytes = Vec::with_capacity(magic.len() + 4 + payload.len() + 32);
    bytes.extend_from_slice(magic);
    bytes.extend_from_slice(&version.to_le_bytes());
    bytes.extend_from_slice(&payload);
    bytes.extend_from_slice(blake3::hash(&payload).as_bytes());
    Ok(bytes)
}

/// Replaces a framed file atomically.
pub fn save<T: Serialize>(disk: &dyn Disk, path: &Path, value: &T, magic: &[u8], version: u32) -> anyhow::Result<()> {
    disk.write_atomic(path, &encode(value, magic, version)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn framed_files_round_trip_and_refuse_damage() {
        let value = vec![(String::from("a"), 7u64)];
        let bytes = encode(&value, b"test\n", 3).expect("encode");
        assert_eq!(decode::<Vec<(String, u64)>>(&bytes, b"test\n", 3), Ok(value));
        assert!(matches!(decode::<Vec<(String, u64)>>(&bytes, b"test\n", 4), Err(Unusable::Invalid(_))));
        assert!(matches!(decode::<Vec<(String, u64)>>(&bytes, b"else\n", 3), Err(Unusable::Invalid(_))));
        for cut in [0, 5, bytes.len() / 2, bytes.len() - 1] {
            assert!(
                matches!(decode::<Vec<(String, u64)>>(&bytes[..cut], b"test\n", 3), Err(Unusable::Invalid(_))),
                "cut {cut}"
            );
        }
        let mut flipped = bytes.clone();
        flipped[10] ^= 1;
        assert!(matches!(decode::<Vec<(String, u64)>>(&flipped, b"test\n", 3), Err(Unusable::Invalid(_))));
    }
}
