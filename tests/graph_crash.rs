//! Interrupted and concurrent builds, through the binary. A build killed at any moment (at every
//! durable step by fault injection, and by a real SIGKILL at moments spread over a build) leaves
//! nothing a later build takes as fresh: the next build's `build-out/` equals a clean build's, byte
//! for byte, and the one after it runs nothing. Two builds on one `build-out/` never overlap.

mod graph_support;

use std::io::{BufRead, BufReader};
use std::process::{Child, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use graph_support::{Project, disc_tga};

/// The sample project after a change that rebuilds most of it: new mask bytes, a new setting,
/// a new copy source.
fn change(project: &Project) {
    project.write("masks/hills.tga", &disc_tga(48, 32, (30.0, 10.0), 11.0));
    project.write("notes.txt", b"changed notes\n");
    let manifest = graph_support::MANIFEST.replace("spread = 4", "spread = 5");
    project.write("sprig.toml", manifest.as_bytes());
}

/// Runs a build that aborts at `step`; its exit code and the step's name (from its stderr).
fn abort_at(project: &Project, step: u64, env: &[(&str, &str)]) -> (i32, String) {
    let mut command = project.command(&["build", "--all", "-j1"]);
    command.env("SPRIG_FAULT_ABORT_AT", step.to_string());
    for (name, value) in env {
        command.env(name, value);
    }
    let output = command.output().expect("run");
    let stderr = String::from_utf8_lossy(&output.stderr);
    let name =
        stderr.lines().find_map(|line| line.split_once("fault injection: aborting at ")).map(|(_, at)| at.to_owned());
    (output.status.code().unwrap_or(-1), name.unwrap_or_default())
}

/// For every step of the build, in turn: kill there, rebuild, compare with the clean build.
/// Returns the names of the steps.
fn every_step(
    start: &Project,
    prepare: &dyn Fn(&Project),
    expected: &std::collections::BTreeMap<String, Vec<u8>>,
    env: &[(&str, &str)],
) -> Vec<String> {
    let mut steps = Vec::new();
    loop {
        let step = steps.len() as u64 + 1;
        let project = start.duplicate();
        prepare(&project);
        let (code, name) = abort_at(&project, step, env);
        if code == 0 {
            // Past the last step: the build finished.
            project.assert_build_out_is(expected, "uninterrupted");
            return steps;
        }
        assert_eq!(code, -1, "step {step}: the build should have been killed (exit by signal)");
        let rebuilt = project.ok(&["build", "--all"]);
        project.assert_build_out_is(expected, &format!("killed at step {name}\n{}", rebuilt.all()));
        assert!(
            project.built(&["build", "--all"]).is_empty(),
            "killed at step {name}: the build after the rebuild ran something"
        );
        steps.push(name);
        assert!(steps.len() < 500, "the build never finished");
    }
}

#[test]
fn a_first_build_killed_at_any_step_then_rebuilt_equals_a_clean_build() {
    let clean = Project::clean_sample_build(|_| {});
    let steps = every_step(&Project::sample(), &|_| {}, &clean, &[]).len();
    assert!(steps > 40, "only {steps} steps: the fault injection does not reach the outputs");
}

#[test]
fn an_incremental_build_killed_at_any_step_then_rebuilt_equals_a_clean_build() {
    let clean = Project::clean_sample_build(change);
    let before = Project::sample();
    before.ok(&["build", "--all"]);
    change(&before);
    let steps = every_step(&before, &|_| {}, &clean, &[]).len();
    assert!(steps > 20, "only {steps} steps");
}

/// The sample project built, and the clean build of it with one mask changed. A copy of a project
/// has new signatures everywhere, so each copy is built (a no-op that writes the fast path) before
/// the mask changes: the killed build then takes the change path (same manifests), appending to
/// the state log and never saving the stat cache.
fn one_mask_changed() -> (Project, Vec<u8>, std::collections::BTreeMap<String, Vec<u8>>) {
    let mask = disc_tga(48, 32, (30.0, 10.0), 11.0);
    let clean = Project::clean_sample_build(|clean| clean.write("masks/hills.tga", &mask));
    let before = Project::sample();
    before.ok(&["build", "--all"]);
    (before, mask, clean)
}

/// Before each killed build: a no-op in the copy (writing its fast path), then the mask change.
fn settle_then_change(mask: &[u8]) -> impl Fn(&Project) + '_ {
    move |project| {
        assert!(project.built(&["build", "--all"]).is_empty());
        project.write("masks/hills.tga", mask);
    }
}

fn is_state_step(step: &str, what: &str) -> bool {
    step.contains(what) && step.ends_with("/.sprig/state)")
}

