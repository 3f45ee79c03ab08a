//! `sprig preview --watch`: editing a part's trace advances `status.json`'s generation with the
//! part rebuilt and its new overlay image in the gallery; a trace that breaks keeps the last good
//! image and shows the error. Waits are bounded polls; nothing is timed.

mod preview_support;

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use preview_support::{arc_part, garden, preview, write_trace};

/// Kills the watcher when the test ends, passing or not.
struct Watcher(Child);

impl Drop for Watcher {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn status(folder: &Path) -> Option<serde_json::Value> {
    serde_json::from_slice(&std::fs::read(folder.join("status.json")).ok()?).ok()
}

/// Polls until `done` holds for the status (at most two minutes, for a loaded CI machine).
fn wait_for(folder: &Path, what: &str, done: impl Fn(&serde_json::Value) -> bool) -> serde_json::Value {
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        if let Some(status) = status(folder)
            && done(&status)
        {
            return status;
        }
        assert!(Instant::now() < deadline, "gave up waiting for {what}; last status: {:?}", status(folder));
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn names(status: &serde_json::Value, key: &str) -> Vec<String> {
    status[key]
        .as_array()
        .map(|list| list.iter().filter_map(|v| v.as_str().map(str::to_owned)).collect())
        .unwrap_or_default()
}

#[test]
fn editing_a_trace_advances_the_generation_with_the_new_image_and_a_broken_one_keeps_the_last_good() {
    let project = garden(false);
    let out = project.root().join("gallery");
    let child = preview(&project, &["bush", "--watch", "-o"])
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start the watcher");
    let mut watcher = Watcher(child);
    let stderr = watcher.0.stderr.take().expect("stderr");
    let (lines, heard) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = lines.send(line);
        }
    });
    // The watcher is listening once it says so (after the first refresh).
    let deadline = Instant::now() + Duration::from_secs(120);
    let mut said = Vec::new();
    while !said.iter().any(|line: &String| line.contains("watching")) {
        let left = deadline.saturating_duration_since(Instant::now());
        match heard.recv_timeout(left) {
            Ok(line) => said.push(line),
            Err(_) => panic!("the watcher never started:\n{}", said.join("\n")),
        }
    }
    let first = status(&out).expect("a status after the first refresh");
    let generation = first["generation"].as_u64().expect("generation");
    assert!(std::fs::read_to_string(out.join("index.html")).expect("page").contains("status.js"));
    let image = out.join("parts/leaf.trace.png");
    let before = std::fs::read(&image).expect("the leaf's overlay");

    // A new painting and trace of the leaf: more bent.
    arc_part(&project, "leaf", 0.8, 40.0);
    let after_edit = wait_for(&out, "the leaf to be redrawn", |status| {
        status["generation"].as_u64() > Some(generation)
            && names(status, "refreshed").contains(&"plant-part:leaf".into())
            && names(status, "pending").is_empty()
    });
    assert!(names(&after_edit, "rebuilt").contains(&"plant-part:leaf".to_owned()), "{after_edit}");
    assert!(
        !names(&after_edit, "refreshed").contains(&"plant-part:twig".to_owned()),
        "only what changed: {after_edit}"
    );
    let good = std::fs::read(&image).expect("the new overlay");
    assert_ne!(good, before, "the overlay shows the new trace");
    assert_eq!(good, std::fs::read(project.out("parts/leaf.preview.png")).expect("built overlay"));
    let page = std::fs::read_to_string(out.join("index.html")).expect("page");
    assert!(page.contains(&format!("window.sprigGeneration = {};", after_edit["generation"])), "the page is as new");

    // A trace the tracer refuses: the card turns red and keeps the last good image.
    let reached = after_edit["generation"].as_u64().expect("generation");
    write_trace(&project, "leaf", &[]);
    let failed = wait_for(&out, "the leaf to fail", |status| {
        status["generation"].as_u64() > Some(reached) && names(status, "failed").contains(&"plant-part:leaf".into())
    });
    assert!(failed["error"].is_null(), "a failing part is not a failed refresh: {failed}");
    assert_eq!(std::fs::read(&image).expect("overlay"), good, "the last good image stays");
    let page = std::fs::read_to_string(out.join("index.html")).expect("page");
    let card = &page[page.find("id=\"part-leaf\"").expect("leaf card")..];
    let card = &card[..card.find("</article>").expect("end")];
    assert!(card.contains("build failed") && card.contains("last good build"), "{card}");
}
