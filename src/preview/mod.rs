//! `sprig preview`: what the game will show, rendered as stills and animations for artists.

pub mod render;
