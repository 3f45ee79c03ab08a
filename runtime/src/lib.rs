//! `sprig-runtime`: reads only what the sprig pipeline wrote into `build-out/` and simulates it.
//!
//! [`format`] is the one definition of every file the pipeline writes; the `sprig` CLI serialises
//! these same types, so writer and reader cannot drift apart. Loading (the only fallible part) lives
//! in [`load`]; everything else is pure: [`sim`] holds the subsystems, [`world`] steps them, and
//! [`check`] runs a scene and its extreme cases and reports what holds.

pub mod check;
pub mod format;
pub mod load;
pub mod sim;
pub mod world;
