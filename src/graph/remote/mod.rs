//! A shared cache over Bazel's HTTP remote-cache protocol (docs/remote-cache.md): CI converts
//! once and uploads, every desk and runner downloads instead of converting again.
//!
//! A node's key (blake3, [`crate::graph::key`]) already names a conversion completely; its action
//! key on the server is the SHA-256 of that key under a sprig-only prefix ([`action_hash`]). The
//! action cache holds a REAPI `ActionResult` ([`proto`]): one `OutputFile` per declared output
//! with the SHA-256 digest of its bytes, which live in the CAS under that digest, so identical
//! outputs are stored once. Every blob is checked against its digest before anything is written.
//!
//! - [`BlobStore`]: the two key spaces, over HTTP ([`http::HttpStore`]) or, in tests, in memory.
//! - [`lookup`] and [`store`]: one node's entry, read and verified, or written (blobs first,
//!   the action entry last, so a reader never meets an entry whose blobs are not there yet).
//!   [`read_entry`] reads the entry alone, [`Entry::complete`] fetches the blobs it does not inline.
//! - [`chain_action_hash`]: where the same entry is stored by the node's chain key, so that a
//!   reader finds a whole chain at once (its [`NodeMeta::key`] says which node key it was made for).
//! - [`cost`]: whether a node is worth asking for, or cheaper to convert than to download.
//! - [`Gate`]: at most [`Remote::jobs`] requests in flight for a build, whatever `-j` is (a request
//!   waits on the network, not on a core), and none once the build has given up on the server.

pub mod cost;
pub mod http;
pub mod proto;

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;

use prost::Message as _;
use serde::{Deserialize, Serialize};

use crate::graph::files::Hash;
use proto::{ActionResult, Digest, ExecutedActionMetadata, OutputFile, ProtoDuration};

/// The action cache (`ac`) or the content-addressed store (`cas`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Space {
    Ac,
    Cas,
}

impl Space {
    pub fn name(self) -> &'static str {
        match self {
            Space::Ac => "ac",
            Space::Cas => "cas",
        }
    }
}

/// Why the server could not be used: a message for the user (never holding credentials).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StoreError(pub String);

impl std::fmt::Display for StoreError {
    fn fmt(&self, formatter: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        formatter.write_str(&self.0)
    }
}

/// Where entries and blobs are kept: `GET` (`None` when absent), `HEAD` and `PUT` by key.
pub trait BlobStore: Send + Sync + std::fmt::Debug {
    /// At most `limit` bytes: a longer answer is an error.
    fn get(&self, space: Space, hash: &str, limit: u64) -> Result<Option<Vec<u8>>, StoreError>;
    /// [`BlobStore::get`] into `sink` as the bytes arrive (a blob need never be whole in memory);
    /// `false` when absent. A failure of `sink` ends the request as an error too.
    fn get_to(&self, space: Space, hash: &str, limit: u64, sink: &mut dyn std::io::Write) -> Result<bool, StoreError> {
        let Some(bytes) = self.get(space, hash, limit)? else { return Ok(false) };
        sink.write_all(&bytes).map_err(|error| StoreError(format!("the answer could not be kept ({error})")))?;
        Ok(true)
    }
    /// Whether the key is there (a `HEAD`), without its bytes.
    fn contains(&self, space: Space, hash: &str) -> Result<bool, StoreError>;
    fn put(&self, space: Space, hash: &str, bytes: &[u8]) -> Result<(), StoreError>;
}

/// The remote cache a build uses.
#[derive(Debug, Clone)]
pub struct Remote {
    pub store: Arc<dyn BlobStore>,
    /// Upload what this machine converts (CI); off on desks, so that a machine whose conversion
    /// differs cannot poison everyone's cache.
    pub upload: bool,
    /// How messages name the server (the URL, without credentials).
    pub display: String,
    /// A read-only build converts the nodes predicted to be cheaper than a download without
    /// asking ([`cost`]); off, it asks for every node. Uploading builds always ask.
    pub cost_model: bool,
    /// An uploading build inlines outputs of at most this many bytes in their entries
    /// ([`INLINE_FILE_LIMIT`]; 0: none).
    pub inline_bytes: usize,
    /// Requests in flight at once (`--remote-jobs`): lookups, downloads and uploads run on this
    /// many connections beside the `-j` local jobs.
    pub jobs: usize,
}

/// Requests in flight at once unless `--remote-jobs` says otherwise: enough to hide a 20 ms round
/// trip behind a conversion of a few milliseconds, few enough for one nginx worker's defaults.
pub const DEFAULT_JOBS: usize = 16;

impl Remote {
    /// A remote cache over HTTP(S); `roots`: PEM certificates to trust instead of the Mozilla roots.
    pub fn http(
        url: &str,
        upload: bool,
        auth: &http::Auth,
        timeouts: http::Timeouts,
        roots: Option<&[u8]>,
        jobs: usize,
    ) -> Result<Self, String> {
        let jobs = jobs.max(1);
        let store = http::HttpStore::new(url, auth, timeouts, roots, jobs)?;
        Ok(Self {
            store: Arc::new(store),
            upload,
            display: url.trim_end_matches('/').to_owned(),
            cost_model: true,
            inline_bytes: INLINE_FILE_LIMIT,
            jobs,
        })
    }
}

/// The largest action-cache entry sprig reads (an entry lists a node's few outputs, and inlines
/// at most [`INLINE_ENTRY_BUDGET`] of their bytes).
const ACTION_LIMIT: u64 = 1 << 20;

