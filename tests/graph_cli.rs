//! `sprig build`, `clean`, `graph` and `build-node` on a small real project, through the binary:
//! what runs when something changes (and only that), scenes and pruning, bad manifests and paths,
//! `--check`, `--dry-run`, `--explain`, determinism across `-j`, the build manifest, and the
//! exports (the `build.ninja` one built by ninja when it is installed).

mod graph_support;

use std::time::{Duration, SystemTime};

use graph_support::{Project, differences, disc_tga};
use sprig_runtime::format::build_manifest::BuildManifest;
use sprig_runtime::format::scene::Scene;
use sprig_runtime::format::sdf::SdfSidecar;

const EVERYTHING: [&str; 7] =
    ["copy:notes", "copy:notes-raw", "scene:cave", "scene:valley", "sdf:hills", "sdf:rocks", "sdf:spare"];

#[test]
fn a_second_build_runs_nothing() {
    let project = Project::sample();
    assert_eq!(project.built(&["build", "--all"]), EVERYTHING);
    let again = project.ok(&["build", "--all"]);
    assert_eq!(again.stdout().trim(), "0 built, 7 up to date");
    assert!(project.built(&["build", "--all"]).is_empty());
}

#[test]
fn the_summary_line_counts_built_and_up_to_date_nodes_and_unused_assets() {
    let project = Project::sample();
    let first = project.ok(&["build"]);
    assert!(
        first.stdout().contains("4 built, 0 up to date; 3 unused (no selected scene needs them; --all builds them)"),
        "{}",
        first.all()
    );
    assert!(
        first.stderr().contains("unused, not built: spare, notes-raw, notes") || first.stderr().contains("unused"),
        "{}",
        first.all()
    );
    assert!(!project.out("sdf/spare.tga").exists());
    assert!(!project.out("files/notes").exists());
    assert_eq!(project.built(&["build", "--all"]), ["copy:notes", "copy:notes-raw", "sdf:spare"]);
}

#[test]
fn touching_a_source_without_changing_its_bytes_runs_nothing() {
    let project = Project::sample();
    project.ok(&["build", "--all"]);
    let later = SystemTime::now() + Duration::from_secs(3600);
    std::fs::File::options()
        .write(true)
        .open(project.source("masks/hills.tga"))
        .expect("open")
        .set_modified(later)
        .expect("touch");
    assert!(project.built(&["build", "--all"]).is_empty());
    // The new signature is remembered (or re-hashed), never a rebuild.
    assert!(project.built(&["build", "--all"]).is_empty());
}

#[test]
fn a_change_with_an_older_mtime_is_still_a_change() {
    let project = Project::sample();
    project.ok(&["build", "--all"]);
    let path = project.source("masks/rocks.tga");
    let before = std::fs::metadata(&path).expect("metadata").modified().expect("mtime");
    let mut bytes = std::fs::read(&path).expect("read");
    bytes[18 + 40 * 20 + 20] ^= 0xff;
    std::fs::write(&path, &bytes).expect("write");
    // Same size, mtime an hour before the build: make and ninja would call the output newer.
    std::fs::File::options()
        .write(true)
        .open(&path)
        .expect("open")
        .set_modified(before - Duration::from_secs(3600))
        .expect("mtime");
    assert_eq!(project.built(&["build", "--all"]), ["scene:cave", "sdf:rocks"]);
}

#[test]
fn changing_one_source_rebuilds_exactly_its_dependents() {
    let project = Project::sample();
    project.ok(&["build", "--all"]);
    project.write("masks/hills.tga", &disc_tga(48, 32, (25.0, 14.0), 10.0));
    assert_eq!(project.built(&["build", "--all"]), ["scene:valley", "sdf:hills"]);
    project.write("notes.txt", b"other notes\n");
    assert_eq!(project.built(&["build", "--all"]), ["copy:notes", "copy:notes-raw"]);
}

#[test]
fn changing_one_setting_rebuilds_exactly_that_chain_and_explain_says_so() {
    let project = Project::sample();
    project.ok(&["build", "--all"]);
    let manifest = graph_support::MANIFEST.replace("spread = 4", "spread = 6");
    project.write("sprig.toml", manifest.as_bytes());
    let explained = project.ok(&["build", "--all", "--explain"]);
    assert!(explained.stdout().contains("sdf:rocks: setting spread 4.0 -> 6.0"), "{}", explained.all());
    assert!(
        explained.stdout().contains("scene:cave: input build-out/sdf/rocks.dds.json changed"),
        "{}",
        explained.all()
    );
    assert!(explained.stdout().contains("2 built, 5 up to date"), "{}", explained.all());
    // A manifest edit that changes no setting rebuilds nothing.
    project.write("sprig.toml", format!("{manifest}\n# a comment\n").as_bytes());
    assert!(project.built(&["build", "--all"]).is_empty());
}

