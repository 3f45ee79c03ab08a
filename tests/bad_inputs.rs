//! The corpus of bad inputs (`tests/bad-inputs/`, one folder per case, described by its
//! `case.toml`): every case runs the real `sprig` binary in a copy of its folder and must exit
//! with the code the case names, say the stable part of the message it names, finish within its
//! time limit, stay under its peak-memory bound (measured with GNU time), and leave none of the
//! files it lists. No case may panic (101) or abort (134).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde::Deserialize;

/// Peak resident memory a case may use unless it says otherwise, MiB (docs/reliability.md).
const DEFAULT_MAX_RSS_MIB: u64 = 256;
/// Wall seconds a case may take unless it says otherwise.
const DEFAULT_SECONDS: f64 = 30.0;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Case {
    /// The class of bad input, for the docs and failure messages.
    class: String,
    args: Vec<String>,
    exit: i32,
    /// Stable parts of what sprig prints (stdout and stderr together), each required.
    messages: Vec<String>,
    #[serde(default)]
    max_rss_mib: Option<u64>,
    #[serde(default)]
    seconds: Option<f64>,
    /// Files (relative to the case's folder) that must not exist after the run.
    #[serde(default)]
    absent: Vec<String>,
    /// Files that must still exist after the run (what sprig must not delete).
    #[serde(default)]
    present: Vec<String>,
    #[serde(default)]
    links: Vec<Link>,
    #[serde(default)]
    generate: Vec<Generate>,
}

/// A symbolic link made before the run (git keeps no links to files outside the repository).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Link {
    path: String,
    /// The link's target; `{outside}` is a file outside the case's folder, made by the test.
    target: String,
}

/// A large input made before the run, so the repository does not carry megabytes.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields, tag = "kind", rename_all = "kebab-case")]
enum Generate {
    /// An RGBA TGA painting with a horizontal bar of coverage.
    Painting { path: String, width: u16, height: u16 },
    /// An SVG of one path zigzagging `segments` times across a `width` x `height` painting.
    ZigzagSvg { path: String, width: u32, height: u32, segments: usize },
    /// A JSON trace of one branch zigzagging `segments` times across the painting.
    ZigzagJson { path: String, width: u32, height: u32, segments: usize },
    /// JSON nested `depth` arrays deep.
    DeepJson { path: String, depth: usize },
    /// An SVG with its one path inside `depth` nested groups.
    DeepSvg { path: String, width: u32, height: u32, depth: usize },
}

impl Generate {
    fn write(&self, folder: &Path) {
        let (path, bytes) = match self {
            Generate::Painting { path, width, height } => (path, painting(*width, *height)),
            Generate::ZigzagSvg { path, width, height, segments } => {
                let mut d = String::from("M 1 1");
                for index in 0..*segments {
                    let x = if index % 2 == 0 { width - 1 } else { 1 };
                    d.push_str(&format!(" L {x} {}", 1 + (index as u32 % (height - 2))));
                }
                let svg = format!(
                    "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width}\" height=\"{height}\"><path id=\"zigzag\" \
                     d=\"{d}\"/></svg>"
                );
                (path, svg.into_bytes())
            }
            Generate::ZigzagJson { path, width, height, segments } => {
                let points: Vec<String> = (0..*segments)
                    .map(|index| {
                        let x = if index % 2 == 0 { width - 1 } else { 1 };
                        format!("[{x},{}]", 1 + (index as u32 % (height - 2)))
                    })
                    .collect();
                let json = format!("{{\"branches\":[{{\"name\":\"zigzag\",\"points\":[{}]}}]}}", points.join(","));
                (path, json.into_bytes())
            }
            Generate::DeepJson { path, depth } => {
                (path, format!("{}{}", "[".repeat(*depth), "]".repeat(*depth)).into_bytes())
            }
            Generate::DeepSvg { path, width, height, depth } => {
                let svg = format!(
                    "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width}\" height=\"{height}\">\n{}<path \
                     id=\"deep\" d=\"M 10 10 L 100 100\"/>{}</svg>",
                    "<g>".repeat(*depth),
                    "</g>".repeat(*depth)
                );
                (path, svg.into_bytes())
            }
        };
        let target = folder.join(path);
        std::fs::create_dir_all(target.parent().expect("parent")).expect("folder");
        std::fs::write(target, bytes).expect("generated input");
    }
}

/// An RGBA TGA (top-left origin) with a soft horizontal bar of coverage across the middle.
fn painting(width: u16, height: u16) -> Vec<u8> {
    let mut bytes = vec![0, 0, 2, 0, 0, 0, 0, 0, 0, 0, 0, 0];
    bytes.extend_from_slice(&width.to_le_bytes());
    bytes.extend_from_slice(&height.to_le_bytes());
    bytes.extend_from_slice(&[32, 0x28]);
    for y in 0..height {
        for x in 0..width {
            let distance = (f32::from(y) + 0.5 - f32::from(height) / 2.0).abs();
            let alpha = ((6.0 - distance).clamp(0.0, 1.0) * 255.0) as u8;
            bytes.extend_from_slice(&[(x % 256) as u8, 90, 40, alpha]);
        }
    }
    bytes
}

fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).expect("folder");
    for entry in std::fs::read_dir(from).expect("case folder") {
        let entry = entry.expect("entry");
        let target = to.join(entry.file_name());
        if entry.file_type().expect("type").is_dir() {
            copy_tree(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).expect("copy");
        }
    }
}

/// GNU time, which reports the child's peak resident memory.
fn gnu_time() -> Option<PathBuf> {
    let time = PathBuf::from("/usr/bin/time");
    let works = Command::new(&time).args(["-f", "%M", "true"]).output().is_ok_and(|output| output.status.success());
    works.then_some(time)
}