/// An uploaded output of at most this many bytes is inlined in its action entry (REAPI
/// `OutputFile.contents`) as well as stored in the CAS, so that a reader downloads the node with
/// one request instead of one plus one per output. Chosen by measurement
/// (docs/perf/remote-cache.md, 2026-12-20 afternoon); `SPRIG_REMOTE_INLINE_BYTES` overrides it.
pub const INLINE_FILE_LIMIT: usize = 128 << 10;

/// At most this many bytes are inlined in one entry, whatever the per-file limit: well under the
/// 1 MiB every reader accepts (`ACTION_LIMIT`).
pub const INLINE_ENTRY_BUDGET: usize = 256 << 10;

/// Domain separation: no Bazel action digest (the SHA-256 of an `Action` message) can equal it.
const ACTION_CONTEXT: &[u8] = b"sprig asset graph node, remote cache version 1\0";

/// The action-cache key of a node key: lowercase hex SHA-256 of the prefix and the key.
pub fn action_hash(node_key: &Hash) -> String {
    prefixed_sha256(ACTION_CONTEXT, node_key)
}

/// Lowercase hex SHA-256 of `context` followed by `key`.
fn prefixed_sha256(context: &[u8], key: &Hash) -> String {
    let mut bytes = Vec::with_capacity(context.len() + key.len());
    bytes.extend_from_slice(context);
    bytes.extend_from_slice(key);
    proto::sha256_hex(&bytes)
}

/// Domain separation of chain entries ([`chain_action_hash`]) from node entries.
const CHAIN_CONTEXT: &[u8] = b"sprig asset graph chain, remote cache version 1\0";

/// The action-cache key under which an uploader also stores a node's entry by its chain key
/// ([`crate::graph::key::KeyParts::chain_key`]), so that a reader finds a whole chain at once.
pub fn chain_action_hash(chain_key: &Hash) -> String {
    prefixed_sha256(CHAIN_CONTEXT, chain_key)
}

/// What sprig keeps beside the outputs (JSON in the entry's `stdout_raw`): what the stage warned,
/// the sources it read beyond its declared inputs (stored path, blake3 hex), which a reader must
/// have with the same bytes for the entry to apply, and the node key the entry was made for
/// (blake3 hex), which an entry found by its chain key must match.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct NodeMeta {
    #[serde(default)]
    pub warnings: Vec<String>,
    #[serde(default)]
    pub extra_inputs: Vec<(String, String)>,
    /// Absent in entries written before chain keys.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub key: Option<String>,
}

/// A node's entry, read back and verified.
#[derive(Debug, PartialEq, Eq)]
pub enum Lookup {
    /// No entry, or one whose blobs the server no longer has (an LRU cache evicts them).
    Miss,
    /// Every declared output's bytes, in declared order, each matching its digest; and how long
    /// the conversion took where the entry was made, if it says.
    Hit { files: Vec<Vec<u8>>, meta: NodeMeta, conversion: Option<Duration> },
}

/// A node's action entry, read and checked against the node's declared outputs, with the bytes it
/// inlines verified; the other blobs are fetched by [`Entry::complete`].
#[derive(Debug, PartialEq, Eq)]
pub struct Entry {
    /// Per declared output, in declared order: its path, digest, and its verified bytes when the
    /// entry inlines them (or the file is empty, which needs none).
    outputs: Vec<(String, Digest, Option<Vec<u8>>)>,
    pub meta: NodeMeta,
    pub conversion: Option<Duration>,
}

impl Entry {
    /// Per declared output, in declared order: its digest, and its verified bytes when the entry
    /// inlines them (or the file is empty); the others are in the CAS under their digest.
    pub fn outputs(&self) -> impl Iterator<Item = (&Digest, Option<&[u8]>)> {
        self.outputs.iter().map(|(_, digest, inlined)| (digest, inlined.as_deref()))
    }

    /// The entry again, naming `key` (blake3 text) as the node key it is for, to store under the
    /// node's chain action when an older cache lacks it: the same outputs and inlined bytes.
    pub fn encode_for(&self, key: &str) -> Result<Vec<u8>, StoreError> {
        let output_files = self
            .outputs
            .iter()
            .map(|(path, digest, inlined)| OutputFile {
                path: path.clone(),
                digest: Some(digest.clone()),
                is_executable: false,
                contents: inlined.clone().unwrap_or_default(),
            })
            .collect();
        let meta = NodeMeta { key: Some(key.to_owned()), ..self.meta.clone() };
        encode_entry(output_files, &meta, self.conversion.unwrap_or_default())
    }

    /// The bytes of all its outputs.
    pub fn size(&self) -> u64 {
        self.outputs.iter().map(|(_, digest, _)| digest.size_bytes as u64).sum()
    }

    /// Fetches the blobs the entry does not inline, all at once (over a network a node then costs
    /// two round trips, not one per output), and verifies each against its digest. The answers are
    /// judged in declared order, as one after another would be.
    pub fn complete(self, store: &dyn BlobStore) -> Result<Lookup, StoreError> {
        let asked: Vec<&Digest> =
            self.outputs.iter().filter(|(_, _, bytes)| bytes.is_none()).map(|(_, digest, _)| digest).collect();
        let mut answers = fetch_together(store, &asked).into_iter();
        let mut files = Vec::with_capacity(self.outputs.len());
        for (path, digest, inlined) in self.outputs {
            let bytes = match inlined {
                Some(bytes) => bytes,
                None => {
                    let answer = answers.next().unwrap_or_else(|| Err(StoreError("a blob went unanswered".into())));
                    let Some(bytes) = answer? else { return Ok(Lookup::Miss) };
                    verified(&path, &digest, bytes, "blob")?
                }
            };
            files.push(bytes);
        }
        Ok(Lookup::Hit { files, meta: self.meta, conversion: self.conversion })
    }
}

