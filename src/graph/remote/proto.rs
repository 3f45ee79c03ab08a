//! The three messages of the remote-execution API (REAPI v2,
//! `build/bazel/remote/execution/v2/remote_execution.proto`) that sprig stores in the action
//! cache, with the field numbers of that file. Fields sprig does not use are left out; prost skips
//! them when decoding an entry another client wrote.

use sha2::{Digest as _, Sha256};

/// `build.bazel.remote.execution.v2.Digest`: a blob's lowercase hex SHA-256 and its size.
#[derive(Clone, PartialEq, Eq, prost::Message)]
pub struct Digest {
    #[prost(string, tag = "1")]
    pub hash: String,
    #[prost(int64, tag = "2")]
    pub size_bytes: i64,
}

impl Digest {
    /// The digest of `bytes`.
    pub fn of(bytes: &[u8]) -> Self {
        Self { hash: sha256_hex(bytes), size_bytes: bytes.len() as i64 }
    }

    /// Whether `bytes` are exactly what this digest names (size first: it is free).
    pub fn matches(&self, bytes: &[u8]) -> bool {
        self.size_bytes == bytes.len() as i64 && self.hash == sha256_hex(bytes)
    }

    /// A hash usable as a key: 64 lowercase hex digits (anything else would let an entry name a
    /// path of its choosing on the server).
    pub fn is_well_formed(&self) -> bool {
        self.hash.len() == 64 && self.hash.bytes().all(|byte| matches!(byte, b'0'..=b'9' | b'a'..=b'f'))
    }
}

/// `build.bazel.remote.execution.v2.OutputFile`.
#[derive(Clone, PartialEq, Eq, prost::Message)]
pub struct OutputFile {
    #[prost(string, tag = "1")]
    pub path: String,
    #[prost(message, optional, tag = "2")]
    pub digest: Option<Digest>,
    #[prost(bool, tag = "4")]
    pub is_executable: bool,
}

/// `build.bazel.remote.execution.v2.ActionResult`: the action cache's value.
#[derive(Clone, PartialEq, Eq, prost::Message)]
pub struct ActionResult {
    #[prost(message, repeated, tag = "2")]
    pub output_files: Vec<OutputFile>,
    #[prost(int32, tag = "4")]
    pub exit_code: i32,
    /// sprig keeps its own small JSON here (see `NodeMeta`): what the stage warned and the
    /// sources it read beyond its declared inputs.
    #[prost(bytes = "vec", tag = "5")]
    pub stdout_raw: Vec<u8>,
}

/// Lowercase hex SHA-256.
pub fn sha256_hex(bytes: &[u8]) -> String {
    let digest = Sha256::digest(bytes);
    let mut text = String::with_capacity(64);
    for byte in digest {
        text.push_str(&format!("{byte:02x}"));
    }
    text
}

#[cfg(test)]
mod tests {
    use prost::Message;

    use super::*;

    /// The bytes written out by hand from the protobuf wire format and the .proto's field numbers,
    /// so a wrong tag or type in the derive is caught independently of prost.
    #[test]
    fn an_action_result_has_the_wire_bytes_the_proto_defines() {
        let result = ActionResult {
            output_files: vec![OutputFile {
                path: "a".into(),
                digest: Some(Digest { hash: "ab".into(), size_bytes: 300 }),
                is_executable: false,
            }],
            exit_code: 0,
            stdout_raw: b"x".to_vec(),
        };
        // ActionResult.output_files (2, length-delimited) = 0x12; OutputFile.path (1) = 0x0a;
        // OutputFile.digest (2) = 0x12; Digest.hash (1) = 0x0a; Digest.size_bytes (2, varint) =
        // 0x10, 300 = 0xac 0x02; ActionResult.stdout_raw (5, length-delimited) = 0x2a.
        let digest = [0x0a, 2, b'a', b'b', 0x10, 0xac, 0x02];
        let mut file = vec![0x0a, 1, b'a', 0x12, digest.len() as u8];
        file.extend_from_slice(&digest);
        let mut expected = vec![0x12, file.len() as u8];
        expected.extend_from_slice(&file);
        expected.extend_from_slice(&[0x2a, 1, b'x']);
        assert_eq!(result.encode_to_vec(), expected);
        assert_eq!(ActionResult::decode(expected.as_slice()).expect("decode"), result);
    }

    #[test]
    fn unknown_fields_of_other_clients_are_skipped() {
        // exit_code 3 (field 4) and an execution_metadata (field 9) sprig does not model.
        let bytes = [0x20, 3, 0x4a, 2, 0x0a, 0];
        let result = ActionResult::decode(bytes.as_slice()).expect("decode");
        assert_eq!(result.exit_code, 3);
        assert!(result.output_files.is_empty());
    }

    #[test]
    fn digests_are_sha256_and_size() {
        // SHA-256("abc"), FIPS 180-2 appendix B.1.
        let digest = Digest::of(b"abc");
        assert_eq!(digest.hash, "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
        assert_eq!(digest.size_bytes, 3);
        assert!(digest.matches(b"abc"));
        assert!(!digest.matches(b"abd"));
        assert!(!digest.matches(b"ab"));
        assert!(digest.is_well_formed());
        assert!(!Digest { hash: "../../etc/passwd".into(), size_bytes: 0 }.is_well_formed());
    }
}
