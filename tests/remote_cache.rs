//! `sprig build --remote-cache` against a real server: nginx with WebDAV, started by each test on
//! a free loopback port in a temporary folder (docs/remote-cache.md). A cold build uploads; a
//! clean checkout downloads everything, byte-identical to a local build, and its next no-op
//! touches no network; a changed source misses only its chain; a server that is down, answers
//! 500, serves a truncated or tampered blob, or stalls costs one warning and local conversion;
//! two builds can share one cache at once; the token never appears in any output. A downloaded
//! node repeats the warnings its conversion gave; an uploading build sends no blob the server has;
//! HTTPS works with a team's own CA and falls back on a certificate it does not trust; the cost
//! model's local conversions ask nothing. Small outputs inlined in their entries download in one
//! request per node, and a tampered inlined output is refused like a tampered blob. Behind a proxy
//! that delays each direction ([`latency_proxy`]): the round trip works, lookups fill
//! `--remote-jobs` whatever `-j` is, and over 20 ms the cheap nodes convert locally and say why; a
//! stalled server with many requests in flight costs one timeout, and a chain three deep is looked
//! up all at once.

mod graph_support;
mod latency_proxy;

use std::io::Read;
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use graph_support::{Project, Run, differences};
use latency_proxy::LatencyProxy;

const EVERYTHING: usize = 7;
/// The sample's nodes with an input another node makes (the two scenes and the copy of a copy):
/// their entries are stored under their chain keys too.
const CHAINED: usize = 3;
const TOKEN: &str = "s3cret-token-for-the-remote-cache-test";

/// nginx as a WebDAV store (or, with `answer_500`, a server that fails every request), stopped
/// when dropped.
struct Nginx {
    folder: tempfile::TempDir,
    port: u16,
    scheme: &'static str,
}

/// How the test's nginx listens.
enum Listen {
    Plain,
    Answer500,
    /// HTTPS with this certificate chain and key (PEM files).
    Tls {
        certificate: PathBuf,
        key: PathBuf,
    },
}

fn nginx_binary() -> Option<PathBuf> {
    let candidates = [PathBuf::from("nginx"), PathBuf::from("/usr/sbin/nginx")];
    candidates.into_iter().find(|binary| Command::new(binary).arg("-v").output().is_ok_and(|out| out.status.success()))
}

/// nginx, or `None` (the test is skipped) when it is not installed and CI did not ask for it.
fn nginx(answer_500: bool) -> Option<Nginx> {
    nginx_listening(if answer_500 { Listen::Answer500 } else { Listen::Plain })
}

fn nginx_listening(listen: Listen) -> Option<Nginx> {
    let Some(binary) = nginx_binary() else {
        // `.ci/run` installs nginx and sets this, so that CI cannot pass by skipping.
        assert!(
            std::env::var_os("SPRIG_REQUIRE_PEER_TOOLS").is_none(),
            "nginx is not installed but SPRIG_REQUIRE_PEER_TOOLS is set (apt-get install nginx-light)"
        );
        eprintln!("SKIPPED: nginx is not installed (apt-get install nginx-light); the remote cache is untested here");
        return None;
    };
    let folder = tempfile::tempdir().expect("temp dir");
    let dir = folder.path();
    std::fs::create_dir_all(dir.join("store")).expect("store");
    let port = free_port();
    // As root the workers would drop to nobody, who cannot write the store: keep them root.
    let is_root = Command::new("id").arg("-u").output().is_ok_and(|out| out.stdout.starts_with(b"0\n"));
    let user = if is_root { "user root;" } else { "" };
    let location = if matches!(listen, Listen::Answer500) {
        "return 500;".to_owned()
    } else {
        "dav_methods PUT DELETE; create_full_put_path on; dav_access user:rw group:r all:r;".to_owned()
    };
    let (scheme, tls) = match &listen {
        Listen::Tls { certificate, key } => {
            ("https", format!(" ssl; ssl_certificate {}; ssl_certificate_key {}", certificate.display(), key.display()))
        }
        _ => ("http", String::new()),
    };
    let d = dir.display();
    let config = format!(
        "{user} worker_processes 1; daemon on; pid {d}/nginx.pid; error_log {d}/error.log;
events {{ worker_connections 64; }}
http {{
  log_format auth '$request_method $uri $status $http_authorization';
  access_log {d}/access.log auth;
  client_body_temp_path {d}/body; proxy_temp_path {d}/proxy; fastcgi_temp_path {d}/fastcgi;
  uwsgi_temp_path {d}/uwsgi; scgi_temp_path {d}/scgi; client_max_body_size 512m;
  server {{ listen 127.0.0.1:{port}{tls}; root {d}/store; location / {{ {location} }} }}
}}
"
    );
    std::fs::write(dir.join("nginx.conf"), config).expect("config");
    let started = Command::new(&binary)
        .arg("-c")
        .arg(dir.join("nginx.conf"))
        .arg("-p")
        .arg(dir)
        .arg("-e")
        .arg(dir.join("error.log"))
        .output()
        .expect("start nginx");
    assert!(started.status.success(), "nginx did not start: {}", String::from_utf8_lossy(&started.stderr));
    let server = Nginx { folder, port, scheme };
    wait_for(|| std::net::TcpStream::connect(("127.0.0.1", port)).is_ok(), "nginx to listen");
    Some(server)
}

