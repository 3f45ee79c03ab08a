//! `sprig build` (with `--dry-run`, `--check`, `--explain`) and `sprig build-node`.

use std::time::Duration;

use anyhow::Result;

use crate::cli::{BuildArgs, BuildNodeArgs, TargetArgs};
use crate::error::{EXIT_FAILED, input_error};
use crate::graph::exec::{self, BuildOptions, Mode};
use crate::graph::lock::Contention;
use crate::graph::manifest::{MANIFEST_FILE_NAME, REMOTE_CACHE_TABLE};
use crate::graph::paths::Project;
use crate::graph::paths::{ProjectPath, Root};
use crate::graph::plan::Targets;
use crate::graph::remote::Remote;
use crate::graph::remote::http::{Auth, Timeouts};
use crate::graph::report::Reporter;
use crate::graph::{jobs, stages};

pub fn run(args: &BuildArgs) -> Result<u8> {
    if args.jobs == Some(0) || args.heavy_jobs == Some(0) {
        return Err(input_error("-j and --heavy-jobs take a number of jobs of at least 1"));
    }
    let project = Project::open(&args.project.project)?;
    let jobs = args.jobs.unwrap_or_else(jobs::default_jobs);
    let mode = match (args.dry_run, args.check) {
        (true, _) => Mode::DryRun,
        (_, true) => Mode::Check,
        _ => Mode::Build,
    };
    let options = BuildOptions {
        heavy_jobs: args.heavy_jobs.unwrap_or(jobs),
        mode,
        contention: if args.no_wait { Contention::Fail } else { Contention::Wait },
        jobserver: jobs::inherited(),
        remote: remote_cache(args, &project)?,
        ..BuildOptions::build(targets(&args.targets), jobs)
    };
    let mut reporter = Reporter::new(args.message_format, args.explain || mode == Mode::DryRun);
    let summary = exec::run_then_exit(&project, stages::builtin(), &options, &mut reporter)?;
    let clean = match mode {
        Mode::Build => summary.failed == 0,
        Mode::DryRun | Mode::Check => summary.pending == 0 && summary.maybe == 0,
    };
    Ok(if clean { 0 } else { EXIT_FAILED })
}

/// The remote cache from the flag, the environment or the root manifest, in that order; the
/// credentials from the environment only (never a file in the repository, never printed).
fn remote_cache(args: &BuildArgs, project: &Project) -> Result<Option<Remote>> {
    let from_env = |name: &str| std::env::var(name).ok().filter(|value| !value.is_empty());
    // The manifest is read only when neither the flag nor the environment names the server (a
    // no-op must not parse a studio's root manifest); its `jobs` goes with its `url`.
    let (url, manifest_jobs) = match args.remote_cache.clone().or_else(|| from_env("SPRIG_REMOTE_CACHE")) {
        Some(url) => (url, None),
        None => match manifest_remote_cache(project)? {
            Some(section) => (section.url, section.jobs),
            None => return Ok(None),
        },
    };
    let number_from_env = |name: &str, problem: &str| -> Result<Option<usize>> {
        from_env(name)
            .map(|text| text.trim().parse().map_err(|_| input_error(format!("{name}={text:?}: {problem}"))))
            .transpose()
    };
    let jobs = match args.remote_jobs {
        Some(jobs) => Some(jobs),
        None => number_from_env("SPRIG_REMOTE_JOBS", "expected a number of requests")?.or(manifest_jobs),
    }
    .unwrap_or(crate::graph::remote::DEFAULT_JOBS);
    if jobs == 0 {
        return Err(input_error("--remote-jobs takes a number of requests of at least 1"));
    }
    let upload = args.remote_upload || from_env("SPRIG_REMOTE_UPLOAD").is_some_and(|value| value != "0");
    let auth = match (from_env("SPRIG_REMOTE_TOKEN"), from_env("SPRIG_REMOTE_USER")) {
        (Some(token), _) => Auth::Bearer(token),
        (None, Some(user)) => Auth::Basic { user, password: from_env("SPRIG_REMOTE_PASSWORD").unwrap_or_default() },
        (None, None) => Auth::None,
    };
    let mut timeouts = Timeouts::default();
    if let Some(text) = from_env("SPRIG_REMOTE_TIMEOUT") {
        let seconds: f64 = text
            .parse()
            .ok()
            .filter(|seconds: &f64| seconds.is_finite() && *seconds > 0.0)
            .ok_or_else(|| input_error(format!("SPRIG_REMOTE_TIMEOUT={text:?}: expected seconds, above 0")))?;
        timeouts.idle = Duration::from_secs_f64(seconds);
        timeouts.connect = timeouts.connect.min(timeouts.idle);
    }
    // A team's own CA: its PEM file replaces the Mozilla roots.
    let ca = from_env("SPRIG_REMOTE_CA");
    let roots = match &ca {
        Some(path) => Some(
            std::fs::read(path)
                .map_err(|error| input_error(format!("SPRIG_REMOTE_CA={path:?}: cannot read: {error}")))?,
        ),
        None => None,
    };
    let mut remote =
        Remote::http(&url, upload, &auth, timeouts, roots.as_deref(), jobs).map_err(|problem| match &ca {
            Some(path) if problem.contains("CA file") => input_error(format!("SPRIG_REMOTE_CA={path:?}: {problem}")),
            _ => input_error(format!("--remote-cache: {problem}")),
        })?;
    remote.cost_model = from_env("SPRIG_REMOTE_COST_MODEL").is_none_or(|value| value != "0");
    if let Some(bytes) = number_from_env("SPRIG_REMOTE_INLINE_BYTES", "not a number of bytes")? {
        remote.inline_bytes = bytes;
    }
    Ok(Some(remote))
}

