//! The plain implementations the benchmarks time sprig against compute what sprig computes: the
//! same chains stepped by both stay together to rounding, so a speed ratio between them compares
//! the same work.

#[path = "../benches/common/mod.rs"]
mod common;

use glam::DVec2;
use sprig_runtime::sim::silk::{LinkSolver, SilkFrame, SilkSystem, SolverSettings};

/// Frames compared: a swinging chain is chaotic, so the two steps' rounding differences (1e-14 m
/// after a frame) grow about tenfold every ten frames (measured: 5e-12 m at frame 10, 1e-5 m at
/// frame 80); over these frames any difference in what they compute would show far above that.
const FRAMES: u32 = 12;

/// The largest gap allowed after [`FRAMES`] frames, m.
const ROUNDING: f64 = 1e-10;

/// The largest distance between the two steps' nodes, over every chain.
fn largest_gap(sprig: &SilkSystem, plain: &common::plain_silk::PlainSilk) -> f64 {
    (0..sprig.chain_count())
        .flat_map(|chain| sprig.positions(chain).into_iter().zip(plain.positions(chain)))
        .map(|(a, b)| a.distance(b))
        .fold(0.0, f64::max)
}

#[test]
fn the_plain_silk_step_follows_sprigs_shipped_step_to_rounding() {
    for substeps in [1, 8, 16] {
        let (mut sprig, anchors) = common::silk_system(40, substeps);
        let (mut plain, _) = common::plain_silk_system(40, substeps);
        let mut travelled = 0.0_f64;
        for frame in 0..FRAMES {
            let before = sprig.positions(7)[20];
            common::silk_step(&mut sprig, &anchors, frame);
            common::plain_silk_step(&mut plain, &anchors, frame);
            travelled += sprig.positions(7)[20].distance(before);
        }
        // The tips swing, and the two steps agree to rounding.
        assert!(travelled > 0.05, "substeps {substeps}: the tip moved {travelled} m");
        let gap = largest_gap(&sprig, &plain);
        assert!(gap < ROUNDING, "substeps {substeps}: the steps differ by {gap} m");
    }
}

#[test]
fn the_plain_silk_step_follows_sprig_with_compliance_damping_and_both_clamps_acting() {
    let (mut specs, anchors) = common::silk_chains(20);
    for (k, spec) in specs.iter_mut().enumerate() {
        spec.compliance = 1e-4 * k as f64;
        spec.radial_damping = 0.5 * (k % 3) as f64;
        spec.max_speed = 2.0 + k as f64;
        // Heavy tips stretch the links to the clamp.
        *spec.masses.last_mut().expect("nodes") *= 100.0;
    }
    let settings = SolverSettings { substeps: 4, solver: LinkSolver::GaussSeidel, ..SolverSettings::DEFAULT };
    let mut sprig = SilkSystem::new(settings, &specs, &anchors).expect("valid chains");
    let mut plain = common::plain_silk::PlainSilk::new(&specs, &anchors, settings.frame_dt, settings.substeps);
    let gravity = DVec2::new(0.0, 40.0);
    let (mut stretched, mut fastest) = (0.0_f64, 0.0_f64);
    for frame in 0..FRAMES {
        let moved = common::silk_anchors(&anchors, frame);
        sprig.step(&SilkFrame { gravity, wind: common::SILK_WIND, anchors: &moved });
        plain.step(gravity, common::SILK_WIND, &moved);
        stretched = stretched.max(sprig.max_extension(0));
        fastest = fastest.max(sprig.velocities(0).iter().map(|v| v.length()).fold(0.0, f64::max));
    }
    // Both clamps acted: the links of the first chain reached the maximum distance (1.01 of the
    // rest length) and its nodes the maximum speed (2 m/s).
    assert!(stretched > 0.0099, "the distance clamp never acted: {stretched}");
    assert!(fastest > 1.99, "the speed clamp never acted: {fastest} m/s");
    let gap = largest_gap(&sprig, &plain);
    assert!(gap < ROUNDING, "the steps differ by {gap} m");
}