/// A writer that passes bytes on to `out` while checking them against a digest, and takes their
/// blake3 (sprig's own hash) in the same pass, while each piece is still in the cache: a blob
/// goes from the network to its file with no copy of it whole in memory and no second reading.
pub struct Verifying<'a, W> {
    out: W,
    digest: &'a Digest,
    path: &'a str,
    sha256: sha2::Sha256,
    blake3: blake3::Hasher,
    received: u64,
    /// Why `out` refused bytes (a local problem, not the server's).
    unwritten: Option<String>,
}

impl<W> std::fmt::Debug for Verifying<'_, W> {
    fn fmt(&self, formatter: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        formatter
            .debug_struct("Verifying")
            .field("digest", self.digest)
            .field("path", &self.path)
            .field("received", &self.received)
            .finish_non_exhaustive()
    }
}

impl<'a, W: std::io::Write> Verifying<'a, W> {
    /// `path`: the output the bytes are for (in messages).
    pub fn new(out: W, digest: &'a Digest, path: &'a str) -> Self {
        Self {
            out,
            digest,
            path,
            sha256: sha2::Digest::new(),
            blake3: blake3::Hasher::new(),
            received: 0,
            unwritten: None,
        }
    }

    /// The bytes offered so far (more than the digest's size once it refused them).
    pub fn received(&self) -> u64 {
        self.received
    }

    /// Why the writer underneath refused bytes, if it did.
    pub fn unwritten(&self) -> Option<&str> {
        self.unwritten.as_deref()
    }

    /// The bytes' blake3 if they are exactly what the digest names; else the error that they are
    /// not (`what` names where they came from).
    pub fn finish(self, what: &str) -> Result<Hash, StoreError> {
        let hash = proto::hex(&sha2::Digest::finalize(self.sha256));
        if self.received == self.digest.size_bytes as u64 && hash == self.digest.hash {
            return Ok(*self.blake3.finalize().as_bytes());
        }
        Err(mismatch(self.path, self.digest, self.received, what))
    }
}

impl<W: std::io::Write> std::io::Write for Verifying<'_, W> {
    fn write(&mut self, bytes: &[u8]) -> std::io::Result<usize> {
        // Beyond its size it cannot match: stop before writing more.
        if self.received + bytes.len() as u64 > self.digest.size_bytes as u64 {
            self.received += bytes.len() as u64;
            return Err(std::io::Error::other("longer than its digest"));
        }
        if let Err(error) = self.out.write_all(bytes) {
            let text = error.to_string();
            self.unwritten = Some(text.clone());
            return Err(std::io::Error::other(text));
        }
        sha2::Digest::update(&mut self.sha256, bytes);
        self.blake3.update(bytes);
        self.received += bytes.len() as u64;
        Ok(bytes.len())
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.out.flush()
    }
}

fn mismatch(path: &str, digest: &Digest, received: u64, what: &str) -> StoreError {
    StoreError(format!(
        "the {what} of {path} does not match its digest ({received} bytes received, {} expected); nothing of it was written",
        digest.size_bytes
    ))
}

/// `bytes` if they match `digest`; `what` names where they came from.
fn verified(path: &str, digest: &Digest, bytes: Vec<u8>, what: &str) -> Result<Vec<u8>, StoreError> {
    if digest.matches(&bytes) {
        return Ok(bytes);
    }
    Err(mismatch(path, digest, bytes.len() as u64, what))
}

/// Reads the entry of `action` and every blob it names. `outputs` are the node's declared output
/// paths: an entry that lists others is refused, as is a blob that does not match its digest.
pub fn lookup(store: &dyn BlobStore, action: &str, outputs: &[&str]) -> Result<Lookup, StoreError> {
    match read_entry(store, action, outputs)? {
        Some(entry) => entry.complete(store),
        None => Ok(Lookup::Miss),
    }
}

/// Reads the entry of `action` alone (one request), refusing one that lists other outputs than
/// `outputs`, or whose inlined bytes do not match their digests; `None` when there is none.
pub fn read_entry(store: &dyn BlobStore, action: &str, outputs: &[&str]) -> Result<Option<Entry>, StoreError> {
    let Some(entry) = store.get(Space::Ac, action, ACTION_LIMIT)? else { return Ok(None) };
    let mut result = ActionResult::decode(entry.as_slice())
        .map_err(|_| StoreError(format!("the action-cache entry {action} is not an ActionResult")))?;
    if result.exit_code != 0 {
        return Ok(None);
    }
    let listed: Vec<&str> = result.output_files.iter().map(|file| file.path.as_str()).collect();
    if listed.len() != outputs.len() || outputs.iter().any(|path| !listed.contains(path)) {
        return Err(StoreError(format!(
            "the action-cache entry {action} lists other outputs than the node declares ({})",
            listed.join(", ")
        )));
    }
    let meta = if result.stdout_raw.is_empty() {
        NodeMeta::default()
    } else {
        serde_json::from_slice(&result.stdout_raw)
            .map_err(|_| StoreError(format!("the action-cache entry {action} holds no sprig metadata")))?
    };
    // Inlined bytes (and empty files) save the blob's request, and are verified exactly as a blob is.
    let mut wanted = Vec::with_capacity(outputs.len());
    for path in outputs {
        let file = result
            .output_files
            .iter_mut()
            .find(|file| file.path == *path)
            .ok_or_else(|| StoreError(format!("the action-cache entry {action} has no {path}")))?;
        let digest =
            file.digest
                .as_ref()
                .filter(|digest| digest.is_well_formed() && digest.size_bytes >= 0)
                .cloned()
                .ok_or_else(|| StoreError(format!("the action-cache entry {action} has no valid digest for {path}")))?;
        let inlined = (!file.contents.is_empty() || digest.size_bytes == 0)
            .then(|| verified(path, &digest, std::mem::take(&mut file.contents), "bytes inlined in the entry"))
            .transpose()?;
        wanted.push(((*path).to_owned(), digest, inlined));
    }
    let conversion = result
        .execution_metadata
        .and_then(|metadata| metadata.virtual_execution_duration)
        .and_then(ProtoDuration::to_duration);
    Ok(Some(Entry { outputs: wanted, meta, conversion }))
}