/// Output folders are created only when writing into them finds them missing: folders removed
/// between builds (one with six outputs of a node, one of a copy) come back, with nothing else
/// left in them, and the build equals a clean one.
#[test]
fn output_folders_deleted_between_builds_are_created_again() {
    let project = Project::sample();
    project.ok(&["build", "--all"]);
    let clean = project.snapshot();
    std::fs::remove_dir_all(project.out("sdf")).expect("remove");
    std::fs::remove_dir_all(project.out("files")).expect("remove");
    let rebuilt = project.built(&["build", "--all"]);
    assert!(rebuilt.contains(&"sdf:rocks".to_owned()) && rebuilt.contains(&"copy:notes".to_owned()), "{rebuilt:?}");
    project.assert_build_out_is(&clean, "after the folders were removed");
    let names = |folder: &str| -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(project.out(folder))
            .expect("list")
            .map(|entry| entry.expect("entry").file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    };
    let expected: Vec<String> = clean.keys().filter_map(|path| path.strip_prefix("sdf/")).map(str::to_owned).collect();
    assert_eq!(names("sdf"), expected, "no temporary file is left beside the outputs");
    assert!(project.built(&["build", "--all"]).is_empty());
}

#[test]
fn hand_edited_and_deleted_outputs_are_detected_and_rebuilt() {
    let project = Project::sample();
    project.ok(&["build", "--all"]);
    let clean = project.snapshot();
    std::fs::write(project.out("sdf/hills.tga"), b"edited").expect("edit");
    std::fs::remove_file(project.out("files/notes")).expect("delete");
    let check = project.sprig(&["build", "--all", "--check"]);
    assert_eq!(check.code(), 1, "{}", check.all());
    assert!(
        check.stdout().contains("stale: sdf:hills: output build-out/sdf/hills.tga changed since it was built"),
        "{}",
        check.all()
    );
    assert!(check.stdout().contains("stale: copy:notes: output build-out/files/notes missing"), "{}", check.all());
    assert_eq!(project.built(&["build", "--all"]), ["copy:notes", "sdf:hills"]);
    project.assert_build_out_is(&clean, "against a clean build");
}

#[test]
fn manifests_added_or_removed_after_a_remembered_walk_are_found() {
    let project = Project::sample();
    project.ok(&["build", "--all"]);
    let manifest = || std::fs::read_to_string(project.out("manifest.json")).expect("build manifest");
    let settle_and_remember = || {
        // Past the racy margin a build remembers its walk of assets-src/; the next runs stat the
        // folders instead of listing them.
        std::thread::sleep(Duration::from_millis(150));
        assert!(project.built(&["build", "--all"]).is_empty());
        assert!(project.out(".sprig/manifest-walk").exists());
    };
    settle_and_remember();
    project.write("extra/x.txt", b"x\n");
    project.write("extra/sprig.toml", b"[copy.extra]\nsource = \"x.txt\"\n");
    assert_eq!(project.built(&["build", "--all"]), ["copy:extra"]);
    settle_and_remember();
    project.write("extra/deeper/y.txt", b"y\n");
    project.write("extra/deeper/sprig.toml", b"[copy.deeper]\nsource = \"y.txt\"\n");
    assert_eq!(project.built(&["build", "--all"]), ["copy:deeper"]);
    settle_and_remember();
    std::fs::remove_file(project.source("extra/sprig.toml")).expect("remove");
    assert!(project.built(&["build", "--all"]).is_empty());
    assert!(!manifest().contains("copy:extra") && manifest().contains("copy:deeper"), "{}", manifest());
}

