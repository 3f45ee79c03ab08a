//! The HTTP flavour of Bazel's remote cache, as bazel-remote and nginx's WebDAV serve it:
//! `GET`/`HEAD`/`PUT` of `{url}/ac/{hash}` and `{url}/cas/{hash}`, HTTPS through rustls (ring),
//! with the timeouts of [`Timeouts`] and the credentials of [`Auth`]. The agent keeps idle
//! connections open and reuses them (HTTP/1.1 keep-alive), as many as the build has requests in
//! flight ([`super::Remote::jobs`]), so a build opens that many, not one per request.

use std::sync::Arc;
use std::time::Duration;

use base64::Engine as _;

use super::{BlobStore, Space, StoreError};

/// How long the client waits; a server slower than this is treated as down for the build.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Timeouts {
    /// To open a connection (TCP and TLS handshake).
    pub connect: Duration,
    /// For each read or write to make progress: a server that accepts and then stalls is given
    /// up on after this long.
    pub idle: Duration,
    /// For each phase of a request (sending it and its body, receiving the answer and its body),
    /// however the bytes trickle.
    pub request: Duration,
}

impl Default for Timeouts {
    fn default() -> Self {
        Self { connect: Duration::from_secs(3), idle: Duration::from_secs(10), request: Duration::from_secs(120) }
    }
}

/// Credentials, sent on every request and never shown: `Debug` prints only their kind.
#[derive(Clone, PartialEq, Eq)]
pub enum Auth {
    None,
    Bearer(String),
    Basic { user: String, password: String },
}

impl std::fmt::Debug for Auth {
    fn fmt(&self, formatter: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        formatter.write_str(match self {
            Auth::None => "Auth::None",
            Auth::Bearer(_) => "Auth::Bearer(..)",
            Auth::Basic { .. } => "Auth::Basic(..)",
        })
    }
}

impl Auth {
    fn header(&self) -> Option<String> {
        match self {
            Auth::None => None,
            Auth::Bearer(token) => Some(format!("Bearer {token}")),
            Auth::Basic { user, password } => Some(format!(
                "Basic {}",
                base64::engine::general_purpose::STANDARD.encode(format!("{user}:{password}"))
            )),
        }
    }
}

/// A remote cache over HTTP(S).
pub struct HttpStore {
    agent: ureq::Agent,
    /// The base URL without a trailing slash (and without credentials).
    base: String,
    authorization: Option<String>,
}

impl std::fmt::Debug for HttpStore {
    fn fmt(&self, formatter: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        formatter.debug_struct("HttpStore").field("base", &self.base).finish_non_exhaustive()
    }
}

impl HttpStore {
    /// A client for `base` (`http://` or `https://`, with an optional instance path). HTTPS
    /// trusts the Mozilla roots, or only the certificates of `roots` (PEM) when given: a team's
    /// own CA. Keeps up to `connections` idle connections for reuse. Opens no connection: the first
    /// request does.
    pub fn new(
        base: &str,
        auth: &Auth,
        timeouts: Timeouts,
        roots: Option<&[u8]>,
        connections: usize,
    ) -> Result<Self, String> {
        let base = base.trim_end_matches('/');
        if !(base.starts_with("http://") || base.starts_with("https://")) {
            return Err(format!("{base:?} is not an http:// or https:// URL"));
        }
        if base.split("://").nth(1).and_then(|rest| rest.split('/').next()).is_some_and(|host| host.contains('@')) {
            return Err("the URL must not hold credentials; set SPRIG_REMOTE_TOKEN, or SPRIG_REMOTE_USER and \
                        SPRIG_REMOTE_PASSWORD"
                .into());
        }
        // ring rather than aws-lc (which needs cmake to build); ring has no post-quantum key
        // exchange, which is what its deprecation note is about.
        #[allow(deprecated)]
        let provider = Arc::new(rustls::crypto::ring::default_provider());
        let mut tls = ureq::tls::TlsConfig::builder().unversioned_rustls_crypto_provider(provider);
        if let Some(pem) = roots {
            let mut certificates = Vec::new();
            for item in ureq::tls::parse_pem(pem) {
                match item {
                    Ok(ureq::tls::PemItem::Certificate(certificate)) => certificates.push(certificate),
                    Ok(_) => {}
                    Err(_) => return Err("the CA file is not valid PEM".into()),
                }
            }
            if certificates.is_empty() {
                return Err("the CA file holds no certificate".into());
            }
            tls = tls.root_certs(ureq::tls::RootCerts::new_with_certs(&certificates));
        }
        let tls = tls.build();
        let config = ureq::Agent::config_builder()
            .http_status_as_error(false)
            .timeout_connect(Some(timeouts.connect))
            .timeout_per_read(Some(timeouts.idle))
            .timeout_per_write(Some(timeouts.idle))
            // Each phase of a request is bounded rather than the call as a whole: a whole-call
            // bound also applies to name resolution, which ureq then runs on a thread of its own
            // per request (half of a small download's time). The host is resolved without one.
            .timeout_send_request(Some(timeouts.request))
            .timeout_send_body(Some(timeouts.request))
            .timeout_recv_response(Some(timeouts.request))
            .timeout_recv_body(Some(timeouts.request))
            .tls_config(tls)
            // ureq keeps 3 idle connections per host by default: with more requests in flight the
            // others would be closed after each answer and opened again (a handshake each).
            .max_idle_connections(connections.max(1))
            .max_idle_connections_per_host(connections.max(1))
            .user_agent(concat!("sprig/", env!("CARGO_PKG_VERSION")))
            .build();
        Ok(Self { agent: config.into(), base: base.to_owned(), authorization: auth.header() })
    }

