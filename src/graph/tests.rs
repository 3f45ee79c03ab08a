//! Engine tests on trivial in-memory stages (so they wait on no real conversion): what runs and
//! why, early cut-off, format versions, discovered dependencies, failures, the concurrency limits
//! (`-j`, the heavy pool, a jobserver with a known number of tokens), and manifest problems.

use std::collections::HashMap;
use std::path::Path;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

use serde::{Deserialize, Serialize};
use toml::Spanned;

use super::exec::{self, BuildOptions, Mode};
use super::kind::{AssetDecl, DynKind, InputDecl, InputUse, Kind, KindImpl, Links, NodePlan, Output};
use super::lock::Contention;
use super::manifest::Diagnostic;
use super::paths::Project;
use super::plan::Targets;
use super::report::{Reporter, Summary};
use super::stage::{ExtraReads, Stage, StageInputs, StageOutput};

/// Concurrency seen by the probe stages, per probe name (tests run in parallel threads).
static PROBES: Mutex<Option<HashMap<String, (usize, usize)>>> = Mutex::new(None);

fn probe_enter(name: &str) {
    let mut probes = PROBES.lock().expect("probes");
    let entry = probes.get_or_insert_with(HashMap::new).entry(name.to_owned()).or_insert((0, 0));
    entry.0 += 1;
    entry.1 = entry.1.max(entry.0);
}

fn probe_leave(name: &str) {
    let mut probes = PROBES.lock().expect("probes");
    if let Some(entry) = probes.get_or_insert_with(HashMap::new).get_mut(name) {
        entry.0 -= 1;
    }
}

fn probe_peak(name: &str) -> usize {
    PROBES.lock().expect("probes").as_ref().and_then(|probes| probes.get(name)).map_or(0, |entry| entry.1)
}

static PANICS: AtomicUsize = AtomicUsize::new(0);

/// `[echo.NAME]`: concatenates its sources and the outputs of the echo assets it `uses`, after a
/// `prefix`; a line `#include FILE` in a source pulls FILE in through the stage's extra reads.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct EchoEntry {
    #[serde(default)]
    sources: Vec<Spanned<String>>,
    #[serde(default)]
    uses: Vec<Spanned<String>>,
}

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields, rename_all = "kebab-case")]
struct EchoSettings {
    prefix: String,
    /// Output only the first byte of each input: rebuilding with other bytes may give the same
    /// output, which is what early cut-off is about.
    first_bytes: bool,
    fail: bool,
    panic: bool,
    sleep_ms: u64,
    probe: String,
}

struct EchoKind<const VERSION: u32, const HEAVY: bool>;
struct EchoStage<const VERSION: u32, const HEAVY: bool>;

impl<const VERSION: u32, const HEAVY: bool> Kind for EchoKind<VERSION, HEAVY> {
    const TABLE: &'static str = if HEAVY { "heavy-echo" } else { "echo" };
    const DESCRIPTION: &'static str = "test stage";
    const ENTRY_KEYS: &'static [&'static str] = &["sources", "uses"];
    type Entry = EchoEntry;
    type Settings = EchoSettings;
    type Stage = EchoStage<VERSION, HEAVY>;

    fn validate(_entry: &EchoEntry, settings: &EchoSettings) -> Result<(), String> {
        if settings.prefix.contains('!') { Err("prefix cannot contain '!'".into()) } else { Ok(()) }
    }

    fn outputs(asset: &AssetDecl<'_, Self>) -> Vec<Output> {
        vec![Output { role: "text", path: format!("{}/{}.txt", Self::TABLE, asset.name) }]
    }

    fn node(asset: &AssetDecl<'_, Self>, links: &Links<'_>) -> Result<NodePlan<EchoSettings>, Diagnostic> {
        let mut inputs: Vec<InputDecl> =
            asset.entry.sources.iter().map(|source| links.source(source)).collect::<Result<_, _>>()?;
        for used in &asset.entry.uses {
            let other = links.asset(used, &["echo", "heavy-echo"])?;
            let path = other.output("text").ok_or_else(|| asset.error_at(used, "no text"))?;
            inputs.push(InputDecl { path: path.clone(), use_: InputUse::Read, span: Some(used.span()) });
        }
        Ok(NodePlan { params: asset.settings.clone(), inputs })
    }
}

impl<const VERSION: u32, const HEAVY: bool> Stage for EchoStage<VERSION, HEAVY> {
    const NAME: &'static str = if HEAVY { "heavy-echo" } else { "echo" };
    const FORMAT_VERSION: u32 = VERSION;
    const HEAVY: bool = HEAVY;
    type Params = EchoSettings;

