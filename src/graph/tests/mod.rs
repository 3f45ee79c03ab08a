//! Engine tests on trivial stages (so they wait on no real conversion) in a project on a
//! [`MemoryDisk`] (so they need no temporary folders): the fixture here, the tests in
//! [`incremental`] (what runs and why, early cut-off, format versions, discovered dependencies,
//! the fast path), [`scheduling`] (failures, `-j`, the heavy pool, a jobserver with a known number
//! of tokens, dry runs and checks), [`problems`] (manifest problems) and [`stored`] (sprig's own
//! files lost or damaged).

mod changes;
mod incremental;
mod problems;
mod remote;
mod scheduling;
mod stored;

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use serde::{Deserialize, Serialize};
use toml::Spanned;

use super::diagnostic::Diagnostic;
use super::disk::Disk;
use super::disk::memory::MemoryDisk;
use super::exec::{self, BuildOptions, Mode};
use super::kind::{AssetDecl, DynKind, InputDecl, InputUse, Kind, KindImpl, Links, NodePlan, Output};
use super::lock::Contention;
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

/// A project at `/project` on a disk of its own.
struct TestProject {
    disk: Arc<MemoryDisk>,
}

impl TestProject {
    fn new(manifest: &str) -> Self {
        let project = Self { disk: Arc::new(MemoryDisk::new()) };
        project.disk.create_dir_all(&project.at("assets-src")).expect("assets-src");
        project.write("sprig.toml", manifest);
        project
    }

    /// A path in the project folder (`build-out/.sprig/state`).
    fn at(&self, relative: &str) -> PathBuf {
        Path::new("/project").join(relative)
    }

    /// Writes a source file (in place, as an editor does).
    fn write(&self, relative: &str, text: &str) {
        self.disk.write(&self.at("assets-src").join(relative), text.as_bytes());
    }

    fn output(&self, relative: &str) -> String {
        self.disk.read_to_string(&self.at("build-out").join(relative)).expect("output")
    }

    fn exists(&self, relative: &str) -> bool {
        self.disk.exists(&self.at(relative))
    }

    fn open(&self) -> anyhow::Result<Project> {
        Project::open_on(self.disk.clone(), &self.at(""))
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
        let project = self.open()?;
        exec::run(&project, kinds, &options(mode, jobs, heavy_jobs, jobserver), &mut Reporter::silent())
    }

    fn build(&self) -> Summary {
        self.run(kinds_v1(), Mode::Build, 2).expect("build")
    }

    /// A build through the watcher's entry point, told that `hint` (paths relative to the project
    /// root) changed.
    fn build_changed(&self, hint: &[&str]) -> Summary {
        let project = self.open().expect("open");
        let hint: Vec<PathBuf> = hint.iter().map(|path| self.at(path)).collect();
        let options = options(Mode::Build, 2, 2, None);
        exec::run_changed(&project, kinds_v1(), &options, exec::Changes::Sources(&hint), &mut Reporter::silent())
            .expect("build")
    }

    /// A build through the watcher's entry point, told that it does not know what changed.
    fn build_unknown(&self) -> Summary {
        let project = self.open().expect("open");
        let options = options(Mode::Build, 2, 2, None);
        exec::run_changed(&project, kinds_v1(), &options, exec::Changes::Unknown, &mut Reporter::silent())
            .expect("build")
    }

    fn has_fast_path(&self) -> bool {
        self.exists("build-out/.sprig/fastpath")
    }
}

/// Options of a run of every target that fails at once on a held lock.
fn options(mode: Mode, jobs: usize, heavy_jobs: usize, jobserver: Option<jobserver::Client>) -> BuildOptions {
    BuildOptions {
        heavy_jobs,
        heavy_memory: None,
        mode,
        contention: Contention::Fail,
        jobserver,
        ..BuildOptions::build(Targets { all: true, ..Targets::default() }, jobs)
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
