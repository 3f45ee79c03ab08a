//! `sprig-runtime`: reads only what the sprig pipeline wrote into `build-out/` and simulates it.
//!
//! [`format`](mod@format) is the one definition of every file the pipeline writes; the `sprig` CLI
//! serialises these same types, so writer and reader cannot drift apart. Each module uses only
//! those before it: [`sim`] holds the subsystems, built from the format's types; [`load`] reads the
//! files and validates them; [`world`] builds a scene's subsystems and steps them; [`check`] runs a
//! scene and its extreme cases and reports what holds.
//!
//! Construction validates: the loader, and the constructors of the subsystems, return an error
//! naming what is wrong. A step cannot fail.

pub mod check;
pub mod format;
pub mod load;
pub mod sim;
pub mod world;