    fn run(
        settings: &EchoSettings,
        inputs: &StageInputs<'_>,
        reads: &mut dyn ExtraReads,
    ) -> anyhow::Result<StageOutput> {
        if !settings.probe.is_empty() {
            probe_enter(&settings.probe);
        }
        std::thread::sleep(Duration::from_millis(settings.sleep_ms));
        if !settings.probe.is_empty() {
            probe_leave(&settings.probe);
        }
        if settings.fail {
            anyhow::bail!("asked to fail");
        }
        if settings.panic {
            PANICS.fetch_add(1, Ordering::Relaxed);
            panic!("asked to panic");
        }
        let mut out = settings.prefix.clone().into_bytes();
        for index in 0..inputs.len() {
            let bytes = inputs.bytes(index)?;
            if settings.first_bytes {
                out.extend(bytes.first());
                continue;
            }
            for line in String::from_utf8_lossy(bytes).lines() {
                match line.strip_prefix("#include ") {
                    Some(file) => out.extend(reads.read_source(file)?),
                    None => {
                        out.extend(line.as_bytes());
                        out.push(b'\n');
                    }
                }
            }
        }
        Ok(StageOutput::files(vec![out]))
    }
}

fn kinds_v1() -> &'static [&'static dyn DynKind] {
    static KINDS: [&dyn DynKind; 2] = [&KindImpl::<EchoKind<1, false>>::NEW, &KindImpl::<EchoKind<1, true>>::NEW];
    &KINDS
}

fn kinds_v2() -> &'static [&'static dyn DynKind] {
    static KINDS: [&dyn DynKind; 2] = [&KindImpl::<EchoKind<2, false>>::NEW, &KindImpl::<EchoKind<1, true>>::NEW];
    &KINDS
}

struct TestProject {
    folder: tempfile::TempDir,
}

impl TestProject {
    fn new(manifest: &str) -> Self {
        let folder = tempfile::tempdir().expect("temp dir");
        std::fs::create_dir_all(folder.path().join("assets-src")).expect("assets-src");
        let project = Self { folder };
        project.write("sprig.toml", manifest);
        project
    }

    fn root(&self) -> &Path {
        self.folder.path()
    }

    fn write(&self, relative: &str, text: &str) {
        let path = self.root().join("assets-src").join(relative);
        std::fs::create_dir_all(path.parent().expect("parent")).expect("folders");
        std::fs::write(path, text).expect("write");
    }

    fn output(&self, relative: &str) -> String {
        std::fs::read_to_string(self.root().join("build-out").join(relative)).expect("output")
    }