#[test]
fn check_after_a_change_lists_what_is_stale_and_writes_nothing() {
    let project = Project::sample();
    project.ok(&["build", "--all"]);
    assert_eq!(project.sprig(&["build", "--all", "--check"]).code(), 0);
    project.write("masks/rocks.tga", &disc_tga(40, 40, (20.0, 20.0), 12.0));
    let before = graph_support::snapshot(project.root());
    let state_before = std::fs::read(project.out(".sprig/state")).expect("state");
    let check = project.sprig(&["build", "--all", "--check"]);
    assert_eq!(check.code(), 1, "{}", check.all());
    assert!(check.stdout().contains("stale: sdf:rocks: input assets-src/masks/rocks.tga changed"), "{}", check.all());
    assert!(check.stdout().contains("stale: scene:cave: behind: sdf:rocks would run first"), "{}", check.all());
    assert!(check.stdout().contains("1 stale, 1 behind a stale node, 5 up to date"), "{}", check.all());
    assert_eq!(differences(&before, &graph_support::snapshot(project.root())), Vec::<String>::new());
    assert_eq!(std::fs::read(project.out(".sprig/state")).expect("state"), state_before);
    let json = project.sprig(&["build", "--all", "--check", "--message-format", "json"]);
    let stale: Vec<String> =
        json.events("stale").iter().map(|event| event["node"].as_str().expect("node").to_owned()).collect();
    assert_eq!(stale, ["sdf:rocks", "scene:cave"]);
}

#[test]
fn a_dry_run_explains_pending_work_and_exits_1_until_it_is_done() {
    let project = Project::sample();
    let dry = project.sprig(&["build", "-n"]);
    assert_eq!(dry.code(), 1, "{}", dry.all());
    assert!(dry.stdout().contains("sdf:hills: never built"), "{}", dry.all());
    assert!(dry.stdout().contains("scene:valley: may run: sdf:hills would run first"), "{}", dry.all());
    assert!(!project.root().join("build-out").exists(), "a dry run wrote build-out/");
    project.ok(&["build"]);
    let after = project.sprig(&["build", "--dry-run"]);
    assert_eq!(after.code(), 0, "{}", after.all());
    assert!(after.stdout().contains("0 to build, 4 up to date"), "{}", after.all());
}

#[test]
fn minus_j1_and_minus_j2_give_identical_bytes() {
    let one = Project::sample();
    let two = Project::sample();
    one.ok(&["build", "--all", "-j1"]);
    two.ok(&["build", "--all", "-j2"]);
    let (a, b) = (one.snapshot(), two.snapshot());
    assert_eq!(a.len(), 23, "{:?}", a.keys().collect::<Vec<_>>());
    assert_eq!(differences(&a, &b), Vec::<String>::new());
}

#[test]
fn a_scene_build_touches_nothing_outside_its_closure() {
    let project = Project::sample();
    let valley = project.built(&["build", "--scene", "valley"]);
    assert_eq!(valley, ["scene:valley", "sdf:hills"]);
    let files: Vec<String> = project.snapshot().into_keys().collect();
    assert_eq!(
        files,
        [
            "manifest.json",
            "scenes/valley.scene.json",
            "sdf/hills.dds",
            "sdf/hills.dds.json",
            "sdf/hills.r32f.dds",
            "sdf/hills.r32f.dds.json",
            "sdf/hills.tga",
            "sdf/hills.tga.json"
        ]
    );
    project.ok(&["build"]);
    let cave_before = std::fs::read(project.out("sdf/rocks.dds")).expect("rocks");
    let cave_mtime = std::fs::metadata(project.out("sdf/rocks.dds")).expect("metadata").modified().expect("mtime");
    project.write("masks/rocks.tga", &disc_tga(40, 40, (10.0, 10.0), 5.0));
    assert!(project.built(&["build", "--scene", "valley"]).is_empty());
    assert_eq!(std::fs::read(project.out("sdf/rocks.dds")).expect("rocks"), cave_before);
    assert_eq!(
        std::fs::metadata(project.out("sdf/rocks.dds")).expect("metadata").modified().expect("mtime"),
        cave_mtime
    );
    assert_eq!(project.built(&["build", "--scene", "cave"]), ["scene:cave", "sdf:rocks"]);
    let unknown = project.sprig(&["build", "--scene", "nowhere"]);
    assert_eq!(unknown.code(), 2);
    assert!(
        unknown.stderr().contains("no scene is named 'nowhere' (the scenes are: cave, valley)"),
        "{}",
        unknown.all()
    );
}

