//! Real faults under a build, through the binary: an output that cannot be replaced halfway
//! through a node's commit, bookkeeping files that cannot be written, and a kill while one long
//! node runs after many quick ones finished.

mod graph_support;

use std::process::Stdio;
use std::time::{Duration, Instant};

use graph_support::{MANIFEST, Project};

/// The outputs of `sdf.rocks`, in the order the node declares them.
const ROCKS: [&str; 3] = ["sdf/rocks.tga", "sdf/rocks.dds", "sdf/rocks.r32f.dds"];

fn rocks_spread_5(project: &Project) {
    project.write("sprig.toml", MANIFEST.replace("spread = 4", "spread = 5").as_bytes());
}

/// Names of files under `folder` whose names are sprig's temporary ones (staged files, backups).
fn temporary_files(folder: &std::path::Path) -> Vec<String> {
    graph_support::snapshot(folder).into_keys().filter(|name| name.ends_with(".tmp~")).collect()
}

/// A build that stalls (by fault injection, for `seconds`) at the first durable step whose
/// description holds `stall_on`; [`Stalled::start`] returns once it stalls.
struct Stalled {
    child: std::process::Child,
    stderr: std::io::BufReader<std::process::ChildStderr>,
}

impl Stalled {
    fn start(project: &Project, args: &[&str], stall_on: &str, seconds: u32) -> Self {
        let mut child = project
            .command(args)
            .env("SPRIG_FAULT_STALL_ON", stall_on)
            .env("SPRIG_FAULT_STALL_SECONDS", seconds.to_string())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn");
        let mut stderr = std::io::BufReader::new(child.stderr.take().expect("stderr"));
        let mut line = String::new();
        while !line.contains("fault injection: stalling") {
            line.clear();
            assert!(std::io::BufRead::read_line(&mut stderr, &mut line).expect("read") > 0, "no stall");
        }
        Self { child, stderr }
    }

    /// Waits for the end: the exit code, standard output, and standard error after the stall.
    fn finish(mut self) -> (Option<i32>, String, String) {
        let mut rest = String::new();
        std::io::Read::read_to_string(&mut self.stderr, &mut rest).expect("read");
        let output = self.child.wait_with_output().expect("wait");
        (output.status.code(), String::from_utf8_lossy(&output.stdout).into_owned(), rest)
    }
}

#[test]
fn an_output_that_cannot_be_replaced_midway_leaves_every_output_of_its_node_as_it_was() {
    let project = Project::sample();
    project.ok(&["build", "--all"]);
    let before = project.snapshot();
    rocks_spread_5(&project);
    // The second output's place is taken by a folder with a file in it: the first output is
    // replaced before the second fails, and must be put back.
    let blocked = project.out(ROCKS[1]);
    std::fs::remove_file(&blocked).expect("remove");
    std::fs::create_dir_all(blocked.join("inside")).expect("folder");
    std::fs::write(blocked.join("inside/keep.txt"), b"mine").expect("write");

    let run = project.sprig(&["build", "--all"]);
    assert_eq!(run.code(), 1, "{}", run.all());
    assert!(run.stderr().contains("sdf/rocks.dds: cannot set the previous file aside"), "{}", run.all());
    assert!(run.stderr().contains("the node's other outputs were left as they were"), "{}", run.all());
    let after = project.snapshot();
    for output in [ROCKS[0], ROCKS[2]] {
        assert_eq!(after.get(output), before.get(output), "{output} changed");
    }
    assert_eq!(after.get("sdf/rocks.dds/inside/keep.txt").map(Vec::as_slice), Some(b"mine".as_slice()));
    assert_eq!(temporary_files(&project.root().join("build-out")), Vec::<String>::new());
    // The state still holds the old record: once the place is free the node runs again, and
    // the result equals a clean build of the new manifest.
    std::fs::remove_dir_all(&blocked).expect("free the place");
    assert!(project.built(&["build", "--all"]).contains(&"sdf:rocks".to_owned()));
    project.assert_build_out_is(&Project::clean_sample_build(rocks_spread_5), "against a clean build");
}

/// A build whose bookkeeping file `blocked` (under `build-out/`) cannot be written, because a
/// folder with a file in it stands in its place.
fn build_with_blocked(blocked: &str) -> (Project, graph_support::Run) {
    let project = Project::sample();
    project.ok(&["build", "--all"]);
    rocks_spread_5(&project);
    let path = project.out(blocked);
    let _ = std::fs::remove_file(&path);
    std::fs::create_dir_all(path.join("inside")).expect("folder");
    let run = project.sprig(&["build", "--all"]);
    (project, run)
}

