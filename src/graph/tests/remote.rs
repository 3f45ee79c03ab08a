//! The remote cache in the engine, on the in-memory disk with an in-memory store: what one project
//! uploads another downloads instead of running, a node whose discovered dependency has other
//! bytes on the reader's disk runs instead (and so does the node below it, whose entry found by
//! its chain key was made for another key), and the download leaves the reader's state as a build
//! would (the next run is a no-op). A chain is looked up all at once, by its chain keys.

use super::*;
use crate::graph::remote::{BlobStore, MemoryStore, Remote, Space, StoreError};

const INCLUDING: &str = r#"
[echo.a]
sources = ["a.txt"]
[echo.b]
uses = ["a"]
prefix = "b:"
"#;

fn including(included: &str) -> TestProject {
    let project = TestProject::new(INCLUDING);
    project.write("a.txt", "alpha\n#include inc.txt\n");
    project.write("inc.txt", included);
    project
}

fn run_remote(project: &TestProject, store: &Arc<MemoryStore>, upload: bool) -> Summary {
    // The cost model off: every node asks, so the counts below do not depend on timing.
    let remote =
        Remote { store: store.clone(), upload, display: "memory".into(), cost_model: false, jobs: 4, inline_bytes: 0 };
    let options = BuildOptions { remote: Some(remote), ..options(Mode::Build, 2, 2, None) };
    exec::run(&project.open().expect("open"), kinds_v1(), &options, &mut Reporter::silent()).expect("build")
}

#[test]
fn what_one_project_uploads_another_downloads_unless_a_discovered_input_differs() {
    let store = Arc::new(MemoryStore::default());
    let ci = including("included\n");
    let summary = run_remote(&ci, &store, true);
    assert_eq!((summary.built, summary.downloaded), (2, 0));

    let desk = including("included\n");
    let summary = run_remote(&desk, &store, false);
    assert_eq!((summary.built, summary.downloaded), (0, 2));
    assert_eq!(desk.output("echo/a.txt"), ci.output("echo/a.txt"));
    assert_eq!(desk.output("echo/b.txt"), ci.output("echo/b.txt"));
    // Recorded as built: a no-op next, and a change to the included file is still seen.
    let summary = run_remote(&desk, &store, false);
    assert_eq!((summary.built, summary.downloaded, summary.up_to_date), (0, 0, 2));
    desk.write("inc.txt", "changed\n");
    let summary = desk.build();
    assert_eq!(built(&summary), ["echo:a", "echo:b"]);

    // The entry of a says it read inc.txt with other bytes than this desk has: a runs, and so
    // b (whose input changed) does too. b's chain key is the same (it names a's sources, and
    // inc.txt is none of them), but the entry found by it was made for another key of b: it is
    // never written.
    let other = including("other\n");
    let summary = run_remote(&other, &store, false);
    assert_eq!((summary.built, summary.downloaded), (2, 0));
    assert_eq!(other.output("echo/a.txt"), "alpha\nother\n");
    assert_eq!(other.output("echo/b.txt"), "b:alpha\nother\n");
}

/// `[echo.n0]` from a source, then `n1` uses `n0`, and so on: a chain `depth` nodes deep.
fn echo_chain(depth: usize) -> TestProject {
    let mut manifest = String::from("[echo.n0]\nsources = [\"n0.txt\"]\n");
    for index in 1..depth {
        manifest.push_str(&format!("[echo.n{index}]\nuses = [\"n{}\"]\nprefix = \"{index}:\"\n", index - 1));
    }
    let project = TestProject::new(&manifest);
    project.write("n0.txt", "source\n");
    project
}

fn run_far(project: &TestProject, store: &Arc<SlowStore>, upload: bool, inline_bytes: usize) -> Summary {
    let remote =
        Remote { store: store.clone(), upload, display: "far".into(), cost_model: false, jobs: 8, inline_bytes };
    let options = BuildOptions { remote: Some(remote), ..options(Mode::Build, 1, 1, None) };
    exec::run(&project.open().expect("open"), kinds_v1(), &options, &mut Reporter::silent()).expect("build")
}

#[test]
fn a_chain_is_looked_up_at_once_by_its_chain_keys() {
    const DEPTH: usize = 4;
    let store = Arc::new(SlowStore::default());
    let ci = echo_chain(DEPTH);
    assert_eq!(run_far(&ci, &store, true, 1 << 10).built, DEPTH);
    // A node entry per node, and a chain entry per node with an input another node makes.
    let entries = store.memory.blobs.lock().expect("lock").keys().filter(|(space, _)| *space == Space::Ac).count();
    assert_eq!(entries, 2 * DEPTH - 1);
    for inline_bytes in [1 << 10, 0] {
        let store = Arc::new(SlowStore::default());
        run_far(&echo_chain(DEPTH), &store, true, inline_bytes);
        store.entries_asked.store(0, Ordering::SeqCst);
        store.peak.store(0, Ordering::SeqCst);
        let desk = echo_chain(DEPTH);
        let summary = run_far(&desk, &store, false, 0);
        assert_eq!((summary.built, summary.downloaded), (0, DEPTH));
        // One lookup per node, all in flight at once: the chain waits one round trip for its
        // entries (two where the blobs are not inlined), not one per level.
        assert_eq!(store.entries_asked.load(Ordering::SeqCst), DEPTH);
        assert_eq!(store.peak.load(Ordering::SeqCst), DEPTH);
        for index in 0..DEPTH {
            let path = format!("echo/n{index}.txt");
            assert_eq!(desk.output(&path), ci.output(&path));
        }
        let summary = run_far(&desk, &store, false, 0);
        assert_eq!((summary.built, summary.downloaded, summary.up_to_date), (0, 0, DEPTH));
    }
}

