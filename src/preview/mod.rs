//! `sprig preview`: what the game will show, for artists. The renderer (`render`) draws plants and
//! scenes from what the graph built; the rest turns that into a gallery page that refreshes itself
//! under `--watch` (docs/preview.md).
//!
//! - `catalog`: the project's plants, parts and scenes, from the graph; name resolution.
//! - `build`: bringing their outputs up to date through the graph, in process; failures by node.
//! - `cards`: one card per item (pictures, numbers, warnings, links, the check verdict).
//! - `visuals`: the renderer's pictures on the cards.
//! - `gallery`: `index.html`; `status`: `status.json` / `status.js`.
//! - `session`: a refresh (only changed cards redone); `watch`: the file watcher loop.

pub mod build;
pub mod cards;
pub mod catalog;
pub mod gallery;
pub mod render;
pub mod session;
pub mod status;
pub mod visuals;
pub mod watch;