struct Ran {
    code: Option<i32>,
    output: String,
    seconds: f64,
    peak_rss_kib: Option<u64>,
}

fn run(case: &Case, folder: &Path, time: Option<&Path>, limit: Duration) -> Ran {
    let rss_file = folder.join(".peak-rss");
    let mut command = match time {
        Some(time) => {
            let mut command = Command::new(time);
            command.arg("-f").arg("%M").arg("-o").arg(&rss_file).arg(env!("CARGO_BIN_EXE_sprig"));
            command
        }
        None => Command::new(env!("CARGO_BIN_EXE_sprig")),
    };
    command.args(&case.args).current_dir(folder).stdin(Stdio::null());
    command.stdout(Stdio::from(std::fs::File::create(folder.join(".stdout")).expect("stdout")));
    command.stderr(Stdio::from(std::fs::File::create(folder.join(".stderr")).expect("stderr")));
    let start = Instant::now();
    let mut child = command.spawn().expect("run sprig");
    let status = loop {
        if let Some(status) = child.try_wait().expect("wait") {
            break Some(status);
        }
        if start.elapsed() > limit {
            child.kill().expect("kill");
            child.wait().expect("reap");
            break None;
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    let seconds = start.elapsed().as_secs_f64();
    let read = |name: &str| std::fs::read_to_string(folder.join(name)).unwrap_or_default();
    let output = format!("{}{}", read(".stdout"), read(".stderr"));
    // GNU time prints "Command exited with non-zero status N" before the figure.
    let peak_rss_kib = read(".peak-rss").lines().filter_map(|line| line.trim().parse().ok()).next_back();
    Ran { code: status.and_then(|status| status.code()), output, seconds, peak_rss_kib }
}

#[test]
fn every_bad_input_is_refused_as_its_case_says_without_panic_hang_or_runaway_memory() {
    let corpus = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/bad-inputs");
    let time = gnu_time();
    if time.is_none() {
        assert!(
            std::env::var_os("SPRIG_REQUIRE_PEER_TOOLS").is_none(),
            "GNU time is not installed but SPRIG_REQUIRE_PEER_TOOLS is set (apt-get install time)"
        );
        eprintln!("SKIPPED: peak memory is not measured: GNU time is not installed (apt-get install time)");
    }
    let mut names: Vec<PathBuf> = std::fs::read_dir(&corpus)
        .expect("tests/bad-inputs")
        .map(|entry| entry.expect("entry").path())
        .filter(|path| path.join("case.toml").is_file())
        .collect();
    names.sort();
    assert!(names.len() >= 20, "the corpus has {} cases", names.len());
    let scratch = tempfile::tempdir().expect("scratch");
    let outside = scratch.path().join("outside.txt");
    std::fs::write(&outside, "root:x:0:0:outside the project\n").expect("outside file");
    let mut failures = Vec::new();
    let mut table = Vec::new();
    for source in &names {
        let name = source.file_name().expect("name").to_string_lossy().into_owned();
        let text = std::fs::read_to_string(source.join("case.toml")).expect("case.toml");
        let case: Case = toml::from_str(&text).unwrap_or_else(|error| panic!("{name}/case.toml: {error}"));
        let folder = scratch.path().join(&name);
        copy_tree(source, &folder);
        std::fs::remove_file(folder.join("case.toml")).expect("case file");
        for generate in &case.generate {
            generate.write(&folder);
        }
        for link in &case.links {
            let target = link.target.replace("{outside}", &outside.to_string_lossy());
            let path = folder.join(&link.path);
            std::fs::create_dir_all(path.parent().expect("parent")).expect("folder");
            let _ = std::fs::remove_file(&path);
            std::os::unix::fs::symlink(target, &path).expect("link");
        }
        let limit = Duration::from_secs_f64(case.seconds.unwrap_or(DEFAULT_SECONDS));
        let ran = run(&case, &folder, time.as_deref(), limit);
        let max_rss_mib = case.max_rss_mib.unwrap_or(DEFAULT_MAX_RSS_MIB);
        let mut problems = Vec::new();
        match ran.code {
            None => problems.push(format!("did not finish within {limit:?} (or was killed by a signal)")),
            Some(code @ (101 | 134)) => problems.push(format!("crashed with exit code {code}")),
            Some(code) if code != case.exit => problems.push(format!("exit code {code}, expected {}", case.exit)),
            Some(_) => {}
        }
        for message in &case.messages {
            if !ran.output.contains(message.as_str()) {
                problems.push(format!("does not say {message:?}"));
            }
        }
        if ran.output.contains("panicked") {
            problems.push("panicked".into());
        }
        if let Some(kib) = ran.peak_rss_kib
            && kib > max_rss_mib * 1024
        {
            problems.push(format!("peak memory {} MiB, over its bound of {max_rss_mib} MiB", kib / 1024));
        }
        for path in &case.absent {
            if folder.join(path).symlink_metadata().is_ok() {
                problems.push(format!("left {path}"));
            }
        }
        for path in &case.present {
            if folder.join(path).symlink_metadata().is_err() {
                problems.push(format!("removed {path}"));
            }
        }
        table.push(format!(
            "{name:<40} {:<28} exit {:>4} {:>7.2} s {:>7} MiB",
            case.class,
            ran.code.map_or("-".into(), |code| code.to_string()),
            ran.seconds,
            ran.peak_rss_kib.map_or("-".into(), |kib| (kib / 1024).to_string())
        ));
        if !problems.is_empty() {
            failures.push(format!("{name} ({}): {}\n--- output:\n{}", case.class, problems.join("; "), ran.output));
        }
    }
    eprintln!("{}", table.join("\n"));
    assert!(failures.is_empty(), "{} of {} cases failed:\n{}", failures.len(), names.len(), failures.join("\n"));
}