impl Nginx {
    fn url(&self) -> String {
        format!("{}://127.0.0.1:{}/team", self.scheme, self.port)
    }

    fn store(&self, space: &str) -> PathBuf {
        self.folder.path().join("store/team").join(space)
    }

    fn entries(&self, space: &str) -> Vec<PathBuf> {
        let mut found: Vec<PathBuf> = std::fs::read_dir(self.store(space))
            .map(|entries| entries.map(|entry| entry.expect("entry").path()).collect())
            .unwrap_or_default();
        found.sort();
        found
    }

    /// The access log once nginx has written it out (it logs a request just after answering it,
    /// so a client may have exited before the last line is there).
    fn access_log(&self) -> String {
        let read = || std::fs::read_to_string(self.folder.path().join("access.log")).unwrap_or_default();
        let mut last = read();
        loop {
            std::thread::sleep(Duration::from_millis(200));
            let now = read();
            if now == last {
                return now;
            }
            last = now;
        }
    }

    fn stop(&self) {
        let pid_file = self.folder.path().join("nginx.pid");
        if let Ok(pid) = std::fs::read_to_string(&pid_file) {
            let _ = Command::new("kill").arg(pid.trim()).status();
            wait_for(|| !pid_file.exists(), "nginx to stop");
        }
    }
}

impl Drop for Nginx {
    fn drop(&mut self) {
        self.stop();
    }
}

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0").expect("bind").local_addr().expect("address").port()
}