#[test]
fn a_chain_below_a_changed_source_is_converted_and_entries_without_chain_keys_still_serve() {
    const DEPTH: usize = 3;
    let store = Arc::new(SlowStore::default());
    run_far(&echo_chain(DEPTH), &store, true, 1 << 10);
    // The desk's source differs: nothing of the chain is in the cache, and nothing is written from
    // it (the chain keys differ too).
    let desk = echo_chain(DEPTH);
    desk.write("n0.txt", "changed\n");
    let summary = run_far(&desk, &store, false, 0);
    assert_eq!((summary.built, summary.downloaded), (DEPTH, 0));
    assert_eq!(desk.output("echo/n2.txt"), "2:1:changed\n");
    // A cache without chain entries (as written before them): each node is found by its node key
    // once its inputs are done, after its chain lookup missed.
    assert_eq!(remove_chain_entries(&store), DEPTH - 1);
    store.entries_asked.store(0, Ordering::SeqCst);
    let desk = echo_chain(DEPTH);
    let summary = run_far(&desk, &store, false, 0);
    assert_eq!((summary.built, summary.downloaded), (0, DEPTH));
    assert_eq!(store.entries_asked.load(Ordering::SeqCst), 2 * DEPTH - 1);
    assert_eq!(desk.output("echo/n2.txt"), "2:1:source\n");
}

/// Removes the chain entries an uploading build stored (each is put after its node's entry, with
/// the same bytes), as a cache filled before chain keys lacks them; returns how many.
fn remove_chain_entries(store: &SlowStore) -> usize {
    let chain_entries: Vec<(Space, String)> = {
        let puts = store.memory.puts.lock().expect("lock");
        let blobs = store.memory.blobs.lock().expect("lock");
        let entries: Vec<&(Space, String)> = puts.iter().filter(|(space, _)| *space == Space::Ac).collect();
        entries
            .iter()
            .enumerate()
            .filter(|(at, entry)| entries[..*at].iter().any(|earlier| blobs[*earlier] == blobs[**entry]))
            .map(|(_, entry)| (*entry).clone())
            .collect()
    };
    store.memory.blobs.lock().expect("lock").retain(|key, _| !chain_entries.contains(key));
    chain_entries.len()
}

fn action_entries(store: &SlowStore) -> usize {
    store.memory.blobs.lock().expect("lock").keys().filter(|(space, _)| *space == Space::Ac).count()
}

/// An older cache: node entries that name no key and no chain entries. An uploading build that
/// downloads from it stores each entry under its chain key too, naming its key, so that the next
/// desk finds the chain at once.
#[test]
fn an_uploading_build_backfills_the_chain_entries_an_older_cache_lacks() {
    use prost::Message as _;
    const DEPTH: usize = 3;
    let store = Arc::new(SlowStore::default());
    let ci = echo_chain(DEPTH);
    run_far(&ci, &store, true, 1 << 10);
    assert_eq!(remove_chain_entries(&store), DEPTH - 1);
    for bytes in store
        .memory
        .blobs
        .lock()
        .expect("lock")
        .iter_mut()
        .filter(|(key, _)| key.0 == Space::Ac)
        .map(|(_, bytes)| bytes)
    {
        let mut entry = crate::graph::remote::proto::ActionResult::decode(bytes.as_slice()).expect("entry");
        let mut meta: crate::graph::remote::NodeMeta = serde_json::from_slice(&entry.stdout_raw).expect("meta");
        meta.key = None;
        entry.stdout_raw = serde_json::to_vec(&meta).expect("json");
        *bytes = entry.encode_to_vec();
    }
    assert_eq!(action_entries(&store), DEPTH);

    // A read-only desk backfills nothing.
    let summary = run_far(&echo_chain(DEPTH), &store, false, 0);
    assert_eq!((summary.built, summary.downloaded), (0, DEPTH));
    assert_eq!(action_entries(&store), DEPTH);

    let uploader = echo_chain(DEPTH);
    let summary = run_far(&uploader, &store, true, 0);
    assert_eq!((summary.built, summary.downloaded), (0, DEPTH));
    assert_eq!(action_entries(&store), 2 * DEPTH - 1, "a chain entry per node with a produced input");

    store.entries_asked.store(0, Ordering::SeqCst);
    store.peak.store(0, Ordering::SeqCst);
    let desk = echo_chain(DEPTH);
    let summary = run_far(&desk, &store, false, 0);
    assert_eq!((summary.built, summary.downloaded), (0, DEPTH));
    assert_eq!(store.entries_asked.load(Ordering::SeqCst), DEPTH, "one lookup per node");
    assert_eq!(store.peak.load(Ordering::SeqCst), DEPTH, "all at once");
    for index in 0..DEPTH {
        let path = format!("echo/n{index}.txt");
        assert_eq!(desk.output(&path), ci.output(&path));
    }
}

