//! The renderer's pictures on each card (until the renderer is merged: none).

use anyhow::Result;

use super::cards::{Card, Folders};
use super::catalog::Item;

/// Milliseconds the renderer spent, by phase.
#[derive(Debug, Default, Clone, Copy)]
pub struct Spent {
    pub simulate_ms: f64,
    pub render_ms: f64,
    pub encode_ms: f64,
}

pub fn draw(_folders: &Folders, _item: &Item, _card: &mut Card) -> Result<Spent> {
    Ok(Spent::default())
}