fn wait_for(mut done: impl FnMut() -> bool, what: &str) {
    let started = Instant::now();
    while !done() {
        assert!(started.elapsed() < Duration::from_secs(20), "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A listener that accepts connections, counts them, reads what comes and never answers.
struct Silent {
    port: u16,
    accepted: Arc<AtomicUsize>,
}

fn silent_server() -> Silent {
    let listener = TcpListener::bind("127.0.0.1:0").expect("bind");
    let port = listener.local_addr().expect("address").port();
    let accepted = Arc::new(AtomicUsize::new(0));
    let counter = accepted.clone();
    std::thread::spawn(move || {
        for stream in listener.incoming() {
            let Ok(mut stream) = stream else { return };
            counter.fetch_add(1, Ordering::SeqCst);
            std::thread::spawn(move || {
                let mut buffer = [0u8; 4096];
                // Hold the connection until the client gives up.
                while stream.read(&mut buffer).is_ok_and(|read| read > 0) {}
            });
        }
    });
    Silent { port, accepted }
}

/// A project with the sample's sources and no build-out/.
fn clean_checkout(of: &Project) -> Project {
    let copy = Project::empty();
    graph_support::copy_tree(&of.root().join("assets-src"), &copy.root().join("assets-src"));
    copy
}

/// `sprig build` with the remote cache, asking it for every node (the cost model off, so that
/// what a test counts does not depend on timing): the token is always set, so every test also
/// checks that it never shows.
fn build(project: &Project, url: &str, extra: &[&str]) -> Run {
    build_with(project, url, extra, &[("SPRIG_REMOTE_COST_MODEL", "0")])
}

fn build_with(project: &Project, url: &str, extra: &[&str], env: &[(&str, &str)]) -> Run {
    let mut args = vec!["build", "--all", "--remote-cache", url];
    args.extend_from_slice(extra);
    let mut command = project.command(&args);
    command.env("SPRIG_REMOTE_TOKEN", TOKEN).env("SPRIG_REMOTE_TIMEOUT", "1");
    command.envs(env.iter().copied());
    for proxy in ["http_proxy", "HTTP_PROXY", "https_proxy", "HTTPS_PROXY", "all_proxy", "ALL_PROXY"] {
        command.env_remove(proxy);
    }
    let run = Run(command.output().expect("run sprig"));
    assert!(!run.all().contains(TOKEN), "the token was printed:\n{}", run.all());
    assert_eq!(run.code(), 0, "sprig {args:?} failed:\n{}", run.all());
    run
}

fn warnings(run: &Run) -> usize {
    run.stderr().matches("warning: remote cache").count()
}

/// The sample, built locally: the bytes every other build must reproduce.
fn local_reference() -> Project {
    let project = Project::sample();
    project.ok(&["build", "--all"]);
    project
}

fn assert_same_outputs(project: &Project, reference: &Project) {
    let (got, want) = (project.snapshot(), reference.snapshot());
    assert!(!want.is_empty());
    assert_eq!(got, want, "outputs differ: {:?}", differences(&got, &want));
}

#[test]
fn a_cold_build_uploads_and_a_clean_checkout_downloads_everything() {
    let Some(server) = nginx(false) else { return };
    let reference = local_reference();
    let ci = Project::sample();
    let cold = build(&ci, &server.url(), &["--remote-upload"]);
    assert!(cold.stdout().contains(&format!("{EVERYTHING} built")), "{}", cold.all());
    assert_eq!(warnings(&cold), 0, "{}", cold.all());
    // One action entry per node, and one per chained node under its chain key; the CAS holds each
    // distinct output once.
    assert_eq!(server.entries("ac").len(), EVERYTHING + CHAINED);
    let distinct: std::collections::BTreeSet<Vec<u8>> = ci.snapshot().into_values().collect();
    let manifest_only = 1; // build-out/manifest.json is sprig's own, not a node's output
    assert_eq!(server.entries("cas").len(), distinct.len() - manifest_only);
    // The token was sent (nginx logged the header), though never printed.
    assert!(server.access_log().contains(&format!("Bearer {TOKEN}")));

    let puts = |log: String| log.lines().filter(|line| line.starts_with("PUT")).count();
    let puts_by_ci = puts(server.access_log());
    let desk = clean_checkout(&ci);
    let warm = build(&desk, &server.url(), &["--explain"]);
    assert!(warm.stdout().contains(&format!("{EVERYTHING} downloaded, 0 built")), "{}", warm.all());
    assert_eq!(warm.stdout().matches("downloaded from the remote cache").count(), EVERYTHING);
    assert_same_outputs(&desk, &reference);
    // Nothing was uploaded by the desk (no --remote-upload).
    assert_eq!(puts(server.access_log()), puts_by_ci);

    // The next no-op is local: pointed at a listener that counts connections, it opens none.
    let listener = silent_server();
    let no_op = build(&desk, &format!("http://127.0.0.1:{}", listener.port), &[]);
    assert!(no_op.stdout().contains(&format!("0 built, {EVERYTHING} up to date")), "{}", no_op.all());
    assert_eq!(listener.accepted.load(Ordering::SeqCst), 0);
    // Also the full path (no fast path): the decided nodes are up to date, nothing asked.
    std::fs::remove_file(desk.root().join("build-out/.sprig/fastpath")).ok();
    build(&desk, &format!("http://127.0.0.1:{}", listener.port), &[]);
    assert_eq!(listener.accepted.load(Ordering::SeqCst), 0);

    // JSON: one download event per node, no conversion.
    let json_desk = clean_checkout(&ci);
    let json = build(&json_desk, &server.url(), &["--message-format", "json"]);
    assert_eq!(json.events("downloaded").len(), EVERYTHING);
    assert!(json.events("finished").is_empty());
    let summary = &json.events("summary")[0]["summary"];
    assert_eq!(summary["downloaded"], EVERYTHING);
    assert_same_outputs(&json_desk, &reference);
}

#[test]
fn a_changed_source_misses_only_its_chain() {
    let Some(server) = nginx(false) else { return };
    let ci = Project::sample();
    build(&ci, &server.url(), &["--remote-upload"]);
    let changed_mask = graph_support::disc_tga(48, 32, (22.0, 15.0), 8.0);
    // The oracle: what a local incremental build reruns after this change.
    let local = ci.duplicate();
    local.write("masks/hills.tga", &changed_mask);
    let chain = local.built(&["build", "--all"]);
    assert!(!chain.is_empty() && chain.len() < EVERYTHING, "{chain:?}");

    let desk = clean_checkout(&ci);
    desk.write("masks/hills.tga", &changed_mask);
    let run = build(&desk, &server.url(), &["--message-format", "json"]);
    let mut converted: Vec<String> =
        run.events("finished").iter().map(|event| event["node"].as_str().expect("node").to_owned()).collect();
    converted.sort();
    assert_eq!(converted, chain);
    assert_eq!(run.events("downloaded").len(), EVERYTHING - chain.len());
    assert_same_outputs(&desk, &local);
}

/// A desk build against a server that fails in some way: one warning, everything converted
/// locally, the bytes of a local build.
fn falls_back(url: &str, expect_downloads_at_most: usize) {
    let reference = local_reference();
    let desk = clean_checkout(&reference);
    let run = build(&desk, url, &["--message-format", "json"]);
    let notes: Vec<String> = run
        .events("note")
        .iter()
        .filter_map(|event| event["message"].as_str().map(str::to_owned))
        .filter(|message| message.contains("warning: remote cache"))
        .collect();
    assert_eq!(notes.len(), 1, "{}", run.all());
    let summary = &run.events("summary")[0]["summary"];
    assert_eq!(summary["failed"], 0);
    let downloaded = summary["downloaded"].as_u64().expect("downloaded") as usize;
    assert!(downloaded <= expect_downloads_at_most, "{}", run.all());
    assert_eq!(downloaded + summary["built"].as_u64().expect("built") as usize, EVERYTHING);
    assert_same_outputs(&desk, &reference);
    // Human output says it once too.
    let again = clean_checkout(&reference);
    assert_eq!(warnings(&build(&again, url, &[])), 1);
}

#[test]
fn a_stopped_server_falls_back_to_local_conversion() {
    let Some(server) = nginx(false) else { return };
    let url = server.url();
    server.stop();
    falls_back(&url, 0);
}

#[test]
fn a_server_answering_500_falls_back_to_local_conversion() {
    let Some(server) = nginx(true) else { return };
    falls_back(&server.url(), 0);
}

#[test]
fn a_stalling_server_falls_back_after_the_timeout() {
    // Needs no nginx: a listener that accepts and never answers.
    let listener = silent_server();
    let started = Instant::now();
    falls_back(&format!("http://127.0.0.1:{}", listener.port), 0);
    assert!(listener.accepted.load(Ordering::SeqCst) >= 1);
    // Two builds, each given up on after SPRIG_REMOTE_TIMEOUT=1 (a second or two per build, not
    // one per node).
    assert!(started.elapsed() < Duration::from_secs(60));
}

/// The environment of a CI build that inlines no output in its entries: every blob is fetched
/// from the CAS (the format of entries written before inlining, which must still be read).
const NOT_INLINING: [(&str, &str); 2] = [("SPRIG_REMOTE_COST_MODEL", "0"), ("SPRIG_REMOTE_INLINE_BYTES", "0")];

/// Damages one CAS blob in the store, then a desk build must refuse it.
fn damaged_blob(damage: impl Fn(&Path)) {
    let Some(server) = nginx(false) else { return };
    let ci = Project::sample();
    build_with(&ci, &server.url(), &["--remote-upload"], &NOT_INLINING);
    let blobs = server.entries("cas");
    let largest = blobs.iter().max_by_key(|path| std::fs::metadata(path).expect("stat").len()).expect("a blob");
    damage(largest);
    falls_back(&server.url(), EVERYTHING - 1);
}

#[test]
fn a_truncated_blob_falls_back_to_local_conversion() {
    damaged_blob(|path| {
        let bytes = std::fs::read(path).expect("read");
        std::fs::write(path, &bytes[..bytes.len() / 2]).expect("truncate");
    });
}

#[test]
fn a_tampered_blob_falls_back_to_local_conversion() {
    damaged_blob(|path| {
        let mut bytes = std::fs::read(path).expect("read");
        let middle = bytes.len() / 2;
        bytes[middle] ^= 0x40;
        std::fs::write(path, &bytes).expect("tamper");
    });
}

#[test]
fn inlined_entries_download_in_one_request_per_node_and_old_entries_are_still_read() {
    let Some(server) = nginx(false) else { return };
    let reference = local_reference();
    let largest = reference.snapshot().values().map(Vec::len).max().expect("outputs");
    assert!(largest <= 128 << 10, "every sample output is under the default inlining limit ({largest} bytes)");
    build(&clean_checkout(&reference), &server.url(), &["--remote-upload"]);
    // Every blob is in the CAS as well, for servers that drop inlined bytes or check blobs.
    let distinct: std::collections::BTreeSet<Vec<u8>> = reference.snapshot().into_values().collect();
    assert_eq!(server.entries("cas").len(), distinct.len() - 1, "all but build-out/manifest.json");
    let before = requests(&server.access_log()).len();
    let desk = clean_checkout(&reference);
    let warm = build(&desk, &server.url(), &[]);
    assert!(warm.stdout().contains(&format!("{EVERYTHING} downloaded, 0 built")), "{}", warm.all());
    assert_same_outputs(&desk, &reference);
    let asked: Vec<(String, String)> = requests(&server.access_log())[before..].to_vec();
    // The chained nodes are found by their chain keys, so that is one request per node too.
    assert_eq!(asked.len(), EVERYTHING, "one request per node: {asked:?}");
    assert!(asked.iter().all(|(method, uri)| method == "GET" && uri.contains("/ac/")), "{asked:?}");

    // Entries without inlined bytes (as written before, or by a server that drops them): the
    // blobs are fetched from the CAS, with the same bytes.
    std::fs::remove_dir_all(server.store("ac")).expect("evict the entries");
    build_with(&clean_checkout(&reference), &server.url(), &["--remote-upload"], &NOT_INLINING);
    let before = requests(&server.access_log()).len();
    let desk = clean_checkout(&reference);
    let warm = build(&desk, &server.url(), &[]);
    assert!(warm.stdout().contains(&format!("{EVERYTHING} downloaded, 0 built")), "{}", warm.all());
    assert_same_outputs(&desk, &reference);
    let cas_gets = requests(&server.access_log())[before..].iter().filter(|(_, uri)| uri.contains("/cas/")).count();
    assert!(cas_gets >= EVERYTHING, "{cas_gets} blob requests");
}

#[test]
fn a_tampered_inlined_output_falls_back_to_local_conversion() {
    let Some(server) = nginx(false) else { return };
    let reference = local_reference();
    build(&clean_checkout(&reference), &server.url(), &["--remote-upload"]);
    // The largest output found inlined in an entry: one byte of it is flipped there, its length
    // kept, so the entry still decodes and only the digest check can tell.
    let mut outputs: Vec<Vec<u8>> = reference.snapshot().into_values().filter(|bytes| bytes.len() >= 16).collect();
    outputs.sort_by_key(|bytes| std::cmp::Reverse(bytes.len()));
    let entries: Vec<(PathBuf, Vec<u8>)> =
        server.entries("ac").into_iter().map(|path| (path.clone(), std::fs::read(&path).expect("read"))).collect();
    let (entry, mut bytes, at) = outputs
        .iter()
        .find_map(|output| {
            entries.iter().find_map(|(path, bytes)| {
                let at = bytes.windows(output.len()).position(|window| window == output.as_slice())?;
                Some((path.clone(), bytes.clone(), at + output.len() / 2))
            })
        })
        .expect("an inlined output");
    bytes[at] ^= 0x40;
    std::fs::write(&entry, &bytes).expect("tamper");
    falls_back(&server.url(), EVERYTHING - 1);
}

#[test]
fn two_builds_share_one_cache_at_once() {
    let Some(server) = nginx(false) else { return };
    let reference = local_reference();
    let (first, second) = (clean_checkout(&reference), clean_checkout(&reference));
    let url = server.url();
    let runs: Vec<Run> = std::thread::scope(|scope| {
        let a = scope.spawn(|| build(&first, &url, &["--remote-upload"]));
        let b = scope.spawn(|| build(&second, &url, &["--remote-upload"]));
        vec![a.join().expect("first"), b.join().expect("second")]
    });
    for run in &runs {
        assert_eq!(warnings(run), 0, "{}", run.all());
    }
    assert_same_outputs(&first, &reference);
    assert_same_outputs(&second, &reference);
    // Whatever interleaving happened, the cache they left is complete and right.
    let third = clean_checkout(&reference);
    let run = build(&third, &url, &[]);
    assert!(run.stdout().contains(&format!("{EVERYTHING} downloaded, 0 built")), "{}", run.all());
    assert_same_outputs(&third, &reference);
}

/// The stage warnings of a run's human output (not the remote cache's own), sorted.
fn stage_warnings(run: &Run) -> Vec<String> {
    let mut found: Vec<String> = run
        .stderr()
        .lines()
        .filter(|line| line.starts_with("sprig: warning: ") && !line.contains("remote cache"))
        .map(str::to_owned)
        .collect();
    found.sort();
    found
}

#[test]
fn a_downloaded_node_repeats_the_warnings_of_its_conversion() {
    let Some(server) = nginx(false) else { return };
    // The repository's fern leaf has no hand trace: its conversion warns that it traced it.
    let reference = Project::empty();
    let painting = std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("assets-src/plants/fern-leaf.tga"))
        .expect("the sample painting");
    reference.write("plants/fern-leaf.tga", &painting);
    reference.write("plants/notes.txt", b"notes\n");
    reference.write(
        "sprig.toml",
        b"[plant-part.fern-leaf]\npainting = \"plants/fern-leaf.tga\"\n[copy.notes]\nsource = \"plants/notes.txt\"\n",
    );
    let local = stage_warnings(&reference.ok(&["build", "--all"]));
    assert!(!local.is_empty(), "the fern leaf gave no warning to repeat");
    let ci = clean_checkout(&reference);
    assert_eq!(stage_warnings(&build(&ci, &server.url(), &["--remote-upload"])), local);
    let desk = clean_checkout(&reference);
    let run = build(&desk, &server.url(), &[]);
    assert!(run.stdout().contains("2 downloaded, 0 built"), "{}", run.all());
    assert_same_outputs(&desk, &reference);
    assert_eq!(stage_warnings(&run), local, "{}", run.all());
    // JSON: the download event carries them.
    let json = build(&clean_checkout(&reference), &server.url(), &["--message-format", "json"]);
    let carried: usize =
        json.events("downloaded").iter().map(|event| event["warnings"].as_array().map_or(0, Vec::len)).sum();
    assert_eq!(carried, local.len());
}

/// `(method, uri)` of every request in the test log format.
fn requests(log: &str) -> Vec<(String, String)> {
    log.lines()
        .filter_map(|line| {
            let mut words = line.split(' ');
            Some((words.next()?.to_owned(), words.next()?.to_owned()))
        })
        .collect()
}

#[test]
fn an_uploading_build_sends_no_blob_the_server_has() {
    let Some(server) = nginx(false) else { return };
    let reference = local_reference();
    build(&clean_checkout(&reference), &server.url(), &["--remote-upload"]);
    let first = requests(&server.access_log());
    // The action entries are evicted, the blobs kept: a second CI build converts everything
    // again and must send only entries.
    std::fs::remove_dir_all(server.store("ac")).expect("evict the entries");
    let second_ci = clean_checkout(&reference);
    let run = build(&second_ci, &server.url(), &["--remote-upload"]);
    assert!(run.stdout().contains(&format!("{EVERYTHING} built")), "{}", run.all());
    let all = requests(&server.access_log());
    let second = &all[first.len()..];
    let puts_in = |part: &[(String, String)], space: &str| {
        part.iter()
            .filter(|(method, uri)| method == "PUT" && uri.contains(space))
            .map(|(_, uri)| uri.clone())
            .collect::<Vec<_>>()
    };
    assert_eq!(puts_in(second, "/cas/"), Vec::<String>::new(), "a blob was sent again");
    assert_eq!(puts_in(second, "/ac/").len(), EVERYTHING + CHAINED);
    assert!(second.iter().any(|(method, uri)| method == "HEAD" && uri.contains("/cas/")));
    // Over both builds, every blob was sent exactly once.
    let mut cas_puts = puts_in(&all, "/cas/");
    let sent = cas_puts.len();
    cas_puts.sort();
    cas_puts.dedup();
    assert_eq!(cas_puts.len(), sent);
    assert_eq!(sent, server.entries("cas").len());
    // And the cache it left is complete.
    let desk = clean_checkout(&reference);
    assert!(build(&desk, &server.url(), &[]).stdout().contains(&format!("{EVERYTHING} downloaded, 0 built")));
    assert_same_outputs(&desk, &reference);
}

/// A certificate authority and a server certificate for 127.0.0.1 it signed, made with openssl's
/// command line in `folder`: `(ca.pem, server.pem, server.key)`, or `None` (skipped) without it.
fn make_certificates(folder: &Path, name: &str) -> Option<(PathBuf, PathBuf, PathBuf)> {
    if Command::new("openssl").arg("version").output().is_err() {
        assert!(
            std::env::var_os("SPRIG_REQUIRE_PEER_TOOLS").is_none(),
            "openssl is not installed but SPRIG_REQUIRE_PEER_TOOLS is set (apt-get install openssl)"
        );
        eprintln!("SKIPPED: openssl is not installed (apt-get install openssl); HTTPS is untested here");
        return None;
    }
    let file = |suffix: &str| folder.join(format!("{name}-{suffix}"));
    let run = |args: &[&str]| {
        let out = Command::new("openssl").args(args).output().expect("run openssl");
        assert!(out.status.success(), "openssl {args:?}: {}", String::from_utf8_lossy(&out.stderr));
    };
    let text = |path: PathBuf| path.to_str().expect("utf-8 path").to_owned();
    let (ca, ca_key, key, request, certificate, extensions) =
        (file("ca.pem"), file("ca.key"), file("server.key"), file("server.csr"), file("server.pem"), file("ext.cnf"));
    std::fs::write(
        &extensions,
        "subjectAltName=IP:127.0.0.1\nbasicConstraints=CA:FALSE\nextendedKeyUsage=serverAuth\n",
    )
    .expect("extensions");
    let curve = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"];
    let mut args = vec!["req", "-x509", "-days", "2", "-subj", "/CN=sprig test CA", "-keyout"];
    let (ca_text, ca_key_text) = (text(ca.clone()), text(ca_key.clone()));
    args.extend([ca_key_text.as_str(), "-out", ca_text.as_str()]);
    args.extend(curve);
    args.extend(["-addext", "basicConstraints=critical,CA:TRUE", "-addext", "keyUsage=critical,keyCertSign"]);
    run(&args);
    let (key_text, request_text) = (text(key.clone()), text(request));
    let mut args = vec!["req", "-subj", "/CN=127.0.0.1", "-keyout", key_text.as_str(), "-out", request_text.as_str()];
    args.extend(curve);
    run(&args);
    let (certificate_text, extensions_text) = (text(certificate.clone()), text(extensions));
    run(&[
        "x509",
        "-req",
        "-days",
        "2",
        "-in",
        &request_text,
        "-CA",
        &ca_text,
        "-CAkey",
        &ca_key_text,
        "-CAcreateserial",
        "-out",
        &certificate_text,
        "-extfile",
        &extensions_text,
    ]);
    Some((ca, certificate, key))
}

#[test]
fn https_with_the_teams_own_ca_and_a_fallback_on_a_certificate_not_trusted() {
    let certificates = tempfile::tempdir().expect("temp dir");
    let Some((ca, certificate, key)) = make_certificates(certificates.path(), "team") else { return };
    let Some((other_ca, _, _)) = make_certificates(certificates.path(), "other") else { return };
    let Some(server) = nginx_listening(Listen::Tls { certificate, key }) else { return };
    assert!(server.url().starts_with("https://"));
    let reference = local_reference();
    let trusted = [("SPRIG_REMOTE_COST_MODEL", "0"), ("SPRIG_REMOTE_CA", ca.to_str().expect("utf-8"))];
    let ci = clean_checkout(&reference);
    let cold = build_with(&ci, &server.url(), &["--remote-upload"], &trusted);
    assert_eq!(warnings(&cold), 0, "{}", cold.all());
    assert_eq!(server.entries("ac").len(), EVERYTHING + CHAINED);
    let desk = clean_checkout(&reference);
    let warm = build_with(&desk, &server.url(), &[], &trusted);
    assert!(warm.stdout().contains(&format!("{EVERYTHING} downloaded, 0 built")), "{}", warm.all());
    assert_same_outputs(&desk, &reference);

    // Signed by a CA the client does not trust (the Mozilla roots, or another team's CA): one
    // warning, local conversion, the same bytes.
    let other = [("SPRIG_REMOTE_COST_MODEL", "0"), ("SPRIG_REMOTE_CA", other_ca.to_str().expect("utf-8"))];
    for env in [&[("SPRIG_REMOTE_COST_MODEL", "0")][..], &other[..]] {
        let desk = clean_checkout(&reference);
        let run = build_with(&desk, &server.url(), &[], env);
        assert_eq!(warnings(&run), 1, "{}", run.all());
        assert!(run.stderr().contains("TLS failed"), "{}", run.all());
        assert!(run.stdout().contains(&format!("{EVERYTHING} built")), "{}", run.all());
        assert!(!run.stdout().contains("downloaded"), "{}", run.all());
        assert_same_outputs(&desk, &reference);
    }

    // A CA file that holds no certificate is refused before building, naming the variable.
    let not_pem = certificates.path().join("not.pem");
    std::fs::write(&not_pem, "not a certificate\n").expect("write");
    let run = Run(clean_checkout(&reference)
        .command(&["build", "--all", "--remote-cache", &server.url()])
        .env("SPRIG_REMOTE_CA", &not_pem)
        .output()
        .expect("run sprig"));
    assert_ne!(run.code(), 0);
    assert!(run.stderr().contains("SPRIG_REMOTE_CA"), "{}", run.all());
}

/// Copies of copies: `c` from `b` from `a` from a source, a chain three levels deep.
fn copy_chain() -> Project {
    let project = Project::empty();
    project.write("notes.txt", b"notes\n");
    project.write("sprig.toml", b"[copy.a]\nsource = \"notes.txt\"\n[copy.b]\nfrom = \"a\"\n[copy.c]\nfrom = \"b\"\n");
    project
}

#[test]
fn over_a_20_ms_round_trip_a_chain_three_deep_is_looked_up_at_once() {
    let Some(server) = nginx(false) else { return };
    let ci = copy_chain();
    build(&ci, &server.url(), &["--remote-upload"]);
    assert_eq!(server.entries("ac").len(), 3 + 2, "b and c under their chain keys too");
    let before = requests(&server.access_log()).len();
    let proxy = LatencyProxy::start(server.port, Duration::from_millis(10));
    let desk = clean_checkout(&ci);
    let run = build(&desk, &proxy.url(), &["--message-format", "json"]);
    assert_eq!(run.events("downloaded").len(), 3, "{}", run.all());
    assert!(run.events("finished").is_empty(), "{}", run.all());
    assert_eq!(desk.snapshot(), ci.snapshot());
    // One lookup per node, the three in flight at once: the chain waits one round trip, not one
    // per level (which would need one connection at a time, reused).
    let asked = requests(&server.access_log())[before..].to_vec();
    assert_eq!(asked.len(), 3, "{asked:?}");
    assert!(asked.iter().all(|(method, uri)| method == "GET" && uri.contains("/ac/")), "{asked:?}");
    assert_eq!((proxy.peak(), proxy.accepted()), (3, 3));
}

/// A project of `count` tiny distance fields (8x8 masks): the cheapest conversions sprig has.
fn tiny_fields(count: usize) -> Project {
    let project = Project::empty();
    let mut manifest = String::from("[defaults.sdf]\nformats = [\"tga\", \"dds\"]\nspread = 2\n");
    for index in 0..count {
        let mask = graph_support::disc_tga(8, 8, (4.0, 4.0), 1.0 + index as f32 / 16.0);
        project.write(&format!("masks/m{index}.tga"), &mask);
        manifest.push_str(&format!("[sdf.m{index}]\nsource = \"masks/m{index}.tga\"\n"));
    }
    project.write("sprig.toml", manifest.as_bytes());
    project
}

/// nginx, and a project of `count` tiny fields whose CI build filled it.
fn filled_tiny_fields(count: usize) -> Option<(Nginx, Project)> {
    let server = nginx(false)?;
    let ci = tiny_fields(count);
    build(&ci, &server.url(), &["--remote-upload"]);
    Some((server, ci))
}

#[test]
fn nodes_the_cost_model_converts_ask_nothing() {
    let count = 40;
    let Some((server, ci)) = filled_tiny_fields(count) else { return };
    let before = requests(&server.access_log()).len();
    let desk = clean_checkout(&ci);
    let run = build_with(&desk, &server.url(), &["--message-format", "json"], &[]);
    let summary = &run.events("summary")[0]["summary"];
    assert_eq!(summary["failed"], 0);
    let downloaded = summary["downloaded"].as_u64().expect("downloaded") as usize;
    assert_eq!(downloaded + summary["built"].as_u64().expect("built") as usize, count);
    assert_eq!(warnings(&run), 0, "{}", run.all());
    // Every entry is there, so every lookup is a hit: a node converted here asked nothing.
    let asked = requests(&server.access_log())[before..]
        .iter()
        .filter(|(method, uri)| method == "GET" && uri.contains("/ac/"))
        .count();
    assert_eq!(asked, downloaded, "{}", run.all());
    let (got, want) = (desk.snapshot(), ci.snapshot());
    assert_eq!(got, want, "outputs differ: {:?}", differences(&got, &want));
}

#[test]
fn over_a_5_ms_round_trip_a_cold_build_uploads_and_a_clean_checkout_downloads_everything() {
    let Some(server) = nginx(false) else { return };
    let proxy = LatencyProxy::start(server.port, Duration::from_micros(2500));
    let reference = local_reference();
    let ci = Project::sample();
    let cold = build(&ci, &proxy.url(), &["--remote-upload"]);
    assert!(cold.stdout().contains(&format!("{EVERYTHING} built")), "{}", cold.all());
    assert_eq!(warnings(&cold), 0, "{}", cold.all());
    assert_eq!(server.entries("ac").len(), EVERYTHING + CHAINED);
    let desk = clean_checkout(&ci);
    let run = build(&desk, &proxy.url(), &["--message-format", "json"]);
    assert_eq!(run.events("downloaded").len(), EVERYTHING, "{}", run.all());
    assert!(run.events("finished").is_empty(), "{}", run.all());
    assert_same_outputs(&desk, &reference);
}

#[test]
fn lookups_fill_the_remote_jobs_bound_whatever_j_is() {
    let count = 40;
    let Some((server, ci)) = filled_tiny_fields(count) else { return };
    // 2 ms round trips: 40 nodes of two round trips each overlap only if several are in flight.
    let proxy = LatencyProxy::start(server.port, Duration::from_millis(1));
    let bound = 6;
    let desk = clean_checkout(&ci);
    let jobs = bound.to_string();
    let run = build(&desk, &proxy.url(), &["-j", "1", "--remote-jobs", &jobs]);
    assert!(run.stdout().contains(&format!("{count} downloaded, 0 built")), "{}", run.all());
    assert_eq!(desk.snapshot(), ci.snapshot());
    // One connection per request in flight: the bound is reached, never passed, and the
    // connections are kept and reused rather than opened per request.
    assert_eq!(proxy.peak(), bound, "accepted {}", proxy.accepted());
    assert_eq!(proxy.accepted(), bound);
    // The environment and the manifest set it too (the flag wins over both).
    let from_env = LatencyProxy::start(server.port, Duration::from_millis(1));
    build_with(
        &clean_checkout(&ci),
        &from_env.url(),
        &[],
        &[("SPRIG_REMOTE_COST_MODEL", "0"), ("SPRIG_REMOTE_JOBS", "3")],
    );
    assert_eq!(from_env.peak(), 3);
    let from_manifest = LatencyProxy::start(server.port, Duration::from_millis(1));
    let desk = clean_checkout(&ci);
    let mut manifest = std::fs::read_to_string(desk.root().join("assets-src/sprig.toml")).expect("manifest");
    manifest.push_str(&format!("[remote-cache]\nurl = \"{}\"\njobs = 2\n", from_manifest.url()));
    desk.write("sprig.toml", manifest.as_bytes());
    let mut command = desk.command(&["build", "--all"]);
    command.env("SPRIG_REMOTE_COST_MODEL", "0");
    for proxy in ["http_proxy", "HTTP_PROXY", "all_proxy", "ALL_PROXY"] {
        command.env_remove(proxy);
    }
    let run = Run(command.output().expect("run sprig"));
    assert!(run.stdout().contains(&format!("{count} downloaded, 0 built")), "{}", run.all());
    assert_eq!(from_manifest.peak(), 2);
}

#[test]
fn a_stalling_server_costs_one_timeout_with_many_requests_in_flight() {
    let listener = silent_server();
    let count = 40;
    let reference = tiny_fields(count);
    reference.ok(&["build", "--all"]);
    let desk = clean_checkout(&reference);
    let started = Instant::now();
    let url = format!("http://127.0.0.1:{}", listener.port);
    let run = build(&desk, &url, &["--remote-jobs", "16"]);
    let took = started.elapsed();
    assert_eq!(warnings(&run), 1, "{}", run.all());
    assert!(run.stdout().contains(&format!("{count} built")), "{}", run.all());
    assert_eq!(desk.snapshot(), reference.snapshot());
    // 16 lookups stalled at once, each given up on after SPRIG_REMOTE_TIMEOUT=1 s: one timeout in
    // all, not one per request (16 s) nor per node (40 s).
    assert!((1..=16).contains(&listener.accepted.load(Ordering::SeqCst)));
    assert!(took < Duration::from_secs(8), "{took:?}");
}

#[test]
fn over_a_20_ms_round_trip_cheap_nodes_convert_locally_and_explain_why() {
    let count = 40;
    let Some((server, ci)) = filled_tiny_fields(count) else { return };
    let proxy = LatencyProxy::start(server.port, Duration::from_millis(10));
    let desk = clean_checkout(&ci);
    let run = build_with(&desk, &proxy.url(), &["--message-format", "json", "--remote-jobs", "2"], &[]);
    let finished = run.events("finished");
    assert!(!finished.is_empty(), "{}", run.all());
    assert_eq!(run.events("downloaded").len() + finished.len(), count);
    // Every entry is there: each node converted here was passed over by the cost model, or taken
    // by a local job that would have waited, and says so, with both estimates, the cache's the
    // larger, once there are any.
    for event in &finished {
        let reason = event["converted_locally"].as_str().expect("a reason");
        if reason == "converted while the cache's first answers were awaited" {
            continue;
        }
        let estimates: Vec<f64> =
            reason.split(|c: char| !(c.is_ascii_digit() || c == '.')).filter_map(|word| word.parse().ok()).collect();
        assert!(
            reason.starts_with("the cache is slower than converting this stage (est. ")
                || reason.starts_with("converting here is sooner than the cache could answer (est. "),
            "{reason}"
        );
        assert!(estimates.len() == 2 && estimates[0] > estimates[1], "{reason}");
    }
    assert_eq!(desk.snapshot(), ci.snapshot());
    // The same reason in --explain's words, once per node converted.
    let human = build_with(&clean_checkout(&ci), &proxy.url(), &["--explain", "--remote-jobs", "2"], &[]);
    let said = human.stdout().matches(": converted locally: ").count();
    let built: usize = human
        .stdout()
        .lines()
        .find(|line| line.ends_with(" up to date"))
        .and_then(|summary| summary.split(" built").next()?.rsplit(' ').next()?.parse().ok())
        .expect("a summary");
    assert!(said > 0 && said == built, "{}", human.all());
}