/// A store whose every read takes 50 ms (a server far slower than an echo node converts), counting
/// the action entries asked for and the most of them in flight at once.
#[derive(Debug, Default)]
struct SlowStore {
    memory: MemoryStore,
    entries_asked: AtomicUsize,
    in_flight: AtomicUsize,
    peak: AtomicUsize,
}

impl BlobStore for SlowStore {
    fn get(&self, space: Space, hash: &str, limit: u64) -> Result<Option<Vec<u8>>, StoreError> {
        if space == Space::Ac {
            self.entries_asked.fetch_add(1, Ordering::SeqCst);
            let now = self.in_flight.fetch_add(1, Ordering::SeqCst) + 1;
            self.peak.fetch_max(now, Ordering::SeqCst);
        }
        std::thread::sleep(Duration::from_millis(50));
        if space == Space::Ac {
            self.in_flight.fetch_sub(1, Ordering::SeqCst);
        }
        self.memory.get(space, hash, limit)
    }

    fn contains(&self, space: Space, hash: &str) -> Result<bool, StoreError> {
        self.memory.contains(space, hash)
    }

    fn put(&self, space: Space, hash: &str, bytes: &[u8]) -> Result<(), StoreError> {
        self.memory.put(space, hash, bytes)
    }
}

/// `count` independent echo nodes, `n0` to `n{count - 1}`.
fn echo_nodes(count: usize) -> TestProject {
    let manifest: String = (0..count).map(|index| format!("[echo.n{index}]\nsources = [\"n{index}.txt\"]\n")).collect();
    let project = TestProject::new(&manifest);
    for index in 0..count {
        project.write(&format!("n{index}.txt"), &format!("node {index}\n"));
    }
    project
}

#[test]
fn a_store_slower_than_converting_is_asked_only_for_the_first_nodes_while_jobs_convert_the_rest() {
    const NODES: usize = 40;
    let make = || echo_nodes(NODES);
    let store = Arc::new(SlowStore::default());
    let build = |project: &TestProject, upload: bool| {
        let remote =
            Remote { store: store.clone(), upload, display: "slow".into(), cost_model: true, jobs: 2, inline_bytes: 0 };
        let options = BuildOptions { remote: Some(remote), ..options(Mode::Build, 2, 2, None) };
        exec::run(&project.open().expect("open"), kinds_v1(), &options, &mut Reporter::silent()).expect("build")
    };
    let ci = make();
    // An uploading build asks for every node, whatever the cost.
    assert_eq!((build(&ci, true).built, store.entries_asked.load(Ordering::SeqCst)), (NODES, NODES));
    store.entries_asked.store(0, Ordering::SeqCst);

    let desk = make();
    let summary = build(&desk, false);
    assert_eq!(summary.downloaded + summary.built, NODES);
    // The first two lookups (--remote-jobs 2) ask, nothing being known yet. The local jobs do not
    // wait for them: the other 38 nodes are far more than two windows of lookups away, so they
    // convert from the back of the queue; and once answers are timed, what is left converts
    // sooner than the cache could answer.
    assert_eq!(summary.downloaded, 2);
    assert_eq!(store.entries_asked.load(Ordering::SeqCst), 2, "a node converted here asked nothing");
    for index in 0..NODES {
        let path = format!("echo/n{index}.txt");
        assert_eq!(desk.output(&path), ci.output(&path));
    }
}

#[test]
fn lookups_run_remote_jobs_at_a_time_beside_a_single_local_job() {
    const NODES: usize = 24;
    let make = || echo_nodes(NODES);
    let store = Arc::new(SlowStore::default());
    let build = |project: &TestProject, upload: bool, jobs: usize, remote_jobs: usize| {
        let remote = Remote {
            store: store.clone(),
            upload,
            display: "slow".into(),
            cost_model: false,
            jobs: remote_jobs,
            inline_bytes: 0,
        };
        let options = BuildOptions { remote: Some(remote), ..options(Mode::Build, jobs, jobs, None) };
        exec::run(&project.open().expect("open"), kinds_v1(), &options, &mut Reporter::silent()).expect("build")
    };
    let ci = make();
    let filled = build(&ci, true, 2, 4);
    assert_eq!((filled.built, filled.peak_remote_requests), (NODES, 4));
    let desk = make();
    let summary = build(&desk, false, 1, 6);
    assert_eq!((summary.downloaded, summary.built), (NODES, 0));
    // Every read takes 50 ms: with 24 nodes ready, 6 are always waiting on the store, whatever -j.
    assert_eq!(summary.peak_remote_requests, 6);
    for index in 0..NODES {
        let path = format!("echo/n{index}.txt");
        assert_eq!(desk.output(&path), ci.output(&path));
    }
}
