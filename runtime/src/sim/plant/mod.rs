//! Plants as chains of rigid segments with relative angles, after Anjyo, Usami and Kurihara, "A
//! Simple Method for Extracting the Natural Beauty of Hair", SIGGRAPH 1992 (docs/techniques.md
//! §3.1-§3.5).
//!
//! Each segment i has a relative angle theta_i to its parent segment and obeys
//! `I theta'' = tau_ext - k (theta - theta_rest) - c theta'`. Segments are solved root to tip,
//! each with its parent already moved and held. `tau_ext` is the torque about the segment's base of
//! gravity and wind on the segment *and everything beyond it* (Anjyo's cantilever balance: each
//! element carries the load of the part of the chain beyond it), gathered tip to root in one pass.
//! `I` is the inertia of that same part about the joint, in the rest pose: `m l^2 / 3` for a lone
//! segment or a tip (a rod about its end), the whole branch's for the root. Pairing a joint's
//! subtree load with only its own rod's inertia makes the root answer the whole plant's weight
//! with the inertia of one segment: measured, a 10-segment chain then flips by a radian every
//! step. The rest-pose inertia is constant once a plant is grown, so each joint stays an
//! independent damped oscillator when unloaded and the scheme's energy can never grow.
//!
//! The spring-damper part is integrated by backward Euler, which is unconditionally stable; the
//! part of the load that pulls back towards equilibrium (a hanging branch) and the air drag are
//! linearised into the same implicit step, so nothing explicit is left that a stiff or light
//! segment could make diverge.
//!
//! Positions are kept relative to the plant's root so that f32 keeps its precision far from the
//! world origin.
//!
//! The parts, each using only those before it: `model` (what does not move, built from the
//! format's plant and segment lists), `topology` (the segments as chains), `state` (what moves, and
//! the per-segment constants), `direction` (the cheap exact sine and cosine), `loads` (gathered tip
//! to root, and the rest-pose inertia), `contact` (the terrain push-out), `pose` (root to tip),
//! `step` (the plant and its implicit step) and `symplectic` (the explicit step it replaces).

mod contact;
mod direction;
mod loads;
mod model;
mod pose;
mod state;
mod step;
mod symplectic;
#[cfg(test)]
mod testing;
mod topology;

pub use contact::PUSH_OUT_ITERATIONS;
pub use direction::direction_of;
pub use model::{BranchModel, ChainSpec, LOCK_FRACTION, NO_PARENT, PlantModel, SegmentModel, rest_inertia};
pub use state::PlantState;
pub use step::Plant;
pub use symplectic::{ExplicitRefusal, SymplecticStepper};
