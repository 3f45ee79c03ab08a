//! Per-node cost of the graph engine on trivial nodes, in process: a full build of N `copy`
//! nodes of 16-byte files (decide, read, stage, rename, stat, record), and a no-op that decides
//! every node on the ordinary path (the fast path removed), divided by N in the report.

use std::path::Path;

use criterion::{BatchSize, Criterion, Throughput, criterion_group, criterion_main};
use sprig::graph::exec::{self, BuildOptions};
use sprig::graph::lock::Contention;
use sprig::graph::paths::Project;
use sprig::graph::plan::Targets;
use sprig::graph::report::Reporter;
use sprig::graph::stages;

const NODES: usize = 2000;

fn project(root: &Path) -> Project {
    std::fs::create_dir_all(root.join("assets-src/files")).expect("folders");
    let mut manifest = String::new();
    for index in 0..NODES / 2 {
        let path = root.join(format!("assets-src/files/f{index}.bin"));
        std::fs::write(&path, format!("file {index:08}\n")).expect("source");
        // Old enough that its signature is trusted at once (the racy-clean margin is 3 s).
        let past = std::time::SystemTime::now() - std::time::Duration::from_secs(3600);
        std::fs::File::options().write(true).open(&path).and_then(|file| file.set_modified(past)).expect("mtime");
        manifest.push_str(&format!(
            "[copy.a{index}]\nsource = \"files/f{index}.bin\"\n[copy.b{index}]\nfrom = \"a{index}\"\n"
        ));
    }
    std::fs::write(root.join("assets-src/sprig.toml"), manifest).expect("manifest");
    Project::open(root).expect("project")
}

fn build(project: &Project, jobs: usize) {
    let options = BuildOptions {
        heavy_memory: None,
        contention: Contention::Fail,
        ..BuildOptions::build(Targets { all: true, ..Targets::default() }, jobs)
    };
    let summary = exec::run(project, stages::builtin(), &options, &mut Reporter::silent()).expect("build");
    assert_eq!(summary.failed, 0);
}

fn graph(criterion: &mut Criterion) {
    let folder = tempfile::tempdir().expect("temp dir");
    let project = project(folder.path());
    let mut group = criterion.benchmark_group("graph");
    group.throughput(Throughput::Elements(NODES as u64));
    group.sample_size(10);
    for jobs in [1, 2] {
        group.bench_function(format!("full build, {NODES} copy nodes, -j{jobs}"), |bench| {
            bench.iter_batched(
                || drop(std::fs::remove_dir_all(folder.path().join("build-out"))),
                |()| build(&project, jobs),
                BatchSize::PerIteration,
            )
        });
    }
    build(&project, 2);
    group.bench_function(format!("no-op decided node by node, {NODES} nodes"), |bench| {
        bench.iter_batched(
            || drop(std::fs::remove_file(folder.path().join("build-out/.sprig/fastpath"))),
            |()| build(&project, 2),
            BatchSize::PerIteration,
        )
    });
    group.bench_function(format!("no-op on the fast path, {NODES} nodes"), |bench| bench.iter(|| build(&project, 2)));
    group.finish();
}

criterion_group!(benches, graph);
criterion_main!(benches);
