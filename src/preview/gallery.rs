//! `DIR/index.html`: every card with its images, numbers, warnings and links, in plain HTML and CSS
//! that opens from disk with no network. Under `--watch` the page polls `status.js` (a script tag
//! re-inserted every half second: browsers let a `file://` page load scripts beside it, not fetch
//! JSON) and reloads itself when the generation changes.
//!
//! The page records its own problems in the DOM (`#page-problems`: script errors and images that
//! failed to load; `#image-check`: how many images decoded), so a headless browser's `--dump-dom`
//! can read them.

use std::fmt::Write;

use super::cards::{Card, Health};
use super::catalog::ItemKind;
use super::status::Status;

/// Escapes text for HTML content and attribute values.
pub fn escape(text: &str) -> String {
    let mut escaped = String::with_capacity(text.len());
    for character in text.chars() {
        match character {
            '&' => escaped.push_str("&amp;"),
            '<' => escaped.push_str("&lt;"),
            '>' => escaped.push_str("&gt;"),
            '"' => escaped.push_str("&quot;"),
            '\'' => escaped.push_str("&#39;"),
            _ => escaped.push(character),
        }
    }
    escaped
}

/// The `id` of a card's element: `plant-fern`, `part-fern-stem`, `scene-valley`.
pub fn card_anchor(card: &Card) -> String {
    format!("{}-{}", card.kind.label(), card.name)
}