/// What [`store`] writes for one node besides its outputs.
#[derive(Debug, Clone, Copy)]
pub struct EntryOptions<'a> {
    pub meta: &'a NodeMeta,
    /// How long the conversion took (recorded in the entry).
    pub conversion: Duration,
    /// Outputs of at most this many bytes are inlined in the entry too (within
    /// [`INLINE_ENTRY_BUDGET`], in declared order).
    pub inline_bytes: usize,
    /// The node's [`chain_action_hash`], under which the same entry is stored too (nodes with an
    /// input another node makes).
    pub chain_action: Option<&'a str>,
}

type Answer = Result<Option<Vec<u8>>, StoreError>;

/// `GET /cas/` of every digest at once (the first on this thread), answers in the given order.
fn fetch_together(store: &dyn BlobStore, digests: &[&Digest]) -> Vec<Answer> {
    let get = |digest: &Digest| store.get(Space::Cas, &digest.hash, digest.size_bytes as u64);
    let Some((first, rest)) = digests.split_first() else { return Vec::new() };
    std::thread::scope(|scope| {
        let others: Vec<_> = rest.iter().map(|digest| scope.spawn(move || get(digest))).collect();
        let mut answers = vec![get(first)];
        answers.extend(
            others
                .into_iter()
                .map(|other| other.join().unwrap_or_else(|_| Err(StoreError("a download thread panicked".into())))),
        );
        answers
    })
}

/// A build's uploads of blobs: which the server has, whether to ask before sending
/// ([`cost::HeadPolicy`]), and which another upload is sending right now (a node waits for it
/// rather than sending the same bytes again, and its entry still comes after its blobs).
#[derive(Debug, Default)]
pub struct Uploads {
    policy: Mutex<cost::HeadPolicy>,
    sending: Mutex<std::collections::HashSet<String>>,
    sent: Condvar,
}

impl Uploads {
    /// `None`: the server has the blob (sent or found by this build, or by an upload just waited
    /// for); else whether to ask before sending it, which this caller now does.
    fn claim(&self, hash: &str) -> Option<bool> {
        let Ok(mut sending) = self.sending.lock() else { return Some(true) };
        loop {
            let Ok(mut policy) = self.policy.lock() else { return Some(true) };
            if policy.knows(hash) {
                return None;
            }
            if sending.insert(hash.to_owned()) {
                return Some(policy.should_ask());
            }
            drop(policy);
            sending = match self.sent.wait(sending) {
                Ok(sending) => sending,
                Err(_) => return Some(true),
            };
        }
    }

    /// The claimed upload of `hash` ended: `Some(found)` when it succeeded (`found`: a `HEAD`
    /// found it, `None` inside: not asked).
    fn release(&self, hash: &str, outcome: Option<Option<bool>>) {
        if let Some(found) = outcome
            && let Ok(mut policy) = self.policy.lock()
        {
            if let Some(found) = found {
                policy.answered(found);
            }
            policy.remember(hash);
        }
        if let Ok(mut sending) = self.sending.lock() {
            sending.remove(hash);
        }
        self.sent.notify_all();
    }
}

/// Uploads a node's outputs (`(path, bytes)` in declared order), each only if the server does not
/// have it yet (a `HEAD` first, as `uploads` decides: outputs repeat across nodes and builds, and
/// a `PUT` sends the bytes), and then its entry (also under its chain action, if given). Every output goes into the CAS, inlined or not, so
/// the entry stays valid for a server that drops inlined bytes or checks that its blobs exist.
pub fn store(
    store: &dyn BlobStore,
    action: &str,
    outputs: &[(&str, &[u8])],
    entry: EntryOptions<'_>,
    uploads: &Uploads,
) -> Result<(), StoreError> {
    let EntryOptions { meta, conversion, inline_bytes, chain_action } = entry;
    let mut inline_left = INLINE_ENTRY_BUDGET;
    let mut output_files = Vec::with_capacity(outputs.len());
    for (path, bytes) in outputs {
        let digest = Digest::of(bytes);
        // No lock is held over a request.
        if let Some(ask) = uploads.claim(&digest.hash) {
            let sent = (|| {
                let there = ask && store.contains(Space::Cas, &digest.hash)?;
                if !there {
                    store.put(Space::Cas, &digest.hash, bytes)?;
                }
                Ok(ask.then_some(there))
            })();
            uploads.release(&digest.hash, sent.as_ref().ok().copied());
            sent?;
        }
        let contents = if bytes.len() <= inline_bytes.min(inline_left) {
            inline_left -= bytes.len();
            bytes.to_vec()
        } else {
            Vec::new()
        };
        output_files.push(OutputFile {
            path: (*path).to_owned(),
            digest: Some(digest),
            is_executable: false,
            contents,
        });
    }
    let encoded = encode_entry(output_files, meta, conversion)?;
    store.put(Space::Ac, action, &encoded)?;
    match chain_action {
        Some(chain_action) => store.put(Space::Ac, chain_action, &encoded),
        None => Ok(()),
    }
}

