//! The simulation: every subsystem a scene can use, each pure (state in, state out) and unable to
//! fail once built.

pub mod cases;
pub mod field;
pub mod grid;
pub mod particles;
pub mod picking;
pub mod query;
pub mod rng;
pub mod silk;
