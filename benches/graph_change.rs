//! The change path's algorithm apart from the file system: a project of N `copy` nodes (N / 2
//! sources, each copied twice) on a [`MemoryDisk`], built once; then, per iteration, one source
//! changed and the build that follows (stat pass, dirtiness propagated from the changed file,
//! the few nodes it concerns decided and built, records appended, manifest patched, fast path
//! written), beside the no-op (stat pass only) and the ordinary path (every node decided), at
//! 10,000 and 100,000 nodes.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use sprig::graph::disk::Disk;
use sprig::graph::disk::memory::MemoryDisk;
use sprig::graph::exec::{self, BuildOptions};
use sprig::graph::lock::Contention;
use sprig::graph::paths::Project;
use sprig::graph::plan::Targets;
use sprig::graph::report::{Reporter, Summary};
use sprig::graph::stages;

fn project(nodes: usize) -> (Arc<MemoryDisk>, Project) {
    let disk = Arc::new(MemoryDisk::new());
    let mut manifest = String::new();
    for index in 0..nodes / 2 {
        disk.write(&source(index), format!("file {index:08}\n").as_bytes());
        manifest
            .push_str(&format!("[copy.a{index}]\nsource = \"f/{index}.bin\"\n[copy.b{index}]\nfrom = \"a{index}\"\n"));
    }
    disk.write(Path::new("/p/assets-src/sprig.toml"), manifest.as_bytes());
    let project = Project::open_on(disk.clone(), Path::new("/p")).expect("project");
    (disk, project)
}

fn source(index: usize) -> PathBuf {
    PathBuf::from(format!("/p/assets-src/f/{index}.bin"))
}

fn build(project: &Project) -> Summary {
    let options = BuildOptions {
        heavy_memory: None,
        contention: Contention::Fail,
        ..BuildOptions::build(Targets { all: true, ..Targets::default() }, 2)
    };
    let summary = exec::run(project, stages::builtin(), &options, &mut Reporter::silent()).expect("build");
    assert_eq!(summary.failed, 0);
    summary
}

fn change(criterion: &mut Criterion) {
    let mut group = criterion.benchmark_group("graph change");
    group.sample_size(10);
    for nodes in [10_000, 100_000] {
        let (disk, project) = project(nodes);
        assert_eq!(build(&project).built, nodes);
        let mut round = 0usize;
        group.bench_function(format!("one source changed, {nodes} nodes"), |bench| {
            bench.iter_batched(
                || {
                    round += 1;
                    disk.write(&source(nodes / 4), format!("changed {round}\n").as_bytes());
                },
                |()| assert_eq!(build(&project).decided, 2),
                BatchSize::PerIteration,
            )
        });
        group.bench_function(format!("no-op, {nodes} nodes"), |bench| {
            bench.iter(|| assert_eq!(build(&project).decided, 0))
        });
        group.bench_function(format!("no-op deciding every node, {nodes} nodes"), |bench| {
            bench.iter_batched(
                || drop(disk.remove_file(Path::new("/p/build-out/.sprig/fastpath"))),
                |()| assert_eq!(build(&project).decided, nodes),
                BatchSize::PerIteration,
            )
        });
    }
    group.finish();
}

criterion_group!(benches, change);
criterion_main!(benches);
