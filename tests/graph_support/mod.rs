//! Shared by the graph's integration tests: a small project in a temporary folder, the real
//! `sprig` binary run on it, and snapshots of `build-out/` to compare builds byte for byte.

#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// An 8-bit grayscale TGA (top-left origin) of a disc: inside 255, outside 0.
pub fn disc_tga(width: u16, height: u16, centre: (f32, f32), radius: f32) -> Vec<u8> {
    let mut bytes = vec![0, 0, 3, 0, 0, 0, 0, 0, 0, 0, 0, 0];
    bytes.extend_from_slice(&width.to_le_bytes());
    bytes.extend_from_slice(&height.to_le_bytes());
    bytes.extend_from_slice(&[8, 0x20]);
    for y in 0..height {
        for x in 0..width {
            let (dx, dy) = (f32::from(x) + 0.5 - centre.0, f32::from(y) + 0.5 - centre.1);
            bytes.push(if dx * dx + dy * dy <= radius * radius { 255 } else { 0 });
        }
    }
    bytes
}

/// The sample project of these tests: two scenes with a terrain each, an asset no scene uses, and
/// a chain of two copies.
pub const MANIFEST: &str = r#"# Test project.
[defaults.sdf]
formats = ["tga", "dds", "r32f.dds"]

[sdf.hills]
source = "masks/hills.tga"

[sdf.rocks]
source = "masks/rocks.tga"
spread = 4

[sdf.spare]
source = "masks/spare.tga"

[copy.notes-raw]
source = "notes.txt"

[copy.notes]
from = "notes-raw"

[scene.valley]
terrain = { field = "hills", texel-size = 2.0 }

[scene.cave]
gravity = [0.0, 4.0]
terrain = { field = "rocks" }
"#;

pub struct Project {
    pub folder: tempfile::TempDir,
}

impl Project {
    /// The sample project.
    pub fn sample() -> Self {
        let project = Self::empty();
        project.write("sprig.toml", MANIFEST.as_bytes());
        project.write("masks/hills.tga", &disc_tga(48, 32, (20.3, 14.1), 9.0));
        project.write("masks/rocks.tga", &disc_tga(40, 40, (12.0, 25.5), 7.5));
        project.write("masks/spare.tga", &disc_tga(16, 16, (8.0, 8.0), 4.0));
        project.write("notes.txt", b"notes\n");
        project
    }

    pub fn empty() -> Self {
        let folder = tempfile::tempdir().expect("temp dir");
        std::fs::create_dir_all(folder.path().join("assets-src")).expect("assets-src");
        Self { folder }
    }

    pub fn root(&self) -> &Path {
        self.folder.path()
    }

    pub fn source(&self, relative: &str) -> PathBuf {
        self.root().join("assets-src").join(relative)
    }

    pub fn out(&self, relative: &str) -> PathBuf {
        self.root().join("build-out").join(relative)
    }

    pub fn write(&self, relative: &str, bytes: &[u8]) {
        let path = self.source(relative);
        std::fs::create_dir_all(path.parent().expect("parent")).expect("folders");
        std::fs::write(path, bytes).expect("write");
    }

    pub fn command(&self, args: &[&str]) -> Command {
        let mut command = Command::new(env!("CARGO_BIN_EXE_sprig"));
        command.arg(args[0]).arg("-C").arg(self.root()).args(&args[1..]);
        command.env_remove("MAKEFLAGS").env_remove("MFLAGS").env_remove("CARGO_MAKEFLAGS");
        command
    }

    /// Runs `sprig ARGS -C PROJECT`.
    pub fn sprig(&self, args: &[&str]) -> Run {
        Run(self.command(args).output().expect("run sprig"))
    }

    /// Runs and insists on exit code 0.
    pub fn ok(&self, args: &[&str]) -> Run {
        let run = self.sprig(args);
        assert_eq!(run.code(), 0, "sprig {args:?} failed:\n{}", run.all());
        run
    }