#[test]
fn scene_files_name_built_files_relative_to_themselves() {
    let project = Project::sample();
    project.ok(&["build"]);
    let scene_path = project.out("scenes/valley.scene.json");
    let scene: Scene = serde_json::from_slice(&std::fs::read(&scene_path).expect("scene")).expect("a runtime scene");
    let terrain = scene.terrain.expect("terrain");
    assert_eq!(terrain.field, "../sdf/hills.dds.json");
    assert_eq!(terrain.float_field.as_deref(), Some("../sdf/hills.r32f.dds.json"));
    assert_eq!(terrain.texel_size, 2.0);
    let sidecar_path = scene_path.parent().expect("folder").join(&terrain.field);
    let sidecar: SdfSidecar =
        serde_json::from_slice(&std::fs::read(&sidecar_path).expect("sidecar")).expect("a sidecar");
    assert!(sidecar_path.parent().expect("folder").join(&sidecar.file).is_file());
    assert_eq!((sidecar.width, sidecar.height), (48, 32));
    let cave: Scene =
        serde_json::from_slice(&std::fs::read(project.out("scenes/cave.scene.json")).expect("scene")).expect("scene");
    assert_eq!(cave.gravity, [0.0, 4.0]);
}

#[test]
fn the_build_manifest_lists_every_output_sorted_with_its_hash_and_node() {
    let project = Project::sample();
    project.ok(&["build", "--all"]);
    let manifest: BuildManifest =
        serde_json::from_slice(&std::fs::read(project.out("manifest.json")).expect("manifest")).expect("parse");
    let mut on_disk: Vec<String> = project.snapshot().into_keys().filter(|path| path != "manifest.json").collect();
    on_disk.sort();
    let listed: Vec<String> = manifest.outputs.iter().map(|output| output.path.clone()).collect();
    assert_eq!(listed, on_disk);
    for output in &manifest.outputs {
        let bytes = std::fs::read(project.out(&output.path)).expect("output");
        assert_eq!(output.hash.0, format!("blake3:{}", blake3::hash(&bytes).to_hex()), "{}", output.path);
    }
    let scene = manifest.outputs.iter().find(|output| output.path == "scenes/cave.scene.json").expect("scene");
    assert_eq!(scene.node, "scene:cave");
}

#[test]
fn manifest_errors_name_the_file_line_and_column_and_exit_2_before_any_work() {
    let project = Project::sample();
    let cases: [(&str, &str); 6] = [
        (
            "[sdf.hills]\nsource = \"masks/hills.tga\"\nsprad = 3\n",
            "assets-src/sprig.toml:3:1: sdf 'hills': unknown field `sprad`",
        ),
        (
            "[sdf.hills]\nsource = \"masks/hills.tga\"\nspread = \"wide\"\n",
            "assets-src/sprig.toml:3:10: sdf 'hills': invalid type: string \"wide\"",
        ),
        (
            "[sdf.hills]\nsource = \"masks/hills.tga\"\nspread = -1.0\n",
            "assets-src/sprig.toml:1:6: sdf 'hills': setting spread = -1 is not allowed",
        ),
        (
            "[sdf.hills]\nsource = \"masks/nothere.tga\"\n",
            "assets-src/sprig.toml:2:10: sdf:hills needs assets-src/masks/nothere.tga, which does not exist",
        ),
        (
            "[copy.a]\nfrom = \"b\"\n[copy.b]\nfrom = \"a\"\n",
            "dependency cycle: copy:b (assets-src/sprig.toml:3:7) -> copy:a (assets-src/sprig.toml:1:7) -> copy:b",
        ),
        (
            "[scene.s]\nterrain = { field = \"hills\", texel-size = 1.0 }\n",
            "assets-src/sprig.toml:2:21: scene 's': no asset is named 'hills'",
        ),
    ];
    for (manifest, expected) in cases {
        project.write("sprig.toml", manifest.as_bytes());
        let run = project.sprig(&["build", "--all"]);
        assert_eq!(run.code(), 2, "{manifest}\n{}", run.all());
        assert!(run.stderr().contains(expected), "expected {expected:?} in:\n{}", run.all());
        assert!(!project.root().join("build-out/sdf").exists(), "work started for {manifest}");
    }
    project.write("sprig.toml", b"[sdf.hills]\nsource = \"masks/hills.tga\"\n[sdf.hills]\n");
    let run = project.sprig(&["build", "--all"]);
    assert_eq!(run.code(), 2);
    assert!(run.stderr().contains("assets-src/sprig.toml:3:6: duplicate key"), "{}", run.all());
}