#[test]
fn a_one_file_change_killed_at_any_step_even_while_appending_then_rebuilt_equals_a_clean_build() {
    let (before, mask, expected) = one_mask_changed();
    let prepare = settle_then_change(&mask);
    let steps = every_step(&before, &prepare, &expected, &[]);
    assert!(steps.iter().any(|step| is_state_step(step, "(half appended to ")), "no kill while appending: {steps:?}");
    assert!(!steps.iter().any(|step| step.contains("stat-cache")), "not the change path: {steps:?}");
    // The fast path is unsealed, patched in place and sealed again, and the build manifest's
    // lines are patched in place: a kill between any two of those writes is among the steps.
    let fast_path_patches =
        steps.iter().filter(|step| step.contains("(patched ") && step.ends_with("/.sprig/fastpath)"));
    assert!(fast_path_patches.count() >= 3, "the fast path is not patched in place: {steps:?}");
    assert!(
        steps.iter().any(|step| step.contains("(patched ") && step.ends_with("/build-out/manifest.json)")),
        "the build manifest is not patched in place: {steps:?}"
    );
}

#[test]
fn a_one_file_change_killed_at_any_step_while_compacting_the_log_then_rebuilt_equals_a_clean_build() {
    let (before, mask, expected) = one_mask_changed();
    let prepare = settle_then_change(&mask);
    let steps = every_step(&before, &prepare, &expected, &[("SPRIG_STATE_COMPACT_ABOVE", "0")]);
    let appended = steps.iter().position(|step| is_state_step(step, "(appended to "));
    let compacted = steps.iter().rposition(|step| is_state_step(step, "(saved "));
    assert!(
        matches!((appended, compacted), (Some(appended), Some(compacted)) if compacted > appended),
        "no kill while compacting the state log after appending: {steps:?}"
    );
    assert!(!steps.iter().any(|step| step.contains("stat-cache")), "not the change path: {steps:?}");
}

/// A project big enough that a build takes a while: `count` masks of `side` pixels, every format.
fn big_project(count: usize, side: u16) -> Project {
    let project = Project::empty();
    let mut manifest =
        String::from("[defaults.sdf]\nformats = [\"tga\", \"pfm\", \"dds\", \"r32f.dds\"]\nmethod = \"exact\"\n");
    for index in 0..count {
        let radius = f32::from(side) * (0.2 + 0.01 * index as f32);
        project.write(
            &format!("masks/m{index}.tga"),
            &disc_tga(side, side, (f32::from(side) * 0.5, f32::from(side) * 0.4), radius),
        );
        manifest.push_str(&format!(
            "[sdf.m{index}]\nsource = \"masks/m{index}.tga\"\n[copy.c{index}]\nsource = \"masks/m{index}.tga\"\n"
        ));
    }
    project.write("sprig.toml", manifest.as_bytes());
    project
}

#[test]
fn a_build_killed_by_sigkill_at_many_moments_then_rebuilt_equals_a_clean_build() {
    let clean = big_project(12, 512);
    let started = Instant::now();
    clean.ok(&["build", "--all", "-j2"]);
    let duration = started.elapsed();
    let expected = clean.snapshot();
    let pristine = big_project(12, 512);
    // Moments spread over a whole build, from right after start to near its end.
    for tenth in 0..10u32 {
        let project = pristine.duplicate();
        let mut child = project
            .command(&["build", "--all", "-j2"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("spawn");
        std::thread::sleep(duration * tenth / 10);
        let _ = child.kill();
        let _ = child.wait();
        let rebuilt = project.ok(&["build", "--all"]);
        project.assert_build_out_is(&expected, &format!("killed at {tenth}/10\n{}", rebuilt.all()));
        assert!(project.built(&["build", "--all"]).is_empty(), "killed at {tenth}/10: the next build ran something");
    }
}

/// Lines of a child's stderr, as they come.
fn stderr_lines(child: &mut Child) -> mpsc::Receiver<String> {
    lines_of(child.stderr.take().expect("stderr"))
}

/// Lines of a child's stdout, as they come.
fn stdout_lines(child: &mut Child) -> mpsc::Receiver<String> {
    lines_of(child.stdout.take().expect("stdout"))
}

fn lines_of(stream: impl std::io::Read + Send + 'static) -> mpsc::Receiver<String> {
    let (sender, receiver) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stream).lines().map_while(Result::ok) {
            if sender.send(line).is_err() {
                break;
            }
        }
    });
    receiver
}

fn wait_for_line(lines: &mpsc::Receiver<String>, needle: &str) -> String {
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        match lines.recv_timeout(left) {
            Ok(line) if line.contains(needle) => return line,
            Ok(_) => {}
            Err(error) => panic!("no line with {needle:?} ({error})"),
        }
    }
}