#[test]
fn a_manifest_that_cannot_be_written_still_gets_the_summary_and_keeps_the_state() {
    let (project, run) = build_with_blocked("manifest.json");
    assert_ne!(run.code(), 0, "{}", run.all());
    assert!(run.stdout().contains("2 built, 5 up to date"), "no summary line:\n{}", run.all());
    assert!(run.stderr().contains("manifest.json: cannot write"), "{}", run.all());
    std::fs::remove_dir_all(project.out("manifest.json")).expect("free the place");
    // The records were saved: nothing rebuilds, and the manifest is written again.
    assert_eq!(project.built(&["build", "--all"]), Vec::<String>::new());
    project.assert_build_out_is(&Project::clean_sample_build(rocks_spread_5), "against a clean build");
}

/// The same after one edited source (the change path, which patches `manifest.json` in place):
/// the build stalls in its first job while a folder takes the manifest's place, so the change
/// path has begun before the patch fails. The summary line comes, then the error; nothing is lost.
#[test]
fn a_manifest_that_cannot_be_patched_on_the_change_path_still_gets_the_summary() {
    let project = Project::sample();
    project.ok(&["build", "--all"]);
    project.write("notes.txt", b"other notes\n");
    let build = Stalled::start(&project, &["build", "--all"], "build-out/files/notes", 3);
    let manifest = project.out("manifest.json");
    std::fs::remove_file(&manifest).expect("remove");
    std::fs::create_dir_all(manifest.join("inside")).expect("folder");
    let (code, stdout, stderr) = build.finish();
    assert_ne!(code, Some(0), "{stdout}\n{stderr}");
    assert!(stdout.contains("2 built, 5 up to date"), "no summary line:\n{stdout}\n{stderr}");
    assert!(stderr.contains("manifest.json: cannot"), "{stderr}");
    std::fs::remove_dir_all(&manifest).expect("free the place");
    assert_eq!(project.built(&["build", "--all"]), Vec::<String>::new());
    let expected = Project::clean_sample_build(|clean| clean.write("notes.txt", b"other notes\n"));
    project.assert_build_out_is(&expected, "against a clean build");
}

#[test]
fn a_state_or_stat_cache_that_cannot_be_saved_is_an_error_naming_it_after_the_summary() {
    for (blocked, says) in
        [(".sprig/state", "cannot save the build state"), (".sprig/stat-cache", "cannot save the stat cache")]
    {
        let (project, run) = build_with_blocked(blocked);
        assert_ne!(run.code(), 0, "{blocked}: {}", run.all());
        assert!(run.stdout().contains(" built, "), "{blocked}: no summary line:\n{}", run.all());
        assert!(run.stderr().contains(&format!("{blocked}: {says}")), "{blocked}: {}", run.all());
        // The manifest was still written, from the records in memory.
        let clean = Project::clean_sample_build(rocks_spread_5);
        assert_eq!(project.snapshot().get("manifest.json"), clean.get("manifest.json"), "{blocked}: manifest.json");
    }
}

#[test]
fn a_graph_snapshot_that_cannot_be_written_is_only_a_warning() {
    let project = Project::sample();
    std::fs::create_dir_all(project.out(".sprig/graph/inside")).expect("folder");
    let run = project.ok(&["build", "--all"]);
    assert!(run.stderr().contains("warning: cannot save the planned graph"), "{}", run.all());
    project.assert_build_out_is(&Project::clean_sample_build(|_| {}), "against a clean build");
}

/// Thirteen quick nodes and a long one (its commit stalls, by fault injection, for two minutes):
/// killed while the long one runs, the next build runs only the long one, because the records of
/// the quick ones were saved while it ran.
#[test]
fn a_kill_during_a_long_node_keeps_the_quick_nodes_finished_before_it() {
    let project = Project::empty();
    let mut manifest = String::from("[copy.long]\nsource = \"long.txt\"\n");
    project.write("long.txt", b"long\n");
    let quick: Vec<String> = (0..13).map(|index| format!("copy:quick{index}")).collect();
    for index in 0..13 {
        project.write(&format!("quick{index}.txt"), format!("quick {index}\n").as_bytes());
        manifest.push_str(&format!("[copy.quick{index}]\nsource = \"quick{index}.txt\"\n"));
    }
    project.write("sprig.toml", manifest.as_bytes());
    // Its standard error stays open (held by `build`) while it is killed.
    let mut build =
        Stalled::start(&project, &["build", "--all", "-j2", "--message-format", "json"], "build-out/files/long", 120);
    // Wait (while the long node stalls) until the state holds every quick node: the save must
    // come on its own, not when a node finishes, since none finishes any more.
    let sprig_project = sprig::graph::paths::Project::open(project.root()).expect("project");
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let (state, _) = sprig::graph::state::State::load(&sprig_project);
        if quick.iter().all(|id| state.get(id).is_some()) {
            assert!(state.get("copy:long").is_none(), "the long node is recorded before its outputs are written");
            break;
        }
        assert!(Instant::now() < deadline, "the quick nodes were not saved while the long one ran");
        std::thread::sleep(Duration::from_millis(100));
    }
    assert!(build.child.try_wait().expect("try_wait").is_none(), "the build ended before the kill");
    build.child.kill().expect("kill");
    build.child.wait().expect("reap");
    assert_eq!(project.built(&["build", "--all"]), ["copy:long"]);
    assert_eq!(project.built(&["build", "--all"]), Vec::<String>::new());
}