#[test]
fn no_path_in_a_manifest_leads_outside_the_project_trees() {
    let project = Project::sample();
    let outside = tempfile::tempdir().expect("outside");
    std::fs::write(outside.path().join("secret.tga"), disc_tga(8, 8, (4.0, 4.0), 2.0)).expect("secret");
    std::os::unix::fs::symlink(outside.path().join("secret.tga"), project.source("masks/link-out.tga")).expect("link");
    std::os::unix::fs::symlink(project.source("masks/hills.tga"), project.source("masks/link-in.tga")).expect("link");
    let escapes = [
        ("\"../../secret.tga\"", "the path leaves assets-src/ through .."),
        ("\"/etc/hostname\"", "absolute paths are not allowed"),
        ("\"masks/link-out.tga\"", "is a symbolic link to"),
    ];
    for (path, expected) in escapes {
        project.write("sprig.toml", format!("[sdf.x]\nsource = {path}\n").as_bytes());
        let run = project.sprig(&["build", "--all"]);
        assert_eq!(run.code(), 2, "{path}\n{}", run.all());
        assert!(run.stderr().contains(expected), "{path}: expected {expected:?} in\n{}", run.all());
    }
    // A link that stays inside the tree is an ordinary source.
    project.write("sprig.toml", b"[sdf.x]\nsource = \"masks/link-in.tga\"\n");
    project.ok(&["build", "--all"]);
    // An output folder that leads outside build-out/ is refused before anything is written.
    std::fs::remove_dir_all(project.out("sdf")).expect("remove");
    std::os::unix::fs::symlink(outside.path(), project.out("sdf")).expect("link");
    let run = project.sprig(&["build", "--all"]);
    assert_eq!(run.code(), 2, "{}", run.all());
    assert!(run.stderr().contains("outside build-out/"), "{}", run.all());
    assert_eq!(std::fs::read_dir(outside.path()).expect("list").count(), 1, "sprig wrote outside build-out/");
}

#[test]
fn a_manifest_linked_from_outside_assets_src_is_refused() {
    let project = Project::sample();
    let outside = tempfile::tempdir().expect("outside");
    std::fs::write(outside.path().join("sprig.toml"), b"[copy.stolen]\nsource = \"notes.txt\"\n").expect("write");
    std::fs::create_dir_all(project.source("levels")).expect("folder");
    std::os::unix::fs::symlink(outside.path().join("sprig.toml"), project.source("levels/sprig.toml")).expect("link");
    let run = project.sprig(&["build", "--all"]);
    assert_eq!(run.code(), 2, "{}", run.all());
    assert!(run.stderr().contains("assets-src/levels/sprig.toml resolves to"), "{}", run.all());
    assert!(run.stderr().contains("outside assets-src/"), "{}", run.all());
    assert!(!project.root().join("build-out/files").exists());
}

#[test]
fn a_project_moved_to_another_folder_and_environment_rebuilds_nothing() {
    // Keys hold no absolute path, timestamp or environment: a copy elsewhere (new paths, new
    // mtimes and inodes, so every file is hashed again) finds every node up to date.
    let project = Project::sample();
    project.ok(&["build", "--all"]);
    let moved = project.duplicate();
    let before = moved.snapshot();
    let run = moved
        .command(&["build", "--all", "--message-format", "json"])
        .env("HOME", moved.root())
        .env("TZ", "Pacific/Chatham")
        .env("LANG", "fr_FR.UTF-8")
        .env("SPRIG_UNRELATED", "1")
        .output()
        .expect("run");
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(!stdout.contains("\"event\":\"started\""), "{stdout}");
    assert!(stdout.contains("\"up_to_date\":7"), "{stdout}");
    moved.assert_build_out_is(&before, "the moved copy");
    // And the moved copy still notices a real change.
    moved.write("notes.txt", b"moved notes\n");
    assert_eq!(moved.built(&["build", "--all"]), ["copy:notes", "copy:notes-raw"]);
}