const STYLE: &str = r#"
:root { color-scheme: light dark; --bad: #c62828; --ok: #2e7d32; --warn: #b26a00; }
body { font: 15px/1.4 system-ui, sans-serif; margin: 0 1.5rem 2rem; }
header { position: sticky; top: 0; background: Canvas; padding: .6rem 0; border-bottom: 1px solid #8884; z-index: 1; }
header h1 { font-size: 1.2rem; margin: 0; display: inline; }
header .meta { color: GrayText; margin-left: 1rem; }
.banner { background: var(--bad); color: #fff; padding: .5rem .8rem; margin: .6rem 0; border-radius: 4px; white-space: pre-wrap; }
h2.section { font-size: 1rem; text-transform: uppercase; letter-spacing: .08em; color: GrayText; margin-top: 1.5rem; }
.cards { display: grid; grid-template-columns: repeat(auto-fill, minmax(22rem, 1fr)); gap: 1rem; }
.card { border: 1px solid #8886; border-radius: 6px; padding: .8rem; overflow: hidden; }
.card.failed { border: 2px solid var(--bad); background: color-mix(in srgb, var(--bad) 10%, Canvas); }
.card h3 { margin: 0 0 .4rem; font-size: 1.05rem; }
.card .kind { font-size: .75rem; text-transform: uppercase; color: GrayText; margin-right: .4rem; }
.card .where { font-size: .75rem; color: GrayText; }
.error { color: var(--bad); white-space: pre-wrap; font: 13px/1.3 ui-monospace, monospace; margin: .4rem 0; }
figure { margin: .5rem 0; }
figure img { max-width: 100%; height: auto; image-rendering: auto; background: repeating-conic-gradient(#8882 0 25%, transparent 0 50%) 0 0 / 16px 16px; }
figcaption { font-size: .8rem; color: GrayText; }
dl.numbers { display: grid; grid-template-columns: max-content 1fr; gap: .1rem .8rem; margin: .4rem 0; }
dl.numbers dt { color: GrayText; } dl.numbers dd { margin: 0; font-variant-numeric: tabular-nums; }
.verdict { font-weight: 600; margin: .4rem 0; }
.verdict.pass { color: var(--ok); } .verdict.fail { color: var(--bad); }
ul.warnings { color: var(--warn); padding-left: 1.2rem; margin: .4rem 0; font-size: .9rem; }
ul.failing { color: var(--bad); padding-left: 1.2rem; margin: .2rem 0; font-size: .9rem; }
ul.links { list-style: none; padding: 0; margin: .4rem 0 0; display: flex; flex-wrap: wrap; gap: .2rem .8rem; font-size: .85rem; }
"#;

/// Records script errors and images that fail, so that tests (and people) can see them.
const PROBLEMS_SCRIPT: &str = r#"
window.sprigProblems = [];
function sprigProblem(text) {
  window.sprigProblems.push(text);
  var list = document.getElementById('page-problems');
  if (list) { var item = document.createElement('li'); item.textContent = text; list.appendChild(item); }
}
window.addEventListener('error', function (event) {
  var target = event.target;
  if (target && target.tagName === 'IMG') { sprigProblem('image failed to load: ' + target.getAttribute('src')); }
  else { sprigProblem('script error: ' + event.message); }
}, true);
window.addEventListener('load', function () {
  var images = document.images, decoded = 0;
  for (var i = 0; i < images.length; i++) {
    if (images[i].complete && images[i].naturalWidth > 0) { decoded++; }
    else { sprigProblem('image not decoded: ' + images[i].getAttribute('src')); }
  }
  var check = document.getElementById('image-check');
  check.setAttribute('data-total', String(images.length));
  check.setAttribute('data-decoded', String(decoded));
  check.setAttribute('data-done', 'true');
});
"#;

/// Polls `status.js` and reloads the page when the generation moves.
const WATCH_SCRIPT: &str = r#"
function sprigStatus(status) {
  if (status.generation !== window.sprigGeneration) { location.reload(); }
}
setInterval(function () {
  var old = document.getElementById('status-poll');
  if (old) { old.remove(); }
  var script = document.createElement('script');
  script.id = 'status-poll';
  script.src = 'status.js?t=' + Date.now();
  script.onerror = function () {};
  document.head.appendChild(script);
}, 500);
"#;

/// The whole page.
pub fn render_page(cards: &[Card], status: &Status, watching: bool) -> String {
    let mut page = String::new();
    let _ = write!(
        page,
        "<!doctype html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>sprig preview</title>\n\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n<style>{STYLE}</style>\n\
         <script>window.sprigGeneration = {};{PROBLEMS_SCRIPT}</script>\n",
        status.generation
    );
    if watching {
        let _ = writeln!(page, "<script>{WATCH_SCRIPT}</script>");
    }
    page.push_str("</head>\n<body>\n<header>\n<h1>sprig preview</h1>");
    let failed = cards.iter().filter(|card| matches!(card.health, Health::Failed { .. })).count();
    let _ = writeln!(
        page,
        "<span class=\"meta\" id=\"generation\" data-generation=\"{}\">generation {} &middot; {} &middot; {} card(s), {failed} failed{}</span>",
        status.generation,
        status.generation,
        escape(&status.time),
        cards.len(),
        if watching { " &middot; watching assets-src/" } else { "" }
    );
    if let Some(error) = &status.error {
        let _ = writeln!(
            page,
            "<div class=\"banner\" id=\"refresh-error\">The last refresh failed; the images below are the last good ones.\n{}</div>",
            escape(error)
        );
    }
    page.push_str(
        "<ul id=\"page-problems\" class=\"error\"></ul><div id=\"image-check\" hidden></div>\n</header>\n<main>\n",
    );
    for (kind, title) in [(ItemKind::Scene, "Scenes"), (ItemKind::Plant, "Plants"), (ItemKind::Part, "Parts")] {
        let of_kind: Vec<&Card> = cards.iter().filter(|card| card.kind == kind).collect();
        if of_kind.is_empty() {
            continue;
        }
        let _ = writeln!(page, "<h2 class=\"section\">{title}</h2>\n<div class=\"cards\">");
        for card in of_kind {
            render_card(&mut page, card);
        }
        page.push_str("</div>\n");
    }
    page.push_str("</main>\n</body>\n</html>\n");
    page
}

fn render_card(page: &mut String, card: &Card) {
    let failed = matches!(card.health, Health::Failed { .. });
    let _ = writeln!(
        page,
        "<article class=\"card {}{}\" id=\"{}\" data-kind=\"{}\" data-name=\"{}\">",
        card.kind.label(),
        if failed { " failed" } else { "" },
        escape(&card_anchor(card)),
        card.kind.label(),
        escape(&card.name)
    );
    let _ = writeln!(
        page,
        "<h3><span class=\"kind\">{}</span>{}</h3><div class=\"where\">{}</div>",
        card.kind.label(),
        escape(&card.name),
        escape(&card.location)
    );
    if let Health::Failed { node, error } = &card.health {
        let _ = writeln!(
            page,
            "<p class=\"error\" data-failed-node=\"{}\"><strong>build failed</strong> ({}): {}</p>",
            escape(node),
            escape(node),
            escape(error)
        );
        if !card.pictures.is_empty() {
            page.push_str("<p class=\"where\">The images are from the last good build.</p>\n");
        }
    }
    if let Some(verdict) = &card.verdict {
        let (class, word) = if verdict.passed { ("pass", "check passed") } else { ("fail", "check FAILED") };
        let _ = write!(page, "<p class=\"verdict {class}\">{word}");
        if verdict.seconds_simulated > 0.0 {
            let _ = write!(page, " <span class=\"where\">({} s simulated)</span>", verdict.seconds_simulated);
        }
        page.push_str("</p>\n");
        if !verdict.failing.is_empty() {
            page.push_str("<ul class=\"failing\">");
            for metric in &verdict.failing {
                let _ = write!(page, "<li>{}</li>", escape(metric));
            }
            page.push_str("</ul>\n");
        }
        if let Some(tightest) = &verdict.tightest {
            let _ = writeln!(page, "<p class=\"where\">least margin: {}</p>", escape(tightest));
        }
    }
    for picture in &card.pictures {
        let file = escape(&picture.file);
        let _ = writeln!(
            page,
            "<figure><a href=\"{file}\"><img src=\"{file}?v={}\" width=\"{}\" height=\"{}\" alt=\"{}\"></a>\
             <figcaption>{}{}</figcaption></figure>",
            escape(&picture.version),
            picture.width,
            picture.height,
            escape(&format!("{}: {}", card.name, picture.label)),
            escape(&picture.label),
            if picture.animated { " (animated)" } else { "" }
        );
    }
    if !card.numbers.is_empty() {
        page.push_str("<dl class=\"numbers\">");
        for (label, value) in &card.numbers {
            let _ = write!(page, "<dt>{}</dt><dd>{}</dd>", escape(label), escape(value));
        }
        page.push_str("</dl>\n");
    }
    if !card.warnings.is_empty() {
        page.push_str("<ul class=\"warnings\">");
        for warning in &card.warnings {
            let _ = write!(page, "<li>{}</li>", escape(warning));
        }
        page.push_str("</ul>\n");
    }
    if !card.links.is_empty() {
        page.push_str("<ul class=\"links\">");
        for link in &card.links {
            let _ = write!(page, "<li><a href=\"{}\">{}</a></li>", escape(&link.href), escape(&link.label));
        }
        page.push_str("</ul>\n");
    }
    page.push_str("</article>\n");
}