    /// The nodes a JSON build started.
    pub fn built(&self, args: &[&str]) -> Vec<String> {
        let mut full = args.to_vec();
        full.extend(["--message-format", "json"]);
        let run = self.ok(&full);
        let mut nodes = run
            .events("started")
            .iter()
            .map(|event| event["node"].as_str().expect("node").to_owned())
            .collect::<Vec<_>>();
        nodes.sort();
        nodes
    }

    /// Every file under `build-out/` but sprig's own `.sprig/`, with its bytes.
    pub fn snapshot(&self) -> BTreeMap<String, Vec<u8>> {
        snapshot(&self.root().join("build-out"))
    }

    /// `build-out/` of the sample project edited by `edit`, then built from nothing.
    pub fn clean_sample_build(edit: impl FnOnce(&Project)) -> BTreeMap<String, Vec<u8>> {
        let clean = Self::sample();
        edit(&clean);
        clean.ok(&["build", "--all"]);
        clean.snapshot()
    }

    /// Fails, naming every file that differs, unless `build-out/` holds exactly `expected`.
    pub fn assert_build_out_is(&self, expected: &BTreeMap<String, Vec<u8>>, context: &str) {
        assert_eq!(differences(expected, &self.snapshot()), Vec::<String>::new(), "{context}");
    }

    /// A copy of the whole project (sources and build-out) in a new folder.
    pub fn duplicate(&self) -> Self {
        let copy = Self::empty();
        copy_tree(self.root(), copy.root());
        copy
    }
}

pub fn snapshot(folder: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut files = BTreeMap::new();
    walk(folder, folder, &mut files);
    files
}

fn walk(top: &Path, folder: &Path, files: &mut BTreeMap<String, Vec<u8>>) {
    let Ok(entries) = std::fs::read_dir(folder) else { return };
    for entry in entries {
        let entry = entry.expect("entry");
        let path = entry.path();
        let relative = path.strip_prefix(top).expect("inside").to_string_lossy().replace('\\', "/");
        if relative == ".sprig" {
            continue;
        }
        if entry.file_type().expect("type").is_dir() {
            walk(top, &path, files);
        } else {
            files.insert(relative, std::fs::read(&path).expect("read"));
        }
    }
}

pub fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).expect("folder");
    for entry in std::fs::read_dir(from).expect("list") {
        let entry = entry.expect("entry");
        let target = to.join(entry.file_name());
        if entry.file_type().expect("type").is_dir() {
            copy_tree(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), &target).expect("copy");
        }
    }
}

/// The names of files that differ between two snapshots, for assertion messages.
pub fn differences(a: &BTreeMap<String, Vec<u8>>, b: &BTreeMap<String, Vec<u8>>) -> Vec<String> {
    let mut names: Vec<&String> = a.keys().chain(b.keys()).collect();
    names.sort();
    names.dedup();
    names.into_iter().filter(|name| a.get(*name) != b.get(*name)).cloned().collect()
}

pub struct Run(pub Output);

impl Run {
    pub fn code(&self) -> i32 {
        self.0.status.code().unwrap_or(-1)
    }

    pub fn stdout(&self) -> String {
        String::from_utf8_lossy(&self.0.stdout).into_owned()
    }

    pub fn stderr(&self) -> String {
        String::from_utf8_lossy(&self.0.stderr).into_owned()
    }

    pub fn all(&self) -> String {
        format!("--- stdout\n{}--- stderr\n{}", self.stdout(), self.stderr())
    }

    /// The JSON events of `--message-format json` with this `event` tag.
    pub fn events(&self, kind: &str) -> Vec<serde_json::Value> {
        self.stdout()
            .lines()
            .map(|line| serde_json::from_str::<serde_json::Value>(line).unwrap_or_else(|_| panic!("not JSON: {line}")))
            .filter(|event| event["event"] == kind)
            .collect()
    }
}