#[test]
fn a_failing_asset_is_reported_with_its_stage_and_the_others_still_build() {
    let project = Project::sample();
    std::fs::write(project.source("masks/rocks.tga"), b"not a tga at all").expect("corrupt");
    let run = project.sprig(&["build", "--all"]);
    assert_eq!(run.code(), 1, "{}", run.all());
    assert!(run.stderr().contains("sprig: error: sdf:rocks (assets-src/sprig.toml:8:6, stage sdf):"), "{}", run.all());
    assert!(run.stdout().contains("5 built, 0 up to date, 1 failed, 1 skipped"), "{}", run.all());
    assert!(project.out("scenes/valley.scene.json").exists());
    assert!(!project.out("scenes/cave.scene.json").exists());
    let json = project.sprig(&["build", "--all", "--message-format", "json"]);
    let failed = json.events("failed");
    assert_eq!(failed.len(), 1);
    assert_eq!((failed[0]["node"].as_str(), failed[0]["stage"].as_str()), (Some("sdf:rocks"), Some("sdf")));
    assert_eq!(json.events("skipped")[0]["node"], "scene:cave");
}

#[test]
fn json_messages_report_every_event_with_reasons_and_hashes() {
    let project = Project::sample();
    let run = project.ok(&["build", "--message-format", "json"]);
    let planned = run.events("planned");
    assert_eq!(planned.len(), 4);
    assert!(planned.iter().all(|event| event["reason"] == "never built"));
    let finished = run.events("finished");
    let hills = finished.iter().find(|event| event["node"] == "sdf:hills").expect("hills");
    assert_eq!(hills["outputs"].as_array().expect("outputs").len(), 6);
    let tga = std::fs::read(project.out("sdf/hills.tga")).expect("tga");
    assert_eq!(hills["outputs"][0]["hash"], format!("blake3:{}", blake3::hash(&tga).to_hex()));
    assert!(hills["duration_ms"].as_f64().expect("duration") >= 0.0);
    let summary = &run.events("summary")[0];
    assert_eq!(summary["summary"]["built"], 4);
    assert_eq!(summary["summary"]["unused"], 3);
    // Not a terminal: nothing on stderr but the list of unused assets.
    assert!(run.stderr().lines().all(|line| line.contains("unused")), "{}", run.all());
}

#[test]
fn clean_dead_removes_only_what_no_asset_builds_any_more() {
    let project = Project::sample();
    project.ok(&["build", "--all"]);
    std::fs::write(project.out("sdf/.hills.tga.abc123.tmp~"), b"left by a killed build").expect("temp");
    let without_rocks = graph_support::MANIFEST
        .replace("[sdf.rocks]\nsource = \"masks/rocks.tga\"\nspread = 4\n", "")
        .replace("[scene.cave]\ngravity = [0.0, 4.0]\nterrain = { field = \"rocks\" }\n", "");
    project.write("sprig.toml", without_rocks.as_bytes());
    let dry = project.ok(&["clean", "--dead", "-n"]);
    assert!(dry.stdout().contains("would remove build-out/sdf/rocks.dds"), "{}", dry.all());
    assert!(project.out("sdf/rocks.dds").exists());
    let run = project.ok(&["clean", "--dead"]);
    assert!(run.stdout().contains("removed 8 files"), "{}", run.all());
    let left: Vec<String> = project.snapshot().into_keys().collect();
    assert!(
        left.iter().all(|path| !path.contains("rocks") && !path.contains("cave") && !path.contains("tmp~")),
        "{left:?}"
    );
    assert!(left.contains(&"sdf/hills.dds".to_owned()));
    assert!(project.built(&["build", "--all"]).is_empty());
    project.ok(&["clean"]);
    assert!(project.snapshot().is_empty());
    assert_eq!(project.built(&["build", "--all"]).len(), 5);
}

#[test]
fn clean_removes_only_what_sprig_recorded_and_says_what_it_kept() {
    let project = Project::sample();
    project.ok(&["build", "--all"]);
    let built: Vec<String> = project.snapshot().into_keys().collect();
    std::fs::write(project.out("notes-of-mine.txt"), b"mine").expect("user file");
    std::fs::write(project.out("sdf/hand-made.tga"), b"mine too").expect("user file");
    // A dead asset's output: recorded, so --dead removes it; the user's files stay in both cleans.
    let without_spare = graph_support::MANIFEST.replace("[sdf.spare]\nsource = \"masks/spare.tga\"\n", "");
    project.write("sprig.toml", without_spare.as_bytes());
    let dead = project.ok(&["clean", "--dead"]);
    assert!(dead.stdout().contains("removed build-out/sdf/spare.dds"), "{}", dead.all());
    assert!(dead.stdout().contains("kept build-out/notes-of-mine.txt (sprig did not write it)"), "{}", dead.all());
    assert!(dead.stdout().contains("kept build-out/sdf/hand-made.tga"), "{}", dead.all());
    assert!(!dead.stdout().contains("kept build-out/sdf/hills.dds"), "live outputs are not news: {}", dead.all());
    let all = project.ok(&["clean"]);
    assert!(all.stdout().contains("kept 2 files sprig did not write"), "{}", all.all());
    let left: Vec<String> = project.snapshot().into_keys().collect();
    assert_eq!(left, ["notes-of-mine.txt", "sdf/hand-made.tga"], "built before: {built:?}");
}

