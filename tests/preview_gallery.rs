//! `sprig preview` on a small synthetic project: a card for every plant, part and scene with the
//! numbers the build wrote (read back independently here), links that resolve to files, a red
//! card with the tracer's error for a broken part while everything else still renders, and clear
//! errors for bad input.

mod preview_support;

use std::path::Path;

use preview_support::{garden, preview, references, text};
use sprig::trace::TraceReport;

fn page(folder: &Path) -> String {
    std::fs::read_to_string(folder.join("index.html")).expect("index.html")
}

/// The HTML of one card, from its opening tag to its end.
fn card<'a>(page: &'a str, anchor: &str) -> &'a str {
    let start = page.find(&format!("id=\"{anchor}\"")).unwrap_or_else(|| panic!("no card {anchor} in\n{page}"));
    let start = page[..start].rfind("<article").expect("article start");
    let end = start + page[start..].find("</article>").expect("article end");
    &page[start..end]
}

fn report(project: &preview_support::Project, part: &str) -> TraceReport {
    let bytes = std::fs::read(project.out(&format!("parts/{part}.report.json"))).expect("report");
    serde_json::from_slice(&bytes).expect("a trace report")
}

#[test]
fn every_plant_part_and_scene_has_a_card_with_its_numbers_and_links_that_resolve() {
    let project = garden(false);
    let out = project.root().join("gallery");
    let run = preview(&project, &["-o"]).arg(&out).output().expect("run");
    assert!(run.status.success(), "{}", text(&run));
    let page = page(&out);
    let articles = page.matches("<article").count();
    assert_eq!(articles, 4, "scene, plant and two parts");
    for part in ["twig", "leaf"] {
        let card = card(&page, &format!("part-{part}"));
        assert!(!card.contains("failed"), "{card}");
        let report = report(&project, part);
        let segments: usize = report.branches.iter().map(|branch| branch.segments).sum();
        assert!(card.contains(&format!("<dt>segments</dt><dd>{segments}</dd>")), "{card}");
        assert!(card.contains(&format!("<dd>{:.1} dB</dd>", report.reskin_psnr_db)), "{card}");
        // The overlay is the graph's own preview image, copied byte for byte.
        let built = std::fs::read(project.out(&format!("parts/{part}.preview.png"))).expect("built overlay");
        let shown = std::fs::read(out.join(format!("parts/{part}.trace.png"))).expect("shown overlay");
        assert_eq!(built, shown);
        assert!(card.contains(&format!("src=\"parts/{part}.trace.png?v=")), "{card}");
    }
    let scene = card(&page, "scene-garden");
    let check = std::process::Command::new(env!("CARGO_BIN_EXE_sprig"))
        .args(["check", "--scene", "garden", "--build-out"])
        .arg(project.root().join("build-out"))
        .output()
        .expect("check");
    let verdict = if check.status.success() { "check passed" } else { "check FAILED" };
    assert!(scene.contains(verdict), "`sprig check` says {verdict}:\n{scene}");
    assert!(card(&page, "plant-bush").contains("<dt>part instances</dt><dd>2</dd>"));
    // Every image and link on the page is a file, relative to the page.
    let refs = references(&page);
    assert!(refs.iter().any(|r| r.ends_with("parts/twig.segments.json")), "{refs:?}");
    for reference in &refs {
        assert!(out.join(reference).is_file(), "{reference} does not resolve from {}", out.display());
    }
    let status: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("status.json")).expect("status")).expect("json");
    assert_eq!(status["generation"], 1);
    assert_eq!(status["failed"].as_array().map(Vec::len), Some(0));
    // A second run builds nothing and redraws into the same files.
    let again = preview(&project, &["-o"]).arg(&out).output().expect("run");
    assert!(again.status.success(), "{}", text(&again));
    assert!(text(&again).contains("rebuilt nothing"), "{}", text(&again));
}