    fn url(&self, space: Space, hash: &str) -> String {
        format!("{}/{}/{hash}", self.base, space.name())
    }
}

/// A transport error in words, without the request (so nothing of the URL's query or the headers
/// can leak into a message).
fn transport(error: &ureq::Error) -> StoreError {
    let text = match error {
        ureq::Error::Timeout(what) => format!("timed out ({what})"),
        // rustls reports a certificate it does not trust as an I/O error holding its own.
        ureq::Error::Io(io) => match io.get_ref().and_then(|inner| inner.downcast_ref::<rustls::Error>()) {
            Some(problem) => format!("TLS failed ({problem})"),
            None => format!("connection failed ({})", io.kind()),
        },
        ureq::Error::ConnectionFailed => "connection failed".into(),
        ureq::Error::HostNotFound => "host not found".into(),
        ureq::Error::BodyExceedsLimit(limit) => format!("answer longer than the {limit} bytes asked for"),
        ureq::Error::Tls(problem) => format!("TLS failed ({problem})"),
        ureq::Error::Rustls(problem) => format!("TLS failed ({problem})"),
        other => format!("request failed ({})", error_kind(other)),
    };
    StoreError(text)
}

fn error_kind(error: &ureq::Error) -> String {
    // ureq's own display may quote the URL; its variant name never does.
    format!("{error:?}").split(['(', ' ', '{']).next().unwrap_or("error").to_owned()
}

/// Reads a short answer's body to its end, so that ureq keeps the connection for the next request
/// instead of closing it (a new one costs a round trip more, and over TLS two).
fn drain(body: &mut ureq::Body) {
    const SHORT_ANSWER: u64 = 64 * 1024;
    let _ = body.with_config().limit(SHORT_ANSWER).read_to_vec();
}

impl HttpStore {
    /// `GET` of a key; `None` when absent (its short answer read, keeping the connection).
    fn answer(&self, space: Space, hash: &str) -> Result<Option<ureq::http::Response<ureq::Body>>, StoreError> {
        let mut request = self.agent.get(&self.url(space, hash));
        if let Some(value) = &self.authorization {
            request = request.header("Authorization", value);
        }
        let mut response = request.call().map_err(|error| transport(&error))?;
        match response.status().as_u16() {
            200 => Ok(Some(response)),
            404 => {
                drain(response.body_mut());
                Ok(None)
            }
            status => Err(StoreError(format!("GET /{}/ answered HTTP {status}", space.name()))),
        }
    }
}

/// The piece of a streamed body read at once: ureq's own input buffer is 128 KiB, and a piece
/// this size stays in the cache while it is hashed twice and written.
const PIECE: usize = 128 << 10;

impl BlobStore for HttpStore {
    fn get_to(&self, space: Space, hash: &str, limit: u64, sink: &mut dyn std::io::Write) -> Result<bool, StoreError> {
        let Some(mut response) = self.answer(space, hash)? else { return Ok(false) };
        let mut body = response.body_mut().with_config().limit(limit).reader();
        let mut piece = vec![0u8; PIECE];
        loop {
            let read = match std::io::Read::read(&mut body, &mut piece) {
                Ok(0) => return Ok(true),
                Ok(read) => read,
                Err(error) if error.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(error) => return Err(transport(&ureq::Error::from(error))),
            };
            sink.write_all(&piece[..read])
                .map_err(|error| StoreError(format!("the answer could not be kept ({error})")))?;
        }
    }

    fn get(&self, space: Space, hash: &str, limit: u64) -> Result<Option<Vec<u8>>, StoreError> {
        let Some(mut response) = self.answer(space, hash)? else { return Ok(None) };
        response.body_mut().with_config().limit(limit).read_to_vec().map(Some).map_err(|error| transport(&error))
    }

    fn contains(&self, space: Space, hash: &str) -> Result<bool, StoreError> {
        let mut request = self.agent.head(&self.url(space, hash));
        if let Some(value) = &self.authorization {
            request = request.header("Authorization", value);
        }
        let response = request.call().map_err(|error| transport(&error))?;
        // Anything but a plain "there" (a server that refuses HEAD, say) is sent again: the PUT
        // reports a real problem.
        Ok(response.status().as_u16() == 200)
    }

    fn put(&self, space: Space, hash: &str, bytes: &[u8]) -> Result<(), StoreError> {
        let mut request = self.agent.put(&self.url(space, hash)).header("Content-Type", "application/octet-stream");
        if let Some(value) = &self.authorization {
            request = request.header("Authorization", value);
        }
        let mut response = request.send(bytes).map_err(|error| transport(&error))?;
        drain(response.body_mut());
        match response.status().as_u16() {
            200..=299 => Ok(()),
            status => Err(StoreError(format!("PUT /{}/ answered HTTP {status}", space.name()))),
        }
    }
}
