//! sprig's own files lost or damaged: the stat cache, the state, the saved graph.

use super::*;
use crate::graph::plan::Graph;
use crate::graph::{export, snapshot};

#[test]
fn a_lost_stat_cache_costs_hashing_not_rebuilding() {
    let project = chain();
    project.build();
    project.disk.remove_file(&project.at("build-out/.sprig/stat-cache")).expect("remove");
    assert!(project.build().built_nodes.is_empty());
}

#[test]
fn a_damaged_state_record_costs_the_records_from_it_on_and_a_damaged_header_all() {
    let project = chain();
    project.build();
    let state = project.at("build-out/.sprig/state");
    let bytes = project.disk.read(&state).expect("state");
    // The log holds one record per node, sorted by id: the last is echo:lone's.
    let mut damaged = bytes.clone();
    let near_end = damaged.len() - 20;
    damaged[near_end] ^= 0x40;
    project.disk.write(&state, &damaged);
    assert_eq!(built(&project.build()), ["echo:lone"]);
    assert!(project.build().built_nodes.is_empty());
    let mut damaged = project.disk.read(&state).expect("state");
    damaged[3] ^= 0x40;
    project.disk.write(&state, &damaged);
    assert_eq!(project.build().built, 4);
    assert!(project.build().built_nodes.is_empty());
}

#[test]
fn a_saved_graph_loads_back_equal_to_the_parsed_one_and_only_under_its_key() {
    let project = TestProject::new(
        "[defaults.echo]\nprefix = \"p:\"\n[echo.a]\nsources = [\"a.txt\"]\n[echo.b]\nuses = [\"a\"]\nfirst-bytes = true\n",
    );
    project.write("a.txt", "a\n");
    project.write("deep/sprig.toml", "[heavy-echo.c]\nsources = [\"../a.txt\"]\nuses = [\"b\"]\n");
    let opened = project.open().expect("project");
    let parsed = Graph::load(&opened, kinds_v1()).expect("graph");
    let key = [7u8; 32];
    snapshot::save(&opened, &key, &parsed).expect("save");
    let loaded = snapshot::load(&opened, &key, kinds_v1()).expect("load");
    let everything = vec![true; parsed.nodes.len()];
    assert_eq!(export::to_json(&loaded, &everything), export::to_json(&parsed, &everything));
    assert_eq!(loaded.order, parsed.order);
    for (a, b) in loaded.nodes.iter().zip(&parsed.nodes) {
        assert_eq!((&a.id, &a.folder, &a.deps, &a.dependents), (&b.id, &b.folder, &b.deps, &b.dependents));
        assert_eq!(
            a.inputs.iter().map(|input| &input.location).collect::<Vec<_>>(),
            b.inputs.iter().map(|input| &input.location).collect::<Vec<_>>()
        );
        assert!(std::ptr::eq(a.stage, b.stage), "{}", a.id);
    }
    let mut names: Vec<_> = loaded.by_name.iter().collect();
    names.sort();
    let mut expected: Vec<_> = parsed.by_name.iter().collect();
    expected.sort();
    assert_eq!(names, expected);
    // Another key (other manifests, another sprig) or a damaged file: parse again.
    assert!(snapshot::load(&opened, &[8u8; 32], kinds_v1()).is_none());
    let file = opened.state_dir().join(snapshot::FILE_NAME);
    let mut bytes = project.disk.read(&file).expect("read");
    let middle = bytes.len() / 2;
    bytes[middle] ^= 1;
    project.disk.write(&file, &bytes);
    assert!(snapshot::load(&opened, &key, kinds_v1()).is_none());
}

#[test]
fn a_build_after_a_damaged_graph_snapshot_parses_the_manifest_again() {
    let project = chain();
    project.build();
    project.disk.write(&project.at("build-out/.sprig/graph"), b"not a snapshot");
    project.write("lone.txt", "changed\n");
    assert_eq!(built(&project.build()), ["echo:lone"]);
    assert_eq!(project.output("echo/lone.txt"), "changed\n");
}
