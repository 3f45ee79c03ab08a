//! Failures and the concurrency limits: a failure skips its dependents, `-j`, the heavy pool, a
//! jobserver with a known number of tokens; and dry runs and checks, which run nothing.

use super::*;

#[test]
fn a_failure_skips_its_dependents_and_builds_the_rest() {
    let manifest = r#"
[echo.bad]
sources = ["a.txt"]
fail = true
[echo.after-bad]
uses = ["bad"]
[echo.after-after]
uses = ["after-bad"]
[echo.panics]
sources = ["a.txt"]
panic = true
[echo.good]
sources = ["a.txt"]
"#;
    let project = TestProject::new(manifest);
    project.write("a.txt", "a\n");
    let summary = project.build();
    assert_eq!((summary.built, summary.failed, summary.skipped), (1, 2, 2), "{summary:?}");
    assert_eq!(built(&summary), ["echo:good"]);
    // Failed nodes are tried again next time; the good one is not.
    let again = project.build();
    assert_eq!((again.built, again.failed, again.up_to_date), (0, 2, 1), "{again:?}");
}

fn wide(count: usize, table: &str, probe: &str) -> TestProject {
    let mut manifest = String::new();
    for index in 0..count {
        manifest.push_str(&format!(
            "[{table}.n{index}]\nsources = [\"a.txt\"]\nprefix = \"{index}\"\nsleep-ms = 30\nprobe = \"{probe}\"\n"
        ));
    }
    let project = TestProject::new(&manifest);
    project.write("a.txt", "a\n");
    project
}

#[test]
fn jobs_never_exceed_minus_j() {
    let project = wide(8, "echo", "minus-j-one");
    project.run(kinds_v1(), Mode::Build, 1).expect("build");
    assert_eq!(probe_peak("minus-j-one"), 1);
}

#[test]
fn heavy_stages_stay_within_their_pool() {
    let project = wide(6, "heavy-echo", "heavy-pool");
    project.run_with(kinds_v1(), Mode::Build, 2, 1, None).expect("build");
    assert_eq!(probe_peak("heavy-pool"), 1);
}

#[test]
fn a_jobserver_without_spare_tokens_allows_one_job() {
    let project = wide(6, "echo", "no-tokens");
    let client = jobserver::Client::new(0).expect("jobserver");
    project.run_with(kinds_v1(), Mode::Build, 2, 2, Some(client.clone())).expect("build");
    assert_eq!(probe_peak("no-tokens"), 1);
    // Every token taken was given back.
    assert_eq!(client.available().expect("available"), 0);
}

#[test]
fn a_jobserver_with_a_spare_token_gives_it_back() {
    let project = wide(6, "echo", "one-token");
    let client = jobserver::Client::new(1).expect("jobserver");
    project.run_with(kinds_v1(), Mode::Build, 4, 4, Some(client.clone())).expect("build");
    assert!(probe_peak("one-token") <= 2);
    assert_eq!(client.available().expect("available"), 1);
}

#[test]
fn dry_runs_and_checks_write_nothing_and_say_what_is_pending() {
    let project = chain();
    let dry = project.run(kinds_v1(), Mode::DryRun, 2).expect("dry run");
    assert_eq!(dry.pending, 2, "{dry:?}");
    assert_eq!(dry.maybe, 2, "{dry:?}");
    assert!(!project.exists("build-out"));
    project.build();
    project.write("a.txt", "gamma\n");
    let check = project.run(kinds_v1(), Mode::Check, 2).expect("check");
    assert_eq!((check.pending, check.maybe, check.up_to_date), (1, 2, 1), "{check:?}");
    assert_eq!(project.output("echo/c.txt"), "b:alpha\n");
}