/// An action entry's bytes: the outputs, sprig's metadata, and how long the conversion took.
fn encode_entry(output_files: Vec<OutputFile>, meta: &NodeMeta, conversion: Duration) -> Result<Vec<u8>, StoreError> {
    let stdout_raw =
        serde_json::to_vec(meta).map_err(|error| StoreError(format!("cannot encode metadata: {error}")))?;
    let execution_metadata = ExecutedActionMetadata {
        worker: concat!("sprig ", env!("CARGO_PKG_VERSION")).to_owned(),
        virtual_execution_duration: Some(ProtoDuration::of(conversion)),
    };
    let result = ActionResult { output_files, exit_code: 0, stdout_raw, execution_metadata: Some(execution_metadata) };
    Ok(result.encode_to_vec())
}

/// The store as one build uses it: at most `jobs` requests in flight (the others wait their turn),
/// and once [`Gate::give_up`] is called every request fails at once, so that a stalled server costs
/// the build one timeout, not one per request waiting behind it.
#[derive(Debug)]
pub struct Gate<'a> {
    store: &'a dyn BlobStore,
    jobs: usize,
    in_flight: Mutex<usize>,
    freed: Condvar,
    off: AtomicBool,
    /// The most requests that were in flight at once.
    peak: AtomicUsize,
}

impl<'a> Gate<'a> {
    pub fn new(store: &'a dyn BlobStore, jobs: usize) -> Self {
        Self {
            store,
            jobs: jobs.max(1),
            in_flight: Mutex::new(0),
            freed: Condvar::new(),
            off: AtomicBool::new(false),
            peak: AtomicUsize::new(0),
        }
    }

    /// No more requests; returns whether this call turned the gate off.
    pub fn give_up(&self) -> bool {
        let first = !self.off.swap(true, Ordering::SeqCst);
        self.freed.notify_all();
        first
    }

    pub fn is_off(&self) -> bool {
        self.off.load(Ordering::SeqCst)
    }

    pub fn peak(&self) -> usize {
        self.peak.load(Ordering::SeqCst)
    }

    fn through<T>(&self, request: impl FnOnce(&dyn BlobStore) -> Result<T, StoreError>) -> Result<T, StoreError> {
        let given_up = || StoreError("the build gave up on the server".into());
        {
            let mut in_flight = self.in_flight.lock().map_err(|_| given_up())?;
            while *in_flight >= self.jobs && !self.is_off() {
                in_flight = self.freed.wait(in_flight).map_err(|_| given_up())?;
            }
            if self.is_off() {
                return Err(given_up());
            }
            *in_flight += 1;
            self.peak.fetch_max(*in_flight, Ordering::SeqCst);
        }
        let answer = request(self.store);
        if let Ok(mut in_flight) = self.in_flight.lock() {
            *in_flight -= 1;
        }
        self.freed.notify_one();
        answer
    }
}

impl BlobStore for Gate<'_> {
    fn get(&self, space: Space, hash: &str, limit: u64) -> Result<Option<Vec<u8>>, StoreError> {
        self.through(|store| store.get(space, hash, limit))
    }

    fn get_to(&self, space: Space, hash: &str, limit: u64, sink: &mut dyn std::io::Write) -> Result<bool, StoreError> {
        self.through(|store| store.get_to(space, hash, limit, sink))
    }

    fn contains(&self, space: Space, hash: &str) -> Result<bool, StoreError> {
        self.through(|store| store.contains(space, hash))
    }

    fn put(&self, space: Space, hash: &str, bytes: &[u8]) -> Result<(), StoreError> {
        self.through(|store| store.put(space, hash, bytes))
    }
}

/// A store in memory, for tests: a map per space, with hooks to damage what it serves, and the
/// keys `PUT`, in order.
#[derive(Debug, Default)]
pub struct MemoryStore {
    pub blobs: std::sync::Mutex<std::collections::HashMap<(Space, String), Vec<u8>>>,
    pub puts: std::sync::Mutex<Vec<(Space, String)>>,
}

impl BlobStore for MemoryStore {
    fn get(&self, space: Space, hash: &str, limit: u64) -> Result<Option<Vec<u8>>, StoreError> {
        let blobs = self.blobs.lock().map_err(|_| StoreError("poisoned".into()))?;
        match blobs.get(&(space, hash.to_owned())) {
            Some(bytes) if bytes.len() as u64 > limit => Err(StoreError("answer too long".into())),
            found => Ok(found.cloned()),
        }
    }

    fn contains(&self, space: Space, hash: &str) -> Result<bool, StoreError> {
        let blobs = self.blobs.lock().map_err(|_| StoreError("poisoned".into()))?;
        Ok(blobs.contains_key(&(space, hash.to_owned())))
    }

