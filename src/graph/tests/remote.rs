//! The remote cache in the engine, on the in-memory disk with an in-memory store: what one project
//! uploads another downloads instead of running, a node whose discovered dependency has other
//! bytes on the reader's disk runs instead, and the download leaves the reader's state as a build
//! would (the next run is a no-op).

use super::*;
use crate::graph::remote::{MemoryStore, Remote};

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
    let remote = Remote { store: store.clone(), upload, display: "memory".into(), cost_model: false };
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
    // b (whose input changed) does too.
    let other = including("other\n");
    let summary = run_remote(&other, &store, false);
    assert_eq!((summary.built, summary.downloaded), (2, 0));
    assert_eq!(other.output("echo/a.txt"), "alpha\nother\n");
}
