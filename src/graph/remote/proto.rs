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
    /// The file's bytes inlined in the entry (empty: not inlined, fetch `/cas/<digest>`). sprig
    /// inlines small outputs so that a download is one request; the blob is in the CAS as well.
    #[prost(bytes = "vec", tag = "5")]
    pub contents: Vec<u8>,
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
    #[prost(message, optional, tag = "9")]
    pub execution_metadata: Option<ExecutedActionMetadata>,
}

/// `build.bazel.remote.execution.v2.ExecutedActionMetadata`: sprig fills `worker` and
/// `virtual_execution_duration` (new in v2.3), the time the conversion took where it ran, which a
/// reader's cost model weighs against a download.
#[derive(Clone, PartialEq, Eq, prost::Message)]
pub struct ExecutedActionMetadata {
    #[prost(string, tag = "1")]
    pub worker: String,
    #[prost(message, optional, tag = "12")]
    pub virtual_execution_duration: Option<ProtoDuration>,
}

/// `google.protobuf.Duration`.
#[derive(Clone, Copy, PartialEq, Eq, prost::Message)]
pub struct ProtoDuration {
    #[prost(int64, tag = "1")]
    pub seconds: i64,
    #[prost(int32, tag = "2")]
    pub nanos: i32,
}

impl ProtoDuration {
    pub fn of(duration: std::time::Duration) -> Self {
        Self { seconds: duration.as_secs() as i64, nanos: duration.subsec_nanos() as i32 }
    }

    /// `None` for a negative or malformed duration (another client's, or damage).
    pub fn to_duration(self) -> Option<std::time::Duration> {
        let nanos = u32::try_from(self.nanos).ok().filter(|nanos| *nanos < 1_000_000_000)?;
        Some(std::time::Duration::new(u64::try_from(self.seconds).ok()?, nanos))
    }
}

/// Lowercase hex SHA-256, by table (a `format!` per byte cost about as much as hashing a small blob).
pub fn sha256_hex(bytes: &[u8]) -> String {
    hex(&Sha256::digest(bytes))
}

/// Lowercase hex of a digest's bytes.
pub fn hex(digest: &[u8]) -> String {
    const DIGITS: &[u8; 16] = b"0123456789abcdef";
    let mut text = String::with_capacity(2 * digest.len());
    for &byte in digest {
        text.push(char::from(DIGITS[usize::from(byte >> 4)]));
        text.push(char::from(DIGITS[usize::from(byte & 0x0f)]));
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
                contents: Vec::new(),
            }],
            exit_code: 0,
            stdout_raw: b"x".to_vec(),
            execution_metadata: None,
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
    fn execution_metadata_has_the_wire_bytes_the_proto_defines() {
        let result = ActionResult {
            execution_metadata: Some(ExecutedActionMetadata {
                worker: "w".into(),
                virtual_execution_duration: Some(ProtoDuration::of(std::time::Duration::new(1, 5))),
            }),
            ..ActionResult::default()
        };
        // ActionResult.execution_metadata (9, length-delimited) = 0x4a; worker (1) = 0x0a;
        // virtual_execution_duration (12, length-delimited) = 0x62; Duration.seconds (1, varint) =
        // 0x08, nanos (2, varint) = 0x10.
        let expected = [0x4a, 9, 0x0a, 1, b'w', 0x62, 4, 0x08, 1, 0x10, 5];
        assert_eq!(result.encode_to_vec(), expected);
        let decoded = ActionResult::decode(expected.as_slice()).expect("decode");
        let duration = decoded.execution_metadata.and_then(|meta| meta.virtual_execution_duration);
        assert_eq!(duration.and_then(ProtoDuration::to_duration), Some(std::time::Duration::new(1, 5)));
        assert_eq!(ProtoDuration { seconds: -1, nanos: 0 }.to_duration(), None);
        assert_eq!(ProtoDuration { seconds: 0, nanos: 1_000_000_000 }.to_duration(), None);
    }

    /// An entry with an inlined output: bytes written out by hand (`OutputFile.contents` is field
    /// 5, length-delimited: 0x2a), and the same bytes read by an independent reader, protoc's
    /// schema-less `--decode_raw` (Debian's protobuf-compiler; skipped when it is not installed
    /// unless SPRIG_REQUIRE_PEER_TOOLS is set).
    #[test]
    fn inlined_contents_have_the_wire_bytes_the_proto_defines() {
        let result = ActionResult {
            output_files: vec![OutputFile {
                path: "a".into(),
                digest: Some(Digest { hash: "ab".into(), size_bytes: 3 }),
                is_executable: false,
                contents: b"one".to_vec(),
            }],
            ..ActionResult::default()
        };
        let expected = [0x12, 16, 0x0a, 1, b'a', 0x12, 6, 0x0a, 2, b'a', b'b', 0x10, 3, 0x2a, 3, b'o', b'n', b'e'];
        let bytes = result.encode_to_vec();
        assert_eq!(bytes, expected);
        assert_eq!(ActionResult::decode(bytes.as_slice()).expect("decode"), result);

        let protoc = std::process::Command::new("protoc")
            .arg("--decode_raw")
            .stdin(std::process::Stdio::piped())
            .stdout(std::process::Stdio::piped())
            .spawn();
        let Ok(mut protoc) = protoc else {
            assert!(
                std::env::var_os("SPRIG_REQUIRE_PEER_TOOLS").is_none(),
                "protoc is not installed but SPRIG_REQUIRE_PEER_TOOLS is set (apt-get install protobuf-compiler)"
            );
            eprintln!("SKIPPED: protoc is not installed (apt-get install protobuf-compiler)");
            return;
        };
        std::io::Write::write_all(&mut protoc.stdin.take().expect("stdin"), &bytes).expect("write");
        let out = protoc.wait_with_output().expect("protoc");
        assert!(out.status.success());
        let text = String::from_utf8(out.stdout).expect("utf-8");
        assert_eq!(text, "2 {\n  1: \"a\"\n  2 {\n    1: \"ab\"\n    2: 3\n  }\n  5: \"one\"\n}\n");
    }

    #[test]
    fn unknown_fields_of_other_clients_are_skipped() {
        // exit_code 3 (field 4), an execution_metadata (9) holding only a worker_start_timestamp
        // (3) and a stderr_digest (8), neither of which sprig models.
        let bytes = [0x20, 3, 0x4a, 2, 0x1a, 0, 0x42, 0];
        let result = ActionResult::decode(bytes.as_slice()).expect("decode");
        assert_eq!(result.exit_code, 3);
        assert!(result.output_files.is_empty());
        assert_eq!(result.execution_metadata.expect("metadata").virtual_execution_duration, None);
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