    fn put(&self, space: Space, hash: &str, bytes: &[u8]) -> Result<(), StoreError> {
        let mut blobs = self.blobs.lock().map_err(|_| StoreError("poisoned".into()))?;
        blobs.insert((space, hash.to_owned()), bytes.to_vec());
        self.puts.lock().map_err(|_| StoreError("poisoned".into()))?.push((space, hash.to_owned()));
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entry_round_trip() -> (MemoryStore, String) {
        entry_round_trip_inlining(0)
    }

    fn entry_round_trip_inlining(inline_bytes: usize) -> (MemoryStore, String) {
        let memory = MemoryStore::default();
        let action = action_hash(&[7; 32]);
        let meta = NodeMeta {
            warnings: vec!["w".into()],
            extra_inputs: vec![("assets-src/a".into(), "00".into())],
            key: Some("blake3:07".into()),
        };
        let outputs: [(&str, &[u8]); 3] = [("build-out/a", b"one"), ("build-out/b", b"one"), ("build-out/c", b"")];
        let entry =
            EntryOptions { meta: &meta, conversion: Duration::from_micros(1500), inline_bytes, chain_action: None };
        store(&memory, &action, &outputs, entry, &Default::default()).expect("store");
        (memory, action)
    }

    /// A store that counts its `GET`s per space.
    #[derive(Debug, Default)]
    struct Counting {
        inner: MemoryStore,
        gets: std::sync::Mutex<Vec<Space>>,
    }

    impl BlobStore for Counting {
        fn get(&self, space: Space, hash: &str, limit: u64) -> Result<Option<Vec<u8>>, StoreError> {
            self.gets.lock().expect("lock").push(space);
            self.inner.get(space, hash, limit)
        }
        fn contains(&self, space: Space, hash: &str) -> Result<bool, StoreError> {
            self.inner.contains(space, hash)
        }
        fn put(&self, space: Space, hash: &str, bytes: &[u8]) -> Result<(), StoreError> {
            self.inner.put(space, hash, bytes)
        }
    }

    fn entry_of(memory: &MemoryStore, action: &str) -> ActionResult {
        let blobs = memory.blobs.lock().expect("lock");
        ActionResult::decode(blobs[&(Space::Ac, action.to_owned())].as_slice()).expect("decode")
    }

    #[test]
    fn inlined_outputs_are_read_from_the_entry_alone_and_still_stored_in_the_cas() {
        let (memory, action) = entry_round_trip_inlining(INLINE_FILE_LIMIT);
        // Every blob is in the CAS as well ("one" and ""), plus the entry.
        assert_eq!(memory.blobs.lock().expect("lock").len(), 3);
        let contents: Vec<Vec<u8>> = entry_of(&memory, &action).output_files.into_iter().map(|f| f.contents).collect();
        assert_eq!(contents, vec![b"one".to_vec(), b"one".to_vec(), Vec::new()]);
        let counting = Counting { inner: memory, gets: Default::default() };
        let found = lookup(&counting, &action, &["build-out/a", "build-out/b", "build-out/c"]).expect("lookup");
        let Lookup::Hit { files, .. } = found else { panic!("a miss") };
        assert_eq!(files, vec![b"one".to_vec(), b"one".to_vec(), Vec::new()]);
        assert_eq!(*counting.gets.lock().expect("lock"), vec![Space::Ac], "one request for the node");
        // Without inlining: the entry, then one GET per non-empty output (the empty one needs none).
        let (memory, action) = entry_round_trip();
        let counting = Counting { inner: memory, gets: Default::default() };
        lookup(&counting, &action, &["build-out/a", "build-out/b", "build-out/c"]).expect("lookup");
        assert_eq!(*counting.gets.lock().expect("lock"), vec![Space::Ac, Space::Cas, Space::Cas]);
    }

    #[test]
    fn outputs_over_the_limits_are_not_inlined() {
        let inlined_sizes = |outputs: &[(&str, &[u8])], inline_bytes: usize| {
            let memory = MemoryStore::default();
            let action = action_hash(&[3; 32]);
            let meta = NodeMeta::default();
            let entry = EntryOptions { meta: &meta, conversion: Duration::ZERO, inline_bytes, chain_action: None };
            store(&memory, &action, outputs, entry, &Default::default()).expect("store");
            let sizes: Vec<usize> = entry_of(&memory, &action).output_files.iter().map(|f| f.contents.len()).collect();
            sizes
        };
        let ten = [1u8; 10];
        let eleven = [2u8; 11];
        assert_eq!(inlined_sizes(&[("build-out/s", &ten), ("build-out/l", &eleven)], 10), vec![10, 0]);
        // The entry's budget: the first two fill it exactly, the third no longer fits.
        let filler = vec![3u8; INLINE_ENTRY_BUDGET - 10];
        let outputs: [(&str, &[u8]); 3] = [("build-out/s", &ten), ("build-out/f", &filler), ("build-out/t", &ten)];
        assert_eq!(inlined_sizes(&outputs, usize::MAX), vec![10, INLINE_ENTRY_BUDGET - 10, 0]);
        assert_eq!(inlined_sizes(&outputs[..1], 0), vec![0]);
    }

    #[test]
    fn a_tampered_inlined_output_is_refused() {
        let (memory, action) = entry_round_trip_inlining(INLINE_FILE_LIMIT);
        let mut result = entry_of(&memory, &action);
        result.output_files[1].contents = b"onf".to_vec();
        memory.blobs.lock().expect("lock").insert((Space::Ac, action.clone()), result.encode_to_vec());
        let outputs = ["build-out/a", "build-out/b", "build-out/c"];
        let refused = lookup(&memory, &action, &outputs).expect_err("tampered");
        assert!(refused.0.contains("bytes inlined in the entry of build-out/b does not match"), "{refused}");
        // Contents given to an empty file's digest are refused too.
        result.output_files[1].contents = b"one".to_vec();
        result.output_files[2].contents = b"x".to_vec();
        memory.blobs.lock().expect("lock").insert((Space::Ac, action.clone()), result.encode_to_vec());
        assert!(lookup(&memory, &action, &outputs).is_err());
    }

    #[test]
    fn an_entry_round_trips_and_identical_outputs_are_stored_once() {
        let (memory, action) = entry_round_trip();
        // Two distinct contents ("one", ""), plus the entry.
        assert_eq!(memory.blobs.lock().expect("lock").len(), 3);
        let found = lookup(&memory, &action, &["build-out/a", "build-out/b", "build-out/c"]).expect("lookup");
        let Lookup::Hit { files, meta, conversion } = found else { panic!("a miss") };
        assert_eq!(files, vec![b"one".to_vec(), b"one".to_vec(), Vec::new()]);
        assert_eq!(meta.warnings, vec!["w".to_owned()]);
        assert_eq!(conversion, Some(Duration::from_micros(1500)));
        assert_eq!(lookup(&memory, &action_hash(&[8; 32]), &["build-out/a"]), Ok(Lookup::Miss));
    }

    #[test]
    fn a_blob_the_store_has_is_not_put_again() {
        let (memory, first) = entry_round_trip();
        let cas_puts = |memory: &MemoryStore| {
            memory.puts.lock().expect("lock").iter().filter(|(space, _)| *space == Space::Cas).count()
        };
        assert_eq!(cas_puts(&memory), 2, "\"one\" and \"\" once each");
        // Another node with one known output and one new one: only the new one is sent.
        let second = action_hash(&[9; 32]);
        let outputs: [(&str, &[u8]); 2] = [("build-out/a", b"one"), ("build-out/d", b"two")];
        let meta = NodeMeta::default();
        let entry = EntryOptions { meta: &meta, conversion: Duration::ZERO, inline_bytes: 0, chain_action: None };
        store(&memory, &second, &outputs, entry, &Default::default()).expect("store");
        let puts = memory.puts.lock().expect("lock").clone();
        assert_eq!(cas_puts(&memory), 3);
        assert_eq!(puts.last(), Some(&(Space::Ac, second)));
        assert_eq!(puts[puts.len() - 2], (Space::Cas, Digest::of(b"two").hash));
        assert!(puts.contains(&(Space::Ac, first)));
    }

    /// Bytes streamed through in pieces come out unchanged with their blake3 when they match the
    /// digest; short, long, altered bytes and a refusing writer underneath are each told apart.
    #[test]
    fn verifying_passes_matching_bytes_on_with_their_blake3_and_refuses_the_rest() {
        use std::io::Write as _;
        let blob: Vec<u8> = (0..200_000u32).map(|index| (index % 253) as u8).collect();
        let digest = Digest::of(&blob);
        let stream = |bytes: &[u8]| {
            let mut out = Vec::new();
            let mut verifying = Verifying::new(&mut out, &digest, "build-out/x");
            let written = bytes.chunks(65_536).try_for_each(|piece| verifying.write_all(piece));
            let received = verifying.received();
            let finished = verifying.finish("blob");
            (written.is_ok(), received, finished, out)
        };
        let (written, received, finished, out) = stream(&blob);
        assert!(written);
        assert_eq!(received, blob.len() as u64);
        assert_eq!(finished, Ok(crate::graph::files::hash_bytes(&blob)));
        assert_eq!(out, blob);

        let (written, _, finished, _) = stream(&blob[..blob.len() - 1]);
        assert!(written, "a short blob is only found short at the end");
        let refused = finished.expect_err("short");
        assert!(refused.0.contains("does not match its digest (199999 bytes received, 200000 expected)"), "{refused}");

        let mut longer = blob.clone();
        longer.push(0);
        let (written, received, finished, out) = stream(&longer);
        assert!(!written, "bytes beyond the digest's size are refused");
        assert!(received > blob.len() as u64);
        assert!(finished.is_err());
        assert!(out.len() <= blob.len(), "nothing beyond the size reached the file");

        let mut altered = blob.clone();
        altered[150_000] ^= 1;
        assert!(stream(&altered).2.expect_err("altered").0.contains("does not match its digest"));

        /// A file system that is full.
        struct Full;
        impl std::io::Write for Full {
            fn write(&mut self, _: &[u8]) -> std::io::Result<usize> {
                Err(std::io::Error::other("no space left"))
            }
            fn flush(&mut self) -> std::io::Result<()> {
                Ok(())
            }
        }
        let mut verifying = Verifying::new(Full, &digest, "build-out/x");
        assert!(verifying.write_all(&blob).is_err());
        assert_eq!(verifying.unwritten(), Some("no space left"));
    }

    /// The streamed `GET` a store gives by default (from `get`) and through the gate.
    #[test]
    fn get_to_streams_what_get_answers() {
        let memory = MemoryStore::default();
        memory.put(Space::Cas, "k", b"bytes").expect("put");
        let gate = Gate::new(&memory, 2);
        let mut out = Vec::new();
        assert_eq!(gate.get_to(Space::Cas, "k", 5, &mut out), Ok(true));
        assert_eq!(out, b"bytes");
        assert_eq!(gate.get_to(Space::Cas, "absent", 5, &mut out), Ok(false));
        assert!(gate.get_to(Space::Cas, "k", 4, &mut Vec::new()).is_err(), "over the limit");
    }

    #[test]
    fn damaged_entries_and_blobs_are_refused() {
        let (memory, action) = entry_round_trip();
        let outputs = ["build-out/a", "build-out/b", "build-out/c"];
        assert!(lookup(&memory, &action, &["build-out/a"]).is_err(), "other outputs");
        let one = Digest::of(b"one").hash;
        memory.blobs.lock().expect("lock").insert((Space::Cas, one.clone()), b"onf".to_vec());
        assert!(lookup(&memory, &action, &outputs).expect_err("tampered").0.contains("does not match"));
        memory.blobs.lock().expect("lock").insert((Space::Cas, one.clone()), b"on".to_vec());
        assert!(lookup(&memory, &action, &outputs).is_err(), "truncated");
        memory.blobs.lock().expect("lock").remove(&(Space::Cas, one));
        assert_eq!(lookup(&memory, &action, &outputs), Ok(Lookup::Miss), "evicted");
        memory.blobs.lock().expect("lock").insert((Space::Ac, action.clone()), b"\xff\xff".to_vec());
        assert!(lookup(&memory, &action, &outputs).is_err(), "garbage entry");
    }

    /// A store whose reads take `delay`, counting those in flight at once.
    #[derive(Debug, Default)]
    struct Sleepy {
        delay: Duration,
        in_flight: AtomicUsize,
        peak: AtomicUsize,
        finished: AtomicUsize,
    }

    impl BlobStore for Sleepy {
        fn get(&self, _: Space, _: &str, _: u64) -> Result<Option<Vec<u8>>, StoreError> {
            let now = self.in_flight.fetch_add(1, Ordering::SeqCst) + 1;
            self.peak.fetch_max(now, Ordering::SeqCst);
            std::thread::sleep(self.delay);
            self.in_flight.fetch_sub(1, Ordering::SeqCst);
            self.finished.fetch_add(1, Ordering::SeqCst);
            Ok(None)
        }

        fn contains(&self, _: Space, _: &str) -> Result<bool, StoreError> {
            Ok(false)
        }

        fn put(&self, _: Space, _: &str, _: &[u8]) -> Result<(), StoreError> {
            Ok(())
        }
    }

    #[test]
    fn the_gate_lets_through_its_bound_and_nothing_once_given_up() {
        let store = Sleepy { delay: Duration::from_millis(20), ..Sleepy::default() };
        let gate = Gate::new(&store, 3);
        std::thread::scope(|scope| {
            for _ in 0..12 {
                scope.spawn(|| gate.get(Space::Cas, "a", 1).expect("get"));
            }
        });
        assert_eq!((store.peak.load(Ordering::SeqCst), gate.peak()), (3, 3));
        assert_eq!(store.finished.load(Ordering::SeqCst), 12);

        // One request stalls; the build gives up: the ones waiting behind it fail at once, before
        // the stalled one is answered, and no request goes out after.
        let stalled = Sleepy { delay: Duration::from_millis(400), ..Sleepy::default() };
        let gate = Gate::new(&stalled, 1);
        std::thread::scope(|scope| {
            scope.spawn(|| gate.get(Space::Ac, "a", 1));
            while stalled.in_flight.load(Ordering::SeqCst) == 0 {
                std::thread::yield_now();
            }
            let waiting = scope.spawn(|| gate.get(Space::Ac, "b", 1));
            std::thread::sleep(Duration::from_millis(20));
            assert!(gate.give_up());
            assert!(!gate.give_up(), "only the first call turns it off");
            assert!(waiting.join().expect("join").is_err());
            assert_eq!(stalled.finished.load(Ordering::SeqCst), 0, "failed only once the stalled one ended");
        });
        assert!(gate.get(Space::Ac, "c", 1).is_err());
        assert_eq!(stalled.finished.load(Ordering::SeqCst), 1);
    }

    #[test]
    fn action_keys_differ_by_node_key_and_are_hex_sha256() {
        let a = action_hash(&[0; 32]);
        assert_eq!(a.len(), 64);
        assert_ne!(a, action_hash(&[1; 32]));
        assert_eq!(a, proto::sha256_hex(&[ACTION_CONTEXT, &[0u8; 32][..]].concat()));
        // A chain key never meets a node key's entry, even with the same bytes.
        assert_ne!(chain_action_hash(&[0; 32]), a);
        assert_eq!(chain_action_hash(&[0; 32]), proto::sha256_hex(&[CHAIN_CONTEXT, &[0u8; 32][..]].concat()));
    }

    #[test]
    fn an_entry_is_stored_under_its_chain_action_too_naming_its_key() {
        let memory = MemoryStore::default();
        let action = action_hash(&[4; 32]);
        let chain = chain_action_hash(&[5; 32]);
        let meta = NodeMeta { key: Some("blake3:04".into()), ..NodeMeta::default() };
        let entry =
            EntryOptions { meta: &meta, conversion: Duration::ZERO, inline_bytes: 0, chain_action: Some(&chain) };
        store(&memory, &action, &[("build-out/a", b"one")], entry, &Default::default()).expect("store");
        let puts = memory.puts.lock().expect("lock").clone();
        assert_eq!(puts[puts.len() - 2..], [(Space::Ac, action.clone()), (Space::Ac, chain.clone())]);
        let by_chain = read_entry(&memory, &chain, &["build-out/a"]).expect("read").expect("an entry");
        assert_eq!(by_chain.meta.key.as_deref(), Some("blake3:04"));
        assert_eq!(by_chain.size(), 3);
        assert_eq!(lookup(&memory, &chain, &["build-out/a"]), lookup(&memory, &action, &["build-out/a"]));
    }
}