#[test]
fn a_part_that_fails_to_trace_is_a_red_card_with_its_error_and_the_rest_still_renders() {
    let project = garden(true);
    let out = project.root().join("gallery");
    let run = preview(&project, &["-o"]).arg(&out).output().expect("run");
    assert_eq!(run.status.code(), Some(1), "{}", text(&run));
    assert!(text(&run).contains("plant-part:snag"), "{}", text(&run));
    let page = page(&out);
    let snag = card(&page, "part-snag");
    assert!(snag.contains("class=\"card part failed\""), "{snag}");
    assert!(snag.contains("data-failed-node=\"plant-part:snag\""), "{snag}");
    // The error is the tracer's, as `sprig build` reports it.
    let build = project.sprig(&["build", "--asset", "snag"]);
    let failure = build.stderr();
    let message = failure.lines().find(|line| line.contains("plant-part:snag")).expect("the build's error line");
    let cause = message.rsplit(": ").next().expect("cause");
    assert!(snag.contains(&sprig::preview::gallery::escape(cause)), "{cause:?} not in {snag}");
    let weed = card(&page, "plant-weed");
    assert!(weed.contains("failed") && weed.contains("needs plant-part:snag"), "{weed}");
    for healthy in ["part-twig", "part-leaf", "plant-bush", "scene-garden"] {
        let card = card(&page, healthy);
        assert!(!card.contains("class=\"card part failed\"") && !card.contains(" failed\""), "{card}");
    }
    assert!(card(&page, "part-twig").contains("<img"), "the good part keeps its image");
}

#[test]
fn unknown_names_list_what_exists() {
    let project = garden(false);
    let out = project.root().join("gallery");
    let run = preview(&project, &["fern", "-o"]).arg(&out).output().expect("run");
    assert_eq!(run.status.code(), Some(2), "{}", text(&run));
    let said = text(&run);
    assert!(said.contains("\"fern\" is neither a plant nor a scene"), "{said}");
    assert!(said.contains("the plants are: bush") && said.contains("the scenes are: garden"), "{said}");
    assert!(!out.join("index.html").exists());
}

#[test]
fn an_output_folder_that_is_a_file_or_cannot_be_made_is_refused_before_any_work() {
    let project = garden(false);
    let file = project.root().join("gallery.txt");
    std::fs::write(&file, b"not a folder").expect("write");
    let run = preview(&project, &["-o"]).arg(&file).output().expect("run");
    assert_eq!(run.status.code(), Some(2), "{}", text(&run));
    assert!(text(&run).contains("the output folder is a file"), "{}", text(&run));
    let below = file.join("inside");
    let run = preview(&project, &["-o"]).arg(&below).output().expect("run");
    assert_eq!(run.status.code(), Some(2), "{}", text(&run));
    assert!(text(&run).contains("cannot create the output folder"), "{}", text(&run));
    assert!(!project.root().join("build-out").exists(), "nothing was built");
}

#[test]
fn no_build_names_what_is_stale_instead_of_building() {
    let project = garden(false);
    let out = project.root().join("gallery");
    let run = preview(&project, &["bush", "--no-build", "-o"]).arg(&out).output().expect("run");
    assert_eq!(run.status.code(), Some(2), "{}", text(&run));
    let said = text(&run);
    assert!(said.contains("stale: plant-part:twig") && said.contains("--no-build"), "{said}");
    assert!(!project.root().join("build-out/parts/twig.segments.json").exists());
    // Once built, --no-build previews without building.
    project.ok(&["build"]);
    let run = preview(&project, &["bush", "--no-build", "-o"]).arg(&out).output().expect("run");
    assert!(run.status.success(), "{}", text(&run));
    assert_eq!(page(&out).matches("<article").count(), 3, "bush and its two parts");
}

#[test]
fn a_scene_that_fails_its_check_shows_the_failing_metrics_and_the_run_exits_1() {
    let project = garden(false);
    // The bush rooted 20 texels inside the ground: its joints stay in the terrain.
    let manifest = std::fs::read_to_string(project.source("sprig.toml")).expect("manifest");
    let buried = "\n[scene.buried]\nterrain = { field = \"ground\" }\nplants = [{ plant = \"bush\", position = [48.0, 60.0] }]\n";
    project.write("sprig.toml", format!("{manifest}{buried}").as_bytes());
    let out = project.root().join("gallery");
    let run = preview(&project, &["garden", "buried", "-o"]).arg(&out).output().expect("run");
    assert_eq!(run.status.code(), Some(1), "{}", text(&run));
    assert!(text(&run).contains("1 scene(s) failed `sprig check`"), "{}", text(&run));
    let page = page(&out);
    let failing = card(&page, "scene-buried");
    assert!(failing.contains("check FAILED") && failing.contains("run.max_joint_depth"), "{failing}");
    assert!(card(&page, "scene-garden").contains("check passed"));
}
