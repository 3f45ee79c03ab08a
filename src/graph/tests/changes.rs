//! The change path against the ordinary one. After every random edit (sources changed, touched
//! with the same bytes, included files changed or newly included, outputs edited or deleted by
//! hand, several at once), a build that takes the change path must build exactly the nodes the
//! ordinary path builds on a copy of the same disk, leave the same records in the state, and leave
//! `build-out/` byte for byte equal to a clean build of the same sources.

use super::*;
use crate::graph::state::State;

/// A small deterministic generator (xorshift): the same edits on every run.
struct Dice(u64);

impl Dice {
    fn roll(&mut self, sides: usize) -> usize {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 % sides as u64) as usize
    }
}

const NODES: usize = 14;
const INCLUDES: usize = 3;

fn random_project(dice: &mut Dice) -> TestProject {
    let mut manifest = String::new();
    for index in 0..NODES {
        manifest.push_str(&format!("[echo.n{index}]\nsources = [\"s{index}.txt\"]\n"));
        let uses: Vec<String> =
            (0..dice.roll(3)).filter(|_| index > 0).map(|_| format!("\"n{}\"", dice.roll(index))).collect::<Vec<_>>();
        let mut uses = uses;
        uses.sort();
        uses.dedup();
        if !uses.is_empty() {
            manifest.push_str(&format!("uses = [{}]\n", uses.join(", ")));
        }
        if dice.roll(3) == 0 {
            manifest.push_str("first-bytes = true\n");
        }
    }
    let project = TestProject::new(&manifest);
    for index in 0..NODES {
        project.write(&format!("s{index}.txt"), &source_text(dice, index));
    }
    for include in 0..INCLUDES {
        project.write(&format!("inc{include}.txt"), &format!("include {include}\n"));
    }
    project
}

fn source_text(dice: &mut Dice, index: usize) -> String {
    let mut text = format!("{}source {index}\n", ["a", "b"][dice.roll(2)]);
    if dice.roll(2) == 0 {
        text.push_str(&format!("#include inc{}.txt\n", dice.roll(INCLUDES)));
    }
    text
}

fn edit(project: &TestProject, dice: &mut Dice) {
    match dice.roll(6) {
        0 => {
            let index = dice.roll(NODES);
            project.write(&format!("s{index}.txt"), &source_text(dice, index));
        }
        1 => {
            // The same bytes again: a new signature, the same hash.
            let path = project.at("assets-src").join(format!("s{}.txt", dice.roll(NODES)));
            let bytes = project.disk.read(&path).expect("source");
            project.disk.write(&path, &bytes);
        }
        2 => {
            let include = dice.roll(INCLUDES);
            project.write(&format!("inc{include}.txt"), &format!("include {include}, take {}\n", dice.roll(1000)));
        }
        3 => project.disk.write(&project.at(&format!("build-out/echo/n{}.txt", dice.roll(NODES))), b"by hand\n"),
        4 => {
            let _ = project.disk.remove_file(&project.at(&format!("build-out/echo/n{}.txt", dice.roll(NODES))));
        }
        _ => {
            for _ in 0..3 {
                edit(project, dice);
            }
        }
    }
}

fn records(project: &TestProject) -> Vec<(String, crate::graph::state::NodeRecord)> {
    let (state, note) = State::load(&project.open().expect("open"));
    assert_eq!(note, None);
    let mut records: Vec<_> = state.records().map(|(id, record)| (id.clone(), record.clone())).collect();
    records.sort_by(|a, b| a.0.cmp(&b.0));
    records
}

fn outputs(project: &TestProject) -> std::collections::BTreeMap<String, Vec<u8>> {
    let mut files = project.disk.files_under(&project.at("build-out"));
    files.retain(|path, _| !path.starts_with(".sprig/"));
    files
}