/// Everything under `build-out/` (sprig's own files included) that holds `needle`.
fn files_holding(project: &Project, needle: &[u8]) -> Vec<String> {
    let mut found: Vec<String> = graph_support::snapshot(&project.root().join("build-out"))
        .into_iter()
        .filter(|(_, bytes)| bytes.windows(needle.len()).any(|window| window == needle))
        .map(|(name, _)| name)
        .collect();
    for own in ["state", "stat-cache", "fastpath", "graph"] {
        let bytes = std::fs::read(project.out(&format!(".sprig/{own}"))).unwrap_or_default();
        if bytes.windows(needle.len()).any(|window| window == needle) {
            found.push(own.to_owned());
        }
    }
    found
}

/// A project copying `notes.txt`, and a folder outside it holding `secret.txt`.
fn copy_beside_an_outside_secret() -> (Project, tempfile::TempDir) {
    let project = Project::empty();
    let outside = tempfile::tempdir().expect("outside");
    std::fs::write(outside.path().join("secret.txt"), b"SECRET-FROM-OUTSIDE\n").expect("secret");
    project.write("sprig.toml", b"[copy.notes]\nsource = \"notes.txt\"\n");
    project.write("notes.txt", b"plain notes\n");
    (project, outside)
}

/// A source that is a regular file when the build is planned and a link to a file outside the
/// project when its node reads it (swapped while the build stalls between the two) is refused at
/// the read, naming the file: the outside bytes reach neither an output nor `manifest.json`.
#[test]
fn a_source_swapped_for_an_outside_link_after_planning_is_refused_when_read() {
    let (project, outside) = copy_beside_an_outside_secret();
    let build = Stalled::start(&project, &["build", "--all"], "/.sprig/running", 2);
    // Planned (the source was probed and hashed as a regular file); now it becomes a link.
    let link = project.root().join("assets-src/link.tmp");
    std::os::unix::fs::symlink(outside.path().join("secret.txt"), &link).expect("link");
    std::fs::rename(&link, project.source("notes.txt")).expect("swap");
    let (code, _, rest) = build.finish();
    assert_eq!(code, Some(1), "{rest}");
    assert!(rest.contains("assets-src/notes.txt: refused: resolves to"), "{rest}");
    assert!(rest.contains("outside"), "{rest}");
    assert_eq!(files_holding(&project, b"SECRET-FROM-OUTSIDE"), Vec::<String>::new());
    assert!(!project.out("files/notes").exists());
}

/// The same race without a pause: one thread swaps a source between a regular file and a link
/// to an outside file as fast as it can while builds run; no build ever lets the outside bytes
/// into `build-out/`, whether the swap is caught at planning (exit 2) or at the read (exit 1).
/// A stress check beside the test above: the window between planning and reading is too narrow
/// for it to catch a read that follows links on every run.
#[test]
fn builds_racing_a_source_swapped_for_an_outside_link_never_copy_the_outside_file() {
    let (project, outside) = copy_beside_an_outside_secret();
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let swapper = {
        let (stop, source, folder, secret) = (
            stop.clone(),
            project.source("notes.txt"),
            project.root().join("assets-src"),
            outside.path().join("secret.txt"),
        );
        std::thread::spawn(move || {
            let mut swaps = 0u64;
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                let next = folder.join("next.tmp");
                if swaps.is_multiple_of(2) {
                    std::os::unix::fs::symlink(&secret, &next).expect("link");
                } else {
                    std::fs::write(&next, format!("plain notes {swaps}\n")).expect("write");
                }
                std::fs::rename(&next, &source).expect("swap");
                swaps += 1;
            }
            swaps
        })
    };
    let mut codes = std::collections::BTreeMap::new();
    for _ in 0..30 {
        let run = project.sprig(&["build", "--all"]);
        *codes.entry(run.code()).or_insert(0) += 1;
        assert!([0, 1, 2].contains(&run.code()), "{}", run.all());
        assert_eq!(files_holding(&project, b"SECRET-FROM-OUTSIDE"), Vec::<String>::new(), "{}", run.all());
    }
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let swaps = swapper.join().expect("swapper");
    assert!(swaps > 30, "only {swaps} swaps");
    assert!(codes.keys().any(|code| *code != 0), "the link was never seen: {codes:?}");
    eprintln!("exit codes over 30 builds: {codes:?}, {swaps} swaps");
}
