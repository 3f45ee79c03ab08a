//! The gallery in a real browser: Debian's headless Chromium (which `.ci/run` installs) loads
//! `index.html` from disk; every image must decode (natural width > 0) and the page must record
//! no script or image error (it writes them into its own DOM, which `--dump-dom` returns). A
//! screenshot is kept under target/test-artefacts/preview_browser/. Without Chromium the test
//! says SKIPPED, unless SPRIG_REQUIRE_PEER_TOOLS is set.

mod preview_support;

use std::path::{Path, PathBuf};
use std::process::Command;

use preview_support::{artefact_folder, garden, preview, text};

fn chromium() -> Option<PathBuf> {
    ["/usr/bin/chromium", "/usr/bin/chromium-browser"].iter().map(PathBuf::from).find(|path| path.is_file())
}

fn headless(browser: &Path, profile: &Path) -> Command {
    let mut command = Command::new(browser);
    command.args([
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--no-first-run",
        "--hide-scrollbars",
        "--virtual-time-budget=10000",
    ]);
    command.arg(format!("--user-data-dir={}", profile.display()));
    command
}

/// The value of `attribute` on the element with `id` in a dumped DOM.
fn attribute(dom: &str, id: &str, attribute: &str) -> Option<String> {
    let start = dom.find(&format!("id=\"{id}\""))?;
    let tag_start = dom[..start].rfind('<')?;
    let tag = &dom[tag_start..tag_start + dom[tag_start..].find('>')?];
    let at = tag.find(&format!("{attribute}=\""))? + attribute.len() + 2;
    Some(tag[at..at + tag[at..].find('"')?].to_owned())
}

#[test]
fn chromium_loads_the_gallery_decodes_every_image_and_reports_no_errors() {
    let Some(browser) = chromium() else {
        assert!(
            std::env::var_os("SPRIG_REQUIRE_PEER_TOOLS").is_none(),
            "chromium is not installed but SPRIG_REQUIRE_PEER_TOOLS is set"
        );
        eprintln!(
            "SKIPPED: chromium is not installed, so the gallery was NOT loaded in a browser; `apt-get install chromium`"
        );
        return;
    };
    let project = garden(true);
    let out = project.root().join("gallery");
    let run = preview(&project, &["-o"]).arg(&out).output().expect("run");
    assert_eq!(run.status.code(), Some(1), "the broken part fails the run:\n{}", text(&run));
    let page = std::fs::read_to_string(out.join("index.html")).expect("page");
    let images = page.matches("<img ").count();
    // Two trace overlays, the plant's still and animation, the scene's animation and terrain zooms.
    assert_eq!(images, 6, "{page}");
    for animation in ["plants/bush.animation.png", "scenes/garden.animation.png"] {
        assert!(page.contains(&format!("src=\"{animation}?v=")), "{animation}");
    }
    let url = format!("file://{}", std::fs::canonicalize(out.join("index.html")).expect("page path").display());
    let profile = tempfile::tempdir().expect("profile");

    let dump = headless(&browser, profile.path()).arg("--dump-dom").arg(&url).output().expect("run chromium");
    let dom = String::from_utf8_lossy(&dump.stdout);
    assert!(dump.status.success() && dom.contains("sprig preview"), "chromium failed:\n{}", text(&dump));
    assert_eq!(attribute(&dom, "image-check", "data-done").as_deref(), Some("true"), "the load handler ran:\n{dom}");
    assert_eq!(attribute(&dom, "image-check", "data-total"), Some(images.to_string()));
    assert_eq!(attribute(&dom, "image-check", "data-decoded"), Some(images.to_string()), "every image decoded");
    let problems_start = dom.find("id=\"page-problems\"").expect("problem list");
    let problems = &dom[problems_start..problems_start + dom[problems_start..].find("</ul>").expect("end")];
    assert!(!problems.contains("<li>"), "the page recorded problems: {problems}");
    assert!(dom.contains("class=\"card part failed\""), "the red card is there");

    let artefacts = artefact_folder("preview_browser");
    let screenshot = artefacts.join("gallery.png");
    let _ = std::fs::remove_file(&screenshot);
    let shot = headless(&browser, profile.path())
        .arg("--window-size=1280,1600")
        .arg(format!("--screenshot={}", screenshot.display()))
        .arg(&url)
        .output()
        .expect("run chromium");
    assert!(shot.status.success(), "{}", text(&shot));
    let decoded = image::open(&screenshot).expect("the screenshot is an image");
    assert_eq!((decoded.width(), decoded.height()), (1280, 1600));
    eprintln!("screenshot: {}", screenshot.display());
}