#[test]
fn the_change_path_builds_what_the_ordinary_path_builds_and_ends_as_a_clean_build() {
    let mut change_path_runs = 0;
    for seed in 1..=6u64 {
        let mut dice = Dice(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        let project = random_project(&mut dice);
        assert_eq!(project.build().built, NODES);
        for step in 0..25 {
            edit(&project, &mut dice);
            let ordinary = TestProject { disk: Arc::new(project.disk.duplicate()) };
            ordinary.disk.remove_file(&ordinary.at("build-out/.sprig/fastpath")).expect("a fast path to remove");
            let expected = ordinary.build();
            let summary = project.build();
            let at = format!("seed {seed}, step {step}");
            assert_eq!(built(&summary), built(&expected), "{at}");
            assert_eq!(summary.up_to_date, expected.up_to_date, "{at}");
            assert_eq!(expected.decided, NODES, "{at}: the copy took the ordinary path");
            if summary.decided < NODES {
                change_path_runs += 1;
            }
            assert_eq!(records(&project), records(&ordinary), "{at}");
            let clean = TestProject { disk: Arc::new(MemoryDisk::new()) };
            for (path, bytes) in project.disk.files_under(&project.at("assets-src")) {
                clean.disk.write(&clean.at("assets-src").join(path), &bytes);
            }
            clean.build();
            assert_eq!(outputs(&project), outputs(&clean), "{at}");
            assert_eq!(outputs(&ordinary), outputs(&clean), "{at}");
            let again = project.build();
            assert!(again.built_nodes.is_empty(), "{at}: {again:?}");
            assert_eq!(again.decided, 0, "{at}: the build after a build is the fast path's no-op");
        }
    }
    assert!(change_path_runs > 100, "only {change_path_runs} builds took the change path");
}

#[test]
fn the_change_path_decides_only_what_a_change_concerns() {
    let project = chain();
    project.build();
    project.write("lone.txt", "other\n");
    let summary = project.build();
    assert_eq!((built(&summary), summary.decided, summary.up_to_date), (vec!["echo:lone"], 1, 3));
    // Touching a source with the same bytes decides its node again, and builds nothing.
    project.write("lone.txt", "other\n");
    let summary = project.build();
    assert_eq!((summary.built, summary.decided, summary.up_to_date), (0, 1, 4));
    // A change at the root of the chain concerns the whole chain; `b` rebuilds the same bytes, so
    // `c` is cut off.
    project.write("a.txt", "alpha\n");
    project.disk.write(&project.at("build-out/echo/b.txt"), b"by hand");
    let summary = project.build();
    assert_eq!((built(&summary), summary.decided), (vec!["echo:b"], 3));
}

#[test]
fn the_manifest_patch_equals_the_manifest_written_whole() {
    let project = chain();
    project.build();
    let before = project.output("manifest.json");
    project.write("a.txt", "gamma\n");
    assert_eq!(project.build().decided, 3);
    let patched = project.output("manifest.json");
    assert_ne!(patched, before);
    let whole = TestProject { disk: Arc::new(project.disk.duplicate()) };
    whole.disk.remove_file(&whole.at("build-out/manifest.json")).expect("remove");
    whole.disk.remove_file(&whole.at("build-out/.sprig/fastpath")).expect("remove");
    whole.build();
    assert_eq!(patched, whole.output("manifest.json"));
}

/// A clean build of the project's sources on a disk of its own.
fn clean_build_of(project: &TestProject) -> TestProject {
    let clean = TestProject { disk: Arc::new(MemoryDisk::new()) };
    for (path, bytes) in project.disk.files_under(&project.at("assets-src")) {
        clean.disk.write(&clean.at("assets-src").join(path), &bytes);
    }
    clean.build();
    clean
}

#[test]
fn the_watcher_entry_point_trusts_its_hint_for_sources_and_looks_at_every_output() {
    let project = chain();
    assert_eq!(built(&project.build_unknown()), ["echo:a", "echo:b", "echo:c", "echo:lone"]);
    // A true hint (a file, or a folder holding it): what a full build of a copy builds, the same
    // records, and `build-out/` as a clean build leaves it.
    for (round, hint) in ["assets-src/a.txt", "assets-src", "assets-src/"].into_iter().enumerate() {
        project.write("a.txt", &format!("round {round}\n"));
        let full = TestProject { disk: Arc::new(project.disk.duplicate()) };
        let expected = full.build();
        let summary = project.build_changed(&[hint]);
        assert_eq!(built(&summary), built(&expected), "hint {hint}");
        assert_eq!(built(&summary), ["echo:a", "echo:b", "echo:c"], "hint {hint}");
        assert_eq!(records(&project), records(&full), "hint {hint}");
        assert_eq!(outputs(&project), outputs(&clean_build_of(&project)), "hint {hint}");
        assert_eq!(project.build().decided, 0, "hint {hint}: then a no-op");
    }
    // A hint that misses a changed source: the call trusts it and does not see the change
    // (`lone` stays as it was, through any number of such calls) ...
    project.write("lone.txt", "missed\n");
    for _ in 0..2 {
        assert!(project.build_changed(&["assets-src/a.txt"]).built_nodes.is_empty());
        assert_eq!(project.output("echo/lone.txt"), "lone\n");
    }
    // ... until a call that looks at every file, which rebuilds it: the end is a clean build.
    assert_eq!(built(&project.build_unknown()), ["echo:lone"]);
    assert_eq!(outputs(&project), outputs(&clean_build_of(&project)));
    // `sprig build` looks at every file too.
    project.write("lone.txt", "missed again\n");
    assert!(project.build_changed(&[]).built_nodes.is_empty());
    assert_eq!(built(&project.build()), ["echo:lone"]);
    assert_eq!(outputs(&project), outputs(&clean_build_of(&project)));
    // Outputs are not watched, so they are always looked at: one edited by hand is rebuilt
    // whatever the hint says.
    project.disk.write(&project.at("build-out/echo/b.txt"), b"edited");
    assert_eq!(built(&project.build_changed(&["assets-src/lone.txt"])), ["echo:b"]);
    assert_eq!(outputs(&project), outputs(&clean_build_of(&project)));
}