    fn run(&self, kinds: &[&'static dyn DynKind], mode: Mode, jobs: usize) -> anyhow::Result<Summary> {
        self.run_with(kinds, mode, jobs, jobs, None)
    }

    fn run_with(
        &self,
        kinds: &[&'static dyn DynKind],
        mode: Mode,
        jobs: usize,
        heavy_jobs: usize,
        jobserver: Option<jobserver::Client>,
    ) -> anyhow::Result<Summary> {
        let project = Project::open(self.root())?;
        let options = BuildOptions {
            targets: Targets { all: true, ..Targets::default() },
            jobs,
            heavy_jobs,
            mode,
            contention: Contention::Fail,
            jobserver,
        };
        let mut reporter = Reporter::silent();
        exec::run(&project, kinds, &options, &mut reporter)
    }

    fn build(&self) -> Summary {
        self.run(kinds_v1(), Mode::Build, 2).expect("build")
    }

    /// Waits until the sources are older than the racy-clean margin, so that the next build
    /// trusts their signatures and leaves a fast path (the ordinary case on a desk).
    fn settle(&self) {
        let probe = self.root().join("assets-src/.settle");
        std::fs::write(&probe, "").expect("probe");
        let sig = super::files::FileSig::of(&std::fs::metadata(&probe).expect("metadata"));
        std::fs::remove_file(&probe).expect("remove probe");
        let whole_seconds = sig.mtime_ns % 1_000_000_000 == 0;
        std::thread::sleep(Duration::from_millis(if whole_seconds { 3100 } else { 150 }));
    }

    fn has_fast_path(&self) -> bool {
        self.root().join("build-out/.sprig/fastpath").exists()
    }
}

fn built(summary: &Summary) -> Vec<&str> {
    let mut nodes: Vec<&str> = summary.built_nodes.iter().map(String::as_str).collect();
    nodes.sort_unstable();
    nodes
}

const CHAIN: &str = r#"
[echo.a]
sources = ["a.txt"]
[echo.b]
uses = ["a"]
prefix = "b:"
[echo.c]
uses = ["b"]
[echo.lone]
sources = ["lone.txt"]
"#;

fn chain() -> TestProject {
    let project = TestProject::new(CHAIN);
    project.write("a.txt", "alpha\n");
    project.write("lone.txt", "lone\n");
    project
}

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
    project.settle();
    assert_eq!(built(&project.build()), ["echo:doc"]);
    assert!(project.has_fast_path(), "the first build left no fast path: this test would prove nothing");
    project.write("parts/body.txt", "body v2, longer\n");
    assert_eq!(built(&project.build()), ["echo:doc"]);
    assert_eq!(project.output("echo/doc.txt"), "head\nbody v2, longer\n");
    // A dependency discovered by a rebuild (not there at the first build) is checked as well.
    project.write("doc.txt", "head\n#include parts/body.txt\n#include parts/tail.txt\n");
    project.write("parts/tail.txt", "tail v1\n");
    project.settle();
    assert_eq!(built(&project.build()), ["echo:doc"]);
    assert!(project.has_fast_path());
    project.write("parts/tail.txt", "tail v2, longer\n");
    assert_eq!(built(&project.build()), ["echo:doc"]);
    assert_eq!(project.output("echo/doc.txt"), "head\nbody v2, longer\ntail v2, longer\n");
}

#[test]
fn the_fast_path_sees_every_kind_of_change() {
    let project = chain();
    project.settle();
    project.build();
    assert!(project.has_fast_path());
    assert!(project.build().built_nodes.is_empty());
    // A source, an output edited by hand, an output deleted, a setting.
    project.write("lone.txt", "other lone\n");
    assert_eq!(built(&project.build()), ["echo:lone"]);
    project.settle();
    project.build();
    std::fs::write(project.root().join("build-out/echo/b.txt"), "edited by hand\n").expect("edit");
    assert_eq!(built(&project.build()), ["echo:b"]);
    assert_eq!(project.output("echo/b.txt"), "b:alpha\n");
    std::fs::remove_file(project.root().join("build-out/echo/c.txt")).expect("delete");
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
    assert!(!project.root().join("build-out").exists());
    project.build();
    project.write("a.txt", "gamma\n");
    let check = project.run(kinds_v1(), Mode::Check, 2).expect("check");
    assert_eq!((check.pending, check.maybe, check.up_to_date), (1, 2, 1), "{check:?}");
    assert_eq!(project.output("echo/c.txt"), "b:alpha\n");
}

#[test]
fn manifest_problems_are_located_and_stop_the_build_before_any_work() {
    let project =
        TestProject::new("[echo.a]\nsources = [\"a.txt\"]\nprefx = \"x\"\n\n[echo.b]\nuses = [\"a\", \"nobody\"]\n");
    project.write("a.txt", "a");
    let error = project.run(kinds_v1(), Mode::Build, 1).expect_err("bad manifest");
    let text = format!("{error:#}");
    assert!(text.contains("assets-src/sprig.toml:3:1: echo 'a': unknown field `prefx`"), "{text}");
    assert_eq!(crate::error::exit_code_for(&error), crate::error::EXIT_BAD_INPUT);
    assert!(!project.root().join("build-out/echo").exists());
    // Keys and types first; references once every asset loads.
    project.write("sprig.toml", "[echo.a]\nsources = [\"a.txt\"]\n\n[echo.b]\nuses = [\"a\", \"nobody\"]\n");
    let text = format!("{:#}", project.run(kinds_v1(), Mode::Build, 1).expect_err("bad reference"));
    assert!(text.contains("assets-src/sprig.toml:5:14: echo 'b': no asset is named 'nobody'"), "{text}");
    project.write("sprig.toml", "[echo.a]\nsources = [\"missing.txt\"]\n");
    let text = format!("{:#}", project.run(kinds_v1(), Mode::Build, 1).expect_err("missing input"));
    assert!(
        text.contains("assets-src/sprig.toml:2:12: echo:a needs assets-src/missing.txt, which does not exist"),
        "{text}"
    );
}

#[test]
fn value_checks_point_at_the_asset_and_folder_defaults_apply_below_their_folder() {
    let project = TestProject::new("[defaults.echo]\nprefix = \"top:\"\n[echo.top]\nsources = [\"a.txt\"]\n");
    project.write("a.txt", "a\n");
    project.write("deep/sprig.toml", "[defaults.echo]\nprefix = \"deep:\"\n[echo.deep]\nsources = [\"../a.txt\"]\n");
    project.write("deep/er/sprig.toml", "[echo.deeper]\nsources = [\"../../a.txt\"]\n");
    project.write("other/sprig.toml", "[echo.bang]\nsources = [\"../a.txt\"]\nprefix = \"!\"\n");
    let error = project.run(kinds_v1(), Mode::Build, 1).expect_err("bad prefix");
    assert!(
        format!("{error:#}").contains("assets-src/other/sprig.toml:1:7: echo 'bang': prefix cannot contain '!'"),
        "{error:#}"
    );
    std::fs::remove_file(project.root().join("assets-src/other/sprig.toml")).expect("remove");
    project.build();
    assert_eq!(project.output("echo/top.txt"), "top:a\n");
    assert_eq!(project.output("echo/deep.txt"), "deep:a\n");
    assert_eq!(project.output("echo/deeper.txt"), "deep:a\n");
}

#[test]
fn a_cycle_names_every_node_on_it() {
    let project = TestProject::new(
        "[echo.x]\nuses = [\"y\"]\n[echo.y]\nuses = [\"z\"]\n[echo.z]\nuses = [\"x\"]\n[echo.w]\nuses = [\"x\"]\n",
    );
    let error = format!("{:#}", project.run(kinds_v1(), Mode::Build, 1).expect_err("cycle"));
    assert!(error.contains("dependency cycle:"), "{error}");
    for node in ["echo:x", "echo:y", "echo:z"] {
        assert!(error.contains(node), "{error}");
    }
    assert!(!error.contains("echo:w"), "{error}");
}

#[test]
fn a_lost_stat_cache_costs_hashing_not_rebuilding() {
    let project = chain();
    project.build();
    std::fs::remove_file(project.root().join("build-out/.sprig/stat-cache")).expect("remove");
    assert!(project.build().built_nodes.is_empty());
}

#[test]
fn a_damaged_state_file_means_starting_over() {
    let project = chain();
    project.build();
    let state = project.root().join("build-out/.sprig/state");
    let mut bytes = std::fs::read(&state).expect("state");
    let middle = bytes.len() / 2;
    bytes[middle] ^= 0x40;
    std::fs::write(&state, bytes).expect("damage");
    assert_eq!(project.build().built, 4);
}

#[test]
fn a_saved_graph_loads_back_equal_to_the_parsed_one_and_only_under_its_key() {
    let project = TestProject::new(
        "[defaults.echo]\nprefix = \"p:\"\n[echo.a]\nsources = [\"a.txt\"]\n[echo.b]\nuses = [\"a\"]\nfirst-bytes = true\n",
    );
    project.write("a.txt", "a\n");
    project.write("deep/sprig.toml", "[heavy-echo.c]\nsources = [\"../a.txt\"]\nuses = [\"b\"]\n");
    let opened = Project::open(project.root()).expect("project");
    let parsed = super::plan::Graph::load(&opened, kinds_v1()).expect("graph");
    let state_dir = project.root().join("build-out/.sprig");
    let key = [7u8; 32];
    super::snapshot::save(&state_dir, &key, &parsed).expect("save");
    let loaded = super::snapshot::load(&state_dir, &key, kinds_v1()).expect("load");
    let everything = vec![true; parsed.nodes.len()];
    assert_eq!(super::export::to_json(&loaded, &everything), super::export::to_json(&parsed, &everything));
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
    assert!(super::snapshot::load(&state_dir, &[8u8; 32], kinds_v1()).is_none());
    let file = state_dir.join(super::snapshot::FILE_NAME);
    let mut bytes = std::fs::read(&file).expect("read");
    let middle = bytes.len() / 2;
    bytes[middle] ^= 1;
    std::fs::write(&file, bytes).expect("damage");
    assert!(super::snapshot::load(&state_dir, &key, kinds_v1()).is_none());
}

#[test]
fn a_build_after_a_damaged_graph_snapshot_parses_the_manifest_again() {
    let project = chain();
    project.build();
    std::fs::write(project.root().join("build-out/.sprig/graph"), "not a snapshot").expect("damage");
    project.write("lone.txt", "changed\n");
    assert_eq!(built(&project.build()), ["echo:lone"]);
    assert_eq!(project.output("echo/lone.txt"), "changed\n");
}