#[test]
fn a_second_build_waits_for_the_first_or_fails_at_once_with_no_wait() {
    let project = Project::sample();
    // The first build stalls right after taking the lock.
    let mut first = project
        .command(&["build", "--all"])
        .env("SPRIG_FAULT_STALL_AT", "1")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    let first_lines = stderr_lines(&mut first);
    wait_for_line(&first_lines, "stalling at step 1 (lock taken)");
    let pid = first.id();

    let refused = project.sprig(&["build", "--all", "--no-wait"]);
    assert_eq!(refused.code(), 1, "{}", refused.all());
    assert!(
        refused
            .stderr()
            .contains(&format!("build-out/ is locked by another sprig run (pid {pid}); not waiting (--no-wait)")),
        "{}",
        refused.all()
    );
    let check = project.sprig(&["build", "--all", "--check", "--no-wait"]);
    assert_eq!(check.code(), 1, "{}", check.all());
    assert!(check.stderr().contains("locked by another sprig run"), "{}", check.all());

    let mut second =
        project.command(&["build", "--all"]).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("spawn");
    let second_lines = stderr_lines(&mut second);
    wait_for_line(&second_lines, &format!("waiting for another sprig run (pid {pid}) to finish with build-out/"));
    assert!(second.try_wait().expect("try_wait").is_none(), "the second build did not wait");
    // With JSON messages, the wait is a JSON event like any other, and stderr stays empty.
    let mut third = project
        .command(&["build", "--all", "--message-format", "json"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    let third_lines = stdout_lines(&mut third);
    let waiting = wait_for_line(&third_lines, "\"event\":\"waiting\"");
    let event: serde_json::Value = serde_json::from_str(&waiting).expect("a JSON event");
    assert_eq!(event["pid"], pid, "{waiting}");
    assert_eq!(
        event["message"],
        format!("waiting for another sprig run (pid {pid}) to finish with build-out/ ..."),
        "{waiting}"
    );
    first.kill().expect("kill the first build");
    first.wait().expect("reap");
    let status = second.wait().expect("second");
    assert!(status.success());
    let third = third.wait_with_output().expect("third");
    assert!(third.status.success());
    assert_eq!(String::from_utf8_lossy(&third.stderr), "", "the JSON build wrote to stderr");
    for line in third_lines.iter() {
        serde_json::from_str::<serde_json::Value>(&line).unwrap_or_else(|_| panic!("not JSON: {line}"));
    }

    project.assert_build_out_is(&Project::clean_sample_build(|_| {}), "against a clean build");
}

/// A multi-output node's commit killed at each of its steps (every file staged, its journal,
/// each old file set aside, each rename, the commit) and at every other step of the build: the
/// next build first rolls back or keeps the commit, so that, before it runs anything (it is
/// aborted as it marks itself running), the node's outputs are all the old ones or all the new
/// ones, never a mix; and no backup or journal survives a build that finishes.
#[test]
fn a_multi_output_commit_killed_between_its_renames_is_rolled_back_whole_by_the_next_build() {
    let old = Project::sample();
    old.ok(&["build", "--all"]);
    let with_spread_5 = || graph_support::MANIFEST.replace("spread = 4", "spread = 5");
    let new = Project::sample();
    new.write("sprig.toml", with_spread_5().as_bytes());
    new.ok(&["build", "--all"]);
    let (old_set, new_set) = (old.snapshot(), new.snapshot());
    // The node's outputs: three textures and their sidecars.
    let rocks: Vec<String> = new_set.keys().filter(|path| path.starts_with("sdf/rocks.")).cloned().collect();
    assert_eq!(rocks.len(), 6, "{rocks:?}");
    let set = |snapshot: &std::collections::BTreeMap<String, Vec<u8>>| -> Vec<Option<Vec<u8>>> {
        rocks.iter().map(|path| snapshot.get(path).cloned()).collect()
    };
    assert_ne!(set(&old_set), set(&new_set));
    let mut steps = Vec::new();
    let mut rolled_back = 0;
    loop {
        let step = steps.len() as u64 + 1;
        let project = old.duplicate();
        project.write("sprig.toml", with_spread_5().as_bytes());
        let (code, name) = abort_at(&project, step, &[]);
        if code == 0 {
            break;
        }
        let recovered = project
            .command(&["build", "--all", "-j1"])
            .env("SPRIG_FAULT_ABORT_ON", "/.sprig/running")
            .output()
            .expect("run");
        let stderr = String::from_utf8_lossy(&recovered.stderr);
        if stderr.contains("restored the previous version of 6 outputs") {
            rolled_back += 1;
        }
        let now = set(&project.snapshot());
        assert!(
            now == set(&old_set) || now == set(&new_set),
            "killed at {name}: sdf:rocks has a mixed set after recovery\n{stderr}"
        );
        project.ok(&["build", "--all"]);
        project.assert_build_out_is(&new_set, &format!("killed at {name}"));
        let journals = project.out(".sprig/commits");
        assert!(!journals.exists() || std::fs::read_dir(&journals).expect("list").count() == 0, "killed at {name}");
        steps.push(name);
        assert!(steps.len() < 200, "the build never finished");
    }
    let between = steps.iter().filter(|step| step.contains("renamed ") && step.contains("sdf/rocks.")).count();
    assert_eq!(between, 6, "the kills did not reach every rename of sdf:rocks: {steps:?}");
    assert!(steps.iter().any(|step| step.contains("set aside ")), "{steps:?}");
    // Killed after its journal and before the commit point: the journal, 6 set aside, 6 renames.
    assert_eq!(rolled_back, 13, "{steps:?}");
}
