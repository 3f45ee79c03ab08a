//! sprig: an offline asset build pipeline for 2D games full of plants.
//!
//! The library holds every stage as pure functions (data in, data out) plus the few modules that do
//! IO; the `sprig` binary is a thin layer over it. See ARCHITECTURE.md for the map.

pub mod cli;
pub mod commands;
pub mod dds;
pub mod error;
pub mod fsio;
pub mod graph;
pub mod huge_pages;
pub mod image_io;
pub mod mask;
pub mod pfm;
pub mod preview;
pub mod report;
pub mod sdf;
pub mod trace;