#[test]
fn clean_refuses_a_build_out_that_is_a_symbolic_link_and_deletes_nothing_through_it() {
    let project = Project::sample();
    let elsewhere = project.root().join("elsewhere");
    std::fs::create_dir_all(elsewhere.join("sdf")).expect("elsewhere");
    std::fs::write(elsewhere.join("sdf/hills.dds"), b"not sprig's").expect("file");
    std::os::unix::fs::symlink(&elsewhere, project.root().join("build-out")).expect("link");
    for args in [&["clean"][..], &["clean", "--dead"]] {
        let run = project.sprig(args);
        assert_eq!(run.code(), 2, "{}", run.all());
        assert!(
            run.stderr().contains("is a symbolic link; sprig clean removes nothing through a link"),
            "{}",
            run.all()
        );
    }
    assert_eq!(std::fs::read(elsewhere.join("sdf/hills.dds")).expect("kept"), b"not sprig's");
}

#[test]
fn graph_exports_dot_and_json_with_every_node_and_edge() {
    let project = Project::sample();
    let dot = project.ok(&["graph", "--format", "dot"]).stdout();
    assert!(dot.starts_with("digraph sprig {"), "{dot}");
    assert!(dot.contains("\"sdf:hills\" -> \"scene:valley\";"), "{dot}");
    assert!(dot.contains("\"assets-src/masks/hills.tga\" -> \"sdf:hills\";"), "{dot}");
    assert!(dot.contains("\"copy:notes-raw\" -> \"copy:notes\";"), "{dot}");
    let json: serde_json::Value =
        serde_json::from_str(&project.ok(&["graph", "--format", "json"]).stdout()).expect("json");
    let nodes = json["nodes"].as_array().expect("nodes");
    assert_eq!(nodes.len(), 7);
    let cave = nodes.iter().find(|node| node["id"] == "scene:cave").expect("cave");
    assert_eq!(cave["selected"], true);
    assert_eq!(cave["params"]["gravity"], serde_json::json!([0.0, 4.0]));
    assert!(cave["inputs"].as_array().expect("inputs").iter().any(|input| input["node"] == "sdf:rocks"));
    let spare = nodes.iter().find(|node| node["id"] == "sdf:spare").expect("spare");
    assert_eq!(spare["selected"], false);
}

#[test]
fn a_generated_build_ninja_builds_the_same_bytes_and_restat_prunes() {
    let Ok(version) = std::process::Command::new("ninja").arg("--version").output() else {
        // `.ci/run` installs ninja and sets this, so that CI cannot pass by skipping.
        assert!(
            std::env::var_os("SPRIG_REQUIRE_PEER_TOOLS").is_none(),
            "ninja is not installed but SPRIG_REQUIRE_PEER_TOOLS is set (apt-get install ninja-build)"
        );
        eprintln!(
            "SKIPPED: ninja is not installed (apt-get install ninja-build); the build.ninja export is untested here"
        );
        return;
    };
    assert!(version.status.success());
    let by_sprig = Project::sample();
    by_sprig.ok(&["build", "--all"]);
    let by_ninja = Project::sample();
    let ninja_file = by_ninja.root().join("build.ninja");
    by_ninja.ok(&["graph", "--format", "ninja", "--all", "-o", ninja_file.to_str().expect("utf-8")]);
    let ninja = |args: &[&str]| {
        let output =
            std::process::Command::new("ninja").current_dir(by_ninja.root()).args(args).output().expect("ninja");
        assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stdout));
        String::from_utf8_lossy(&output.stdout).into_owned()
    };
    ninja(&[]);
    let mut expected = by_sprig.snapshot();
    expected.remove("manifest.json");
    by_ninja.assert_build_out_is(&expected, "built by ninja");
    assert!(ninja(&[]).contains("no work to do"));
    // Same bytes, newer mtime: the sdf edge runs, writes nothing new, and restat skips the scene.
    let later = SystemTime::now() + Duration::from_secs(60);
    std::fs::File::options()
        .write(true)
        .open(by_ninja.source("masks/hills.tga"))
        .expect("open")
        .set_modified(later)
        .expect("touch");
    let output = ninja(&[]);
    assert!(output.contains("sprig sdf:hills"), "{output}");
    assert!(!output.contains("sprig scene:valley"), "{output}");
}