/// The root manifest's `[remote-cache]` table.
struct ManifestRemote {
    url: String,
    /// `jobs`: requests in flight at once.
    jobs: Option<usize>,
}

/// The root manifest's `[remote-cache]` table, if it has one. A manifest that does not parse is
/// left for the graph to report.
fn manifest_remote_cache(project: &Project) -> Result<Option<ManifestRemote>> {
    let path = project.path(&ProjectPath::new(Root::Source, MANIFEST_FILE_NAME));
    let Ok(text) = std::fs::read_to_string(&path) else { return Ok(None) };
    if !may_name_key(&text, REMOTE_CACHE_TABLE) {
        // Parsing a studio's root manifest (tens of thousands of tables) would cost more than a
        // whole no-op.
        return Ok(None);
    }
    let Ok(table) = text.parse::<toml::Table>() else { return Ok(None) };
    let Some(section) = table.get(REMOTE_CACHE_TABLE) else { return Ok(None) };
    let jobs = match section.get("jobs") {
        None => None,
        Some(toml::Value::Integer(jobs)) if *jobs >= 1 => Some(usize::try_from(*jobs).unwrap_or(usize::MAX)),
        Some(_) => {
            return Err(input_error(format!(
                "{}: [{REMOTE_CACHE_TABLE}] jobs must be a number of requests of at least 1",
                path.display()
            )));
        }
    };
    match section.get("url") {
        Some(toml::Value::String(url)) => Ok(Some(ManifestRemote { url: url.clone(), jobs })),
        _ => Err(input_error(format!(
            "{}: [{REMOTE_CACHE_TABLE}] needs url = \"http://...\" or \"https://...\"",
            path.display()
        ))),
    }
}

/// Whether a TOML text can hold the key `key` (ASCII letters, digits and `-`): a TOML key is
/// spelled out as it is (bare, in quotes or dotted) unless a quoted key escapes characters with
/// `\u`/`\U`, the only escapes that can stand for those characters.
fn may_name_key(text: &str, key: &str) -> bool {
    text.contains(key) || text.contains("\\u") || text.contains("\\U")
}

pub fn targets(args: &TargetArgs) -> Targets {
    Targets { scenes: args.scenes.clone(), assets: args.assets.clone(), all: args.all }
}

pub fn run_node(args: &BuildNodeArgs) -> Result<u8> {
    let project = Project::open(&args.project.project)?;
    exec::run_single(&project, stages::builtin(), &args.node)?;
    Ok(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_manifest_that_may_name_the_remote_cache_is_never_skipped() {
        let naming = [
            "[remote-cache]\nurl = \"http://a\"\n",
            "\"remote-cache\".url = \"http://a\"\n",
            "'remote-cache' = { url = \"http://a\" }\n",
            "\"remote\\u002Dcache\" = { url = \"http://a\" }\n",
            "\"\\U00000072emote-cache\" = { url = \"http://a\" }\n",
        ];
        for text in naming {
            let table: toml::Table = text.parse().expect("toml");
            assert!(table.contains_key(REMOTE_CACHE_TABLE), "{text}");
            assert!(may_name_key(text, REMOTE_CACHE_TABLE), "{text}");
        }
        // The peers' manifest, and one whose only escape cannot spell a key.
        for text in ["[copy.a00001-s1]\nsource = \"masks/a00001.tga\"\n", "[copy.x]\nsource = \"a\\tb\"\n"] {
            let table: toml::Table = text.parse().expect("toml");
            assert!(!table.contains_key(REMOTE_CACHE_TABLE));
            assert!(!may_name_key(text, REMOTE_CACHE_TABLE), "{text}");
        }
    }
}
