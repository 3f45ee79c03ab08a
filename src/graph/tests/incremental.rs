//! What runs and why: a first build and a no-op, changed sources and settings rebuilding exactly
//! their dependents, early cut-off, format versions, discovered dependencies, and the fast path.

use super::*;

#[test]
fn a_first_build_runs_everything_and_a_second_runs_nothing() {
    let project = chain();
    let first = project.build();
    assert_eq!(built(&first), ["echo:a", "echo:b", "echo:c", "echo:lone"]);
    assert_eq!(project.output("echo/c.txt"), "b:alpha\n");
    let second = project.build();
    assert!(second.built_nodes.is_empty(), "{second:?}");
    assert_eq!(second.up_to_date, 4);
}

#[test]
fn a_changed_source_rebuilds_exactly_its_dependents() {
    let project = chain();
    project.build();
    project.write("a.txt", "beta\n");
    assert_eq!(built(&project.build()), ["echo:a", "echo:b", "echo:c"]);
    assert_eq!(project.output("echo/c.txt"), "b:beta\n");
}

#[test]
fn a_changed_setting_rebuilds_exactly_that_chain() {
    let project = chain();
    project.build();
    project.write("sprig.toml", &CHAIN.replace("prefix = \"b:\"", "prefix = \"B:\""));
    assert_eq!(built(&project.build()), ["echo:b", "echo:c"]);
    assert_eq!(project.output("echo/c.txt"), "B:alpha\n");
}

#[test]
fn identical_rebuilt_bytes_stop_the_rebuild_there() {
    let manifest = r#"
[echo.first]
sources = ["a.txt"]
first-bytes = true
[echo.after]
uses = ["first"]
"#;
    let project = TestProject::new(manifest);
    project.write("a.txt", "abc");
    project.build();
    // Same first byte: `first` reruns and writes the same byte, so `after` is cut off.
    project.write("a.txt", "axyz");
    assert_eq!(built(&project.build()), ["echo:first"]);
    project.write("a.txt", "zzz");
    assert_eq!(built(&project.build()), ["echo:after", "echo:first"]);
}

#[test]
fn a_bumped_format_version_rebuilds_that_stage_only() {
    let manifest = r#"
[echo.light]
sources = ["a.txt"]
[heavy-echo.weighty]
sources = ["a.txt"]
"#;
    let project = TestProject::new(manifest);
    project.write("a.txt", "a\n");
    project.run(kinds_v1(), Mode::Build, 2).expect("v1");
    let summary = project.run(kinds_v2(), Mode::Build, 2).expect("v2");
    assert_eq!(built(&summary), ["echo:light"]);
    assert!(project.run(kinds_v2(), Mode::Build, 2).expect("again").built_nodes.is_empty());
}

#[test]
fn discovered_dependencies_are_recorded_and_checked() {
    let project = TestProject::new("[echo.doc]\nsources = [\"doc.txt\"]\n");
    project.write("doc.txt", "head\n#include parts/body.txt\n");
    project.write("parts/body.txt", "body v1\n");
    project.build();
    assert_eq!(project.output("echo/doc.txt"), "head\nbody v1\n");
    assert!(project.build().built_nodes.is_empty());
    project.write("parts/body.txt", "body v2\n");
    assert_eq!(built(&project.build()), ["echo:doc"]);
    assert_eq!(project.output("echo/doc.txt"), "head\nbody v2\n");
}

#[test]
fn a_changed_discovered_dependency_is_not_taken_for_a_no_op_by_the_fast_path() {
    let project = TestProject::new("[echo.doc]\nsources = [\"doc.txt\"]\n");
    project.write("doc.txt", "head\n#include parts/body.txt\n");
    project.write("parts/body.txt", "body v1\n");
    assert_eq!(built(&project.build()), ["echo:doc"]);
    assert!(project.has_fast_path(), "the first build left no fast path: this test would prove nothing");
    project.write("parts/body.txt", "body v2, longer\n");
    assert_eq!(built(&project.build()), ["echo:doc"]);
    assert_eq!(project.output("echo/doc.txt"), "head\nbody v2, longer\n");
    // A dependency discovered by a rebuild (not there at the first build) is checked as well.
    project.write("doc.txt", "head\n#include parts/body.txt\n#include parts/tail.txt\n");
    project.write("parts/tail.txt", "tail v1\n");
    assert_eq!(built(&project.build()), ["echo:doc"]);
    assert!(project.has_fast_path());
    project.write("parts/tail.txt", "tail v2, longer\n");
    assert_eq!(built(&project.build()), ["echo:doc"]);
    assert_eq!(project.output("echo/doc.txt"), "head\nbody v2, longer\ntail v2, longer\n");
}

#[test]
fn the_fast_path_sees_every_kind_of_change() {
    let project = chain();
    project.build();
    assert!(project.has_fast_path());
    assert!(project.build().built_nodes.is_empty());
    // A source, an output edited by hand, an output deleted, a setting.
    project.write("lone.txt", "other lone\n");
    assert_eq!(built(&project.build()), ["echo:lone"]);
    project.build();
    project.disk.write(&project.at("build-out/echo/b.txt"), b"edited by hand\n");
    assert_eq!(built(&project.build()), ["echo:b"]);
    assert_eq!(project.output("echo/b.txt"), "b:alpha\n");
    project.disk.remove_file(&project.at("build-out/echo/c.txt")).expect("delete");
    assert_eq!(built(&project.build()), ["echo:c"]);
    project.write("sprig.toml", &CHAIN.replace("prefix = \"b:\"", "prefix = \"B:\""));
    assert_eq!(built(&project.build()), ["echo:b", "echo:c"]);
}

#[test]
fn a_discovered_dependency_cannot_leave_the_sources() {
    let project = TestProject::new("[echo.doc]\nsources = [\"doc.txt\"]\n");
    project.write("doc.txt", "#include ../../etc/passwd\n");
    let summary = project.build();
    assert_eq!(summary.failed, 1);
}

#[test]
fn a_rebuild_whose_last_node_outlasts_the_periodic_save_still_updates_the_manifest() {
    // The node finishes more than a second after the build started, so its record is saved by the
    // periodic save, before the end of the build: the manifest must still follow it.
    let project = TestProject::new("[echo.slow]\nsources = [\"a.txt\"]\nsleep-ms = 1100\n");
    project.write("a.txt", "one\n");
    project.build();
    project.write("a.txt", "two\n");
    for ordinary in [false, true] {
        if ordinary {
            project.write("a.txt", "three\n");
            project.disk.remove_file(&project.at("build-out/.sprig/fastpath")).expect("fast path");
        }
        assert_eq!(built(&project.build()), ["echo:slow"]);
        let manifest = project.output("manifest.json");
        let hash = crate::graph::files::hash_text(&crate::graph::files::hash_bytes(
            project.output("echo/slow.txt").as_bytes(),
        ));
        assert!(manifest.contains(&hash), "ordinary path {ordinary}: {manifest}");
    }
}