#[test]
fn build_node_runs_one_node_and_leaves_unchanged_outputs_alone() {
    let project = Project::sample();
    project.ok(&["build", "--all"]);
    let path = project.out("sdf/hills.dds");
    let mtime = std::fs::metadata(&path).expect("metadata").modified().expect("mtime");
    std::fs::remove_file(project.out("sdf/hills.tga")).expect("remove");
    project.ok(&["build-node", "sdf:hills"]);
    assert!(project.out("sdf/hills.tga").exists());
    assert_eq!(std::fs::metadata(&path).expect("metadata").modified().expect("mtime"), mtime);
    let unknown = project.sprig(&["build-node", "sdf:nothing"]);
    assert_eq!(unknown.code(), 2, "{}", unknown.all());
}

#[test]
fn make_minus_j_hands_its_jobserver_to_sprig() {
    let Ok(version) = std::process::Command::new("make").arg("--version").output() else {
        eprintln!("SKIPPED: make is not installed");
        return;
    };
    assert!(version.status.success());
    // The most nodes running at once, from the order of the events (the scheduler emits them).
    fn peak_concurrency(stdout: &str) -> usize {
        let (mut running, mut peak) = (0usize, 0usize);
        for line in stdout.lines() {
            let event: serde_json::Value = serde_json::from_str(line).expect("json");
            match event["event"].as_str() {
                Some("started") => running += 1,
                Some("finished" | "failed") => running -= 1,
                _ => {}
            }
            peak = peak.max(running);
        }
        peak
    }
    // Without make, -j8 starts the four independent roots of the sample at once.
    let alone = Project::sample();
    let run = alone.ok(&["build", "--all", "-j8", "--message-format", "json"]);
    assert_eq!(peak_concurrency(&run.stdout()), 4, "{}", run.all());
    // Under make -j2, the same -j8 build never runs more than two nodes at once.
    let project = Project::sample();
    let makefile = format!(
        "all:\n\t+{} build --all -j8 -C {} --message-format json\n",
        env!("CARGO_BIN_EXE_sprig"),
        project.root().display()
    );
    std::fs::write(project.root().join("Makefile"), makefile).expect("makefile");
    let output =
        std::process::Command::new("make").arg("-s").arg("-j2").current_dir(project.root()).output().expect("make");
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(output.status.success(), "{stdout}{}", String::from_utf8_lossy(&output.stderr));
    assert!(stdout.contains("\"built\":7"), "{stdout}");
    let peak = peak_concurrency(&stdout);
    assert!((1..=2).contains(&peak), "{peak} nodes ran at once under make -j2:\n{stdout}");
}

#[test]
fn a_terminal_gets_a_progress_bar_and_a_pipe_only_the_summary() {
    let Ok(version) = std::process::Command::new("script").arg("--version").output() else {
        eprintln!("SKIPPED: `script` (util-linux) is not installed; the progress bar is untested here");
        return;
    };
    assert!(version.status.success());
    let project = Project::sample();
    // `script` runs sprig on a pseudo-terminal and relays what it draws.
    let command = format!("{} build --all -j1 -C {}", env!("CARGO_BIN_EXE_sprig"), project.root().display());
    let output = std::process::Command::new("script")
        .args(["-qfec", &command, "/dev/null"])
        .env("TERM", "xterm")
        .env_remove("MAKEFLAGS")
        .output()
        .expect("script");
    let drawn = String::from_utf8_lossy(&output.stdout);
    assert!(output.status.success(), "{drawn}");
    assert!(drawn.contains("/7"), "no progress bar over the 7 nodes on a terminal:\n{drawn:?}");
    assert!(drawn.contains("7 built, 0 up to date"), "{drawn:?}");
    // Not a terminal: the summary line and nothing else, no escape sequences.
    project.ok(&["clean"]);
    let piped = project.ok(&["build", "--all", "-j1"]);
    assert_eq!(piped.stdout(), "7 built, 0 up to date\n");
    assert_eq!(piped.stderr(), "");
}
