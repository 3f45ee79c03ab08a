//! Silk threads (docs/techniques.md §7): chains of nodes under position Verlet (§7.3) held together by XPBD
//! distance constraints with substeps, plus the talk's tricks (§7.4): a maximum node distance, a
//! maximum node speed and damping toward the swing centre.
//!
//! Why not the talk's literal spring: a force `k (|d| - L) n` integrated by Verlet is explicit and
//! explodes once `omega_max h >= 2` (measured: k = 1e9 N/m on 1 kg nodes explodes at up to 256
//! substeps per 60 Hz frame). XPBD (Macklin, Müller, Chentanez 2016) gives the same static stiffness
//! through the compliance `alpha = 1 / k` and is stable at any step; substeps with one iteration
//! each ("Small Steps", Macklin et al. 2019) are far more accurate than iterations at equal cost.
//! The spring form is kept as [`LinkModel::Spring`] for comparison and is refused beyond its limit.
//!
//! Units: metres, kilograms, seconds (any consistent set works; the scene's world units stand in
//! for metres). Gravity and wind are accelerations.
//!
//! Memory layout: chains with the same node count are packed [`LANES`] to a block, node-major and
//! chain-minor (`x[node][lane]`), so the serial root-to-tip Gauss-Seidel sweep of each chain runs
//! for [`LANES`] chains at once in vector registers. Blocks are stepped in parallel; each block's
//! arithmetic is independent of the thread count, so the result is too.
//!
//! This file holds the system; the parts live beside it: `settings` (inputs and validation),
//! `block` (a block of chains and its substep), `direct` (the direct link solve) and `kernels`
//! (the vectorised row kernels).

mod block;
mod direct;
mod kernels;
mod settings;

use glam::DVec2;
use rayon::prelude::*;

use block::ChainBlock;
pub use kernels::{DEGENERATE_LENGTH, LANES};
use settings::validate_settings;
pub use settings::{
    ACCURATE_SUBSTEPS, AUTO_DIRECT_LINKS, ChainSpec, LinkModel, LinkSolver, MASS_RATIO_SAFE_SUBSTEPS,
    MASS_RATIO_WARNING, SilkError, SilkFrame, SilkWarning, SolverSettings, spring_omega_h, validate_chain,
};

/// Where one chain lives in the block layout.
#[derive(Debug, Clone, Copy)]
struct Slot {
    block: usize,
    lane: usize,
}

/// Every silk chain of a scene.
#[derive(Debug, Clone)]
pub struct SilkSystem {
    settings: SolverSettings,
    blocks: Vec<ChainBlock>,
    slots: Vec<Slot>,
    /// Anchor positions at the end of the last frame.
    anchors: Vec<DVec2>,
    masses: Vec<Vec<f64>>,
    warnings: Vec<SilkWarning>,
}

impl SilkSystem {
    /// Validates every chain and packs them into blocks. `anchors` are the anchor slots' initial
    /// positions; a pinned node starts where its anchor is.
    pub fn new(settings: SolverSettings, chains: &[ChainSpec], anchors: &[DVec2]) -> Result<Self, SilkError> {
        validate_settings(&settings)?;
        let mut warnings = Vec::new();
        if settings.substeps < settings::ACCURATE_SUBSTEPS && !chains.is_empty() {
            warnings.push(SilkWarning::FewSubsteps { substeps: settings.substeps });
        }
        for (index, chain) in chains.iter().enumerate() {
            warnings.extend(validate_chain(index, chain, &settings, anchors.len())?);
        }
        for anchor in anchors {
            if !anchor.is_finite() {
                return Err(SilkError::BadSettings { what: "an anchor position", rule: "finite", value: anchor.x });
            }
        }
        // Group chains by node count (stable, so the layout is a pure function of the input).
        let mut order: Vec<usize> = (0..chains.len()).collect();
        order.sort_by_key(|&index| chains[index].node_count());
        let mut blocks: Vec<ChainBlock> = Vec::new();
        let mut slots = vec![Slot { block: 0, lane: 0 }; chains.len()];
        for index in order {
            let chain = &chains[index];
            let nodes = chain.node_count();
            let fits = blocks.last().is_some_and(|block| block.has_room_for(nodes));
            if !fits {
                blocks.push(ChainBlock::empty(nodes));
            }
            let block_index = blocks.len() - 1;
            let lane = blocks[block_index].insert(chain, anchors);
            slots[index] = Slot { block: block_index, lane };
        }
        Ok(Self {
            settings,
            blocks,
            slots,
            anchors: anchors.to_vec(),
            masses: chains.iter().map(|chain| chain.masses.clone()).collect(),
            warnings,
        })
    }

    pub fn settings(&self) -> &SolverSettings {
        &self.settings
    }

    /// Build-time warnings (legal but likely to look bad).
    pub fn warnings(&self) -> &[SilkWarning] {
        &self.warnings
    }

    pub fn chain_count(&self) -> usize {
        self.slots.len()
    }

    pub fn node_count(&self, chain: usize) -> usize {
        self.blocks[self.slots[chain].block].nodes
    }

    /// Advances every chain by one fixed frame step (`settings.frame_dt`). Never fails: the
    /// parameters were validated when the system was built.
    pub fn step(&mut self, frame: &SilkFrame<'_>) {
        self.step_with(frame, true);
    }

    /// [`Self::step`] through the separate passes only (the reference of the fused sweep).
    #[cfg(test)]
    fn step_unfused(&mut self, frame: &SilkFrame<'_>) {
        self.step_with(frame, false);
    }

    fn step_with(&mut self, frame: &SilkFrame<'_>, allow_fused: bool) {
        let settings = self.settings;
        let previous = &self.anchors;
        let anchor_at = |slot: usize, t: f64| -> DVec2 {
            let from = previous[slot];
            let to = frame.anchors.get(slot).copied().filter(|target| target.is_finite()).unwrap_or(from);
            from.lerp(to, t)
        };
        self.blocks.par_iter_mut().for_each(|block| block.step_frame(&settings, frame, &anchor_at, allow_fused));
        for (slot, anchor) in self.anchors.iter_mut().enumerate() {
            if let Some(target) = frame.anchors.get(slot).filter(|target| target.is_finite()) {
                *anchor = *target;
            }
        }
    }

    /// The block of one chain and its lane there.
    fn lane(&self, chain: usize) -> (&ChainBlock, usize) {
        let Slot { block, lane } = self.slots[chain];
        (&self.blocks[block], lane)
    }

    /// Node positions of one chain.
    pub fn positions(&self, chain: usize) -> Vec<DVec2> {
        let (block, lane) = self.lane(chain);
        (0..block.nodes).map(|i| block.position(i, lane)).collect()
    }

    /// Node velocities of one chain over the last substep, m/s.
    pub fn velocities(&self, chain: usize) -> Vec<DVec2> {
        let (block, lane) = self.lane(chain);
        let h = self.settings.substep_dt();
        (0..block.nodes).map(|i| block.node_step(i, lane) / h).collect()
    }

    /// Largest `|len - L| / L` over the links of one chain (links of rest length 0 measure
    /// `len` instead).
    pub fn max_strain(&self, chain: usize) -> f64 {
        let (block, lane) = self.lane(chain);
        (0..block.nodes - 1)
            .map(|i| {
                let length = block.link_length(i, lane);
                let rest = block.rest_length(i, lane);
                if rest > 0.0 { (length - rest).abs() / rest } else { length }
            })
            .fold(0.0, f64::max)
    }

    /// Rest length of every link of one chain.
    pub fn rest_lengths(&self, chain: usize) -> Vec<f64> {
        let (block, lane) = self.lane(chain);
        (0..block.nodes - 1).map(|i| block.rest_length(i, lane)).collect()
    }

    /// Largest relative extension `(len - L) / L` over the links of one chain (compression
    /// counts as 0), the quantity the maximum node distance bounds.
    pub fn max_extension(&self, chain: usize) -> f64 {
        let positions = self.positions(chain);
        positions
            .windows(2)
            .zip(self.rest_lengths(chain))
            .filter(|(_, rest)| *rest > 0.0)
            .map(|(pair, rest)| (pair[0].distance(pair[1]) - rest) / rest)
            .fold(0.0, f64::max)
    }

    /// `(sum of link lengths - rest length) / rest length` of one chain.
    pub fn total_stretch(&self, chain: usize) -> f64 {
        let (block, lane) = self.lane(chain);
        let (mut length, mut rest) = (0.0, 0.0);
        for i in 0..block.nodes - 1 {
            length += block.link_length(i, lane);
            rest += block.rest_length(i, lane);
        }
        if rest > 0.0 { (length - rest) / rest } else { length }
    }

    /// Largest node speed of one chain over the last substep, m/s (pinned nodes excluded: they
    /// move with their anchor).
    pub fn max_free_speed(&self, chain: usize) -> f64 {
        let (block, lane) = self.lane(chain);
        let h = self.settings.substep_dt();
        (0..block.nodes)
            .filter(|&i| block.inverse_mass(i, lane) > 0.0)
            .map(|i| {
                let step = block.node_step(i, lane);
                step.x.hypot(step.y) / h
            })
            .fold(0.0, f64::max)
    }

    /// Mechanical energy of one chain's free nodes, J: kinetic (velocity over the last substep),
    /// gravitational (`-m g . x`) and, for a compliant chain, the links' elastic energy.
    pub fn energy(&self, chain: usize, gravity: DVec2) -> f64 {
        let (block, lane) = self.lane(chain);
        let h = self.settings.substep_dt();
        let mut energy = 0.0;
        // One mass per node of the chain.
        for (i, &mass) in self.masses[chain].iter().enumerate() {
            if block.inverse_mass(i, lane) == 0.0 {
                continue;
            }
            let position = block.position(i, lane);
            let velocity = block.node_step(i, lane) / h;
            energy += mass * (0.5 * velocity.length_squared() - gravity.dot(position));
        }
        let compliance = block.compliance(lane);
        if compliance > 0.0 {
            for i in 0..block.nodes - 1 {
                let length = block.link_length(i, lane);
                energy += 0.5 * (length - block.rest_length(i, lane)).powi(2) / compliance;
            }
        }
        energy
    }

    /// True when every position and previous position is finite.
    pub fn is_finite(&self) -> bool {
        self.blocks.iter().all(ChainBlock::is_finite)
    }

    /// Feeds the exact state (every position bit, chain by chain) to a hasher.
    pub fn hash_state<H: std::hash::Hasher>(&self, hasher: &mut H) {
        for chain in 0..self.slots.len() {
            let (block, lane) = self.lane(chain);
            block.hash_lane(lane, hasher);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::check::cases::CaseReport;
    use crate::check::cases::silk as cases;

    fn one_centimetre_links(links: usize) -> ChainSpec {
        ChainSpec::straight(DVec2::ZERO, DVec2::new(0.0, 0.01 * links as f64), links, 0.01, Some(0))
    }

    fn assert_passes(report: &CaseReport) {
        assert!(report.passed, "{report}");
    }

    #[test]
    fn twenty_links_released_horizontally_stay_close_to_the_fine_reference() {
        let report = cases::horizontal_release(&cases::canonical_chain(20), SolverSettings::DEFAULT);
        assert_passes(&report);
        // Without the node-distance clamp the solver alone must still meet the budget.
        let mut unclamped = cases::canonical_chain(20);
        unclamped.max_stretch = f64::INFINITY;
        assert_passes(&cases::horizontal_release(&unclamped, SolverSettings::DEFAULT));
    }

    #[test]
    fn substeps_beat_iterations_at_equal_cost() {
        let mut chain = cases::laid_out(&cases::canonical_chain(20), DVec2::X);
        chain.max_stretch = f64::INFINITY;
        let reference = SolverSettings { substeps: 1024, solver: LinkSolver::GaussSeidel, ..SolverSettings::DEFAULT };
        let substeps =
            SolverSettings { substeps: 16, iterations: 1, solver: LinkSolver::GaussSeidel, ..SolverSettings::DEFAULT };
        let iterations =
            SolverSettings { substeps: 1, iterations: 16, solver: LinkSolver::GaussSeidel, ..SolverSettings::DEFAULT };
        let by_substeps =
            cases::error_against_reference(&chain, substeps, reference, 60, DVec2::ZERO).expect("valid test chain");
        let by_iterations =
            cases::error_against_reference(&chain, iterations, reference, 60, DVec2::ZERO).expect("valid test chain");
        assert_eq!(by_substeps.projections_per_second, by_iterations.projections_per_second);
        assert!(by_substeps.position_error * 4.0 < by_iterations.position_error, "{by_substeps:?} {by_iterations:?}");
        assert!(by_substeps.max_strain * 4.0 < by_iterations.max_strain, "{by_substeps:?} {by_iterations:?}");
    }

    #[test]
    fn a_heavy_tip_stretches_at_most_fifteen_percent() {
        assert_passes(&cases::heavy_tip(&cases::canonical_chain(20), SolverSettings::DEFAULT));
        // The raw solver needs 32 substeps for the same bound.
        let mut unclamped = cases::canonical_chain(20);
        unclamped.max_stretch = f64::INFINITY;
        let settings = SolverSettings { substeps: 32, ..SolverSettings::DEFAULT };
        assert_passes(&cases::heavy_tip(&unclamped, settings));
    }

    #[test]
    fn long_chains_hanging_at_rest_stretch_under_one_percent() {
        assert_passes(&cases::hanging_at_rest(&one_centimetre_links(100), SolverSettings::DEFAULT, "100 links"));
        assert_passes(&cases::hanging_at_rest(&one_centimetre_links(1000), SolverSettings::DEFAULT, "1000 links"));
    }

    #[test]
    fn the_node_distance_clamp_holds_a_gauss_seidel_chain_at_rest_without_hidden_velocity() {
        let settings = SolverSettings { solver: LinkSolver::GaussSeidel, ..SolverSettings::DEFAULT };
        let report = cases::hanging_at_rest(&one_centimetre_links(100), settings, "100 links, Gauss-Seidel");
        assert_passes(&report);
        assert!(report.get("final_max_node_speed").expect("valid test chain") < 1e-6, "{report}");
    }

    #[test]
    fn the_node_distance_clamp_holds_at_one_substep_and_any_mass_ratio() {
        // Threads held at one end or both, 3 to 200 links, tips 1 to 1000 times heavier than the
        // links, one substep (and 4), both solvers, under gravity and a 50 g gale, the anchors
        // swinging: no link ever longer than the clamp after a step. Measured before the second
        // pass: a link into a held tip 277 times its rest length.
        let mut worst = 0.0_f64;
        for links in [3usize, 20, 40, 200] {
            for tip_ratio in [1.0, 30.0, 1000.0] {
                for held_tip in [false, true] {
                    for (substeps, solver) in
                        [(1, LinkSolver::Auto), (1, LinkSolver::GaussSeidel), (4, LinkSolver::Direct)]
                    {
                        let span = if held_tip { 0.8 } else { 1.0 };
                        let mut chain = ChainSpec::straight(DVec2::ZERO, DVec2::new(span, 0.0), links, 0.01, Some(0));
                        chain.rest_lengths = vec![1.0 / links as f64; links];
                        chain.masses[links] *= tip_ratio;
                        if held_tip {
                            chain.tip = Some(1);
                        }
                        let settings = SolverSettings { substeps, solver, ..SolverSettings::DEFAULT };
                        let anchors = [DVec2::ZERO, DVec2::new(span, 0.0)];
                        let mut system =
                            SilkSystem::new(settings, std::slice::from_ref(&chain), &anchors).expect("valid chain");
                        for frame in 0..240 {
                            let t = f64::from(frame) / 60.0;
                            // The held ends swing towards and away from each other, never further
                            // apart than the thread's maximum length.
                            let sway = DVec2::new(0.05 * (t * 9.0).sin(), 0.05 * (t * 5.0).cos());
                            let moved = [anchors[0] + sway, anchors[1] - sway];
                            let wind = DVec2::new(if frame >= 120 { 50.0 * 9.81 } else { 0.0 }, 0.0);
                            system.step(&SilkFrame { gravity: cases::GRAVITY, wind, anchors: &moved });
                            let over = system.max_extension(0) - (chain.max_stretch - 1.0);
                            assert!(system.is_finite());
                            assert!(
                                over <= 1e-9,
                                "{links} links, tip x{tip_ratio}, held tip {held_tip}, {substeps} substeps {solver:?}: \
                                 {over} beyond the clamp at frame {frame}"
                            );
                            worst = worst.max(over);
                        }
                    }
                }
            }
        }
        assert!(worst > -1e-3, "the clamp must be reached: {worst}");
    }

    #[test]
    fn a_gale_of_fifty_g_keeps_the_stretch_within_the_clamp() {
        assert_passes(&cases::gale(&cases::canonical_chain(20), SolverSettings::DEFAULT));
    }

    #[test]
    fn energy_never_grows_over_a_hundred_thousand_undamped_frames() {
        assert_passes(&cases::energy_without_damping(&cases::canonical_chain(20), SolverSettings::DEFAULT, 100_000));
    }

    #[test]
    fn coincident_nodes_recover_their_rest_length_within_a_second() {
        assert_passes(&cases::all_nodes_coincident(&cases::canonical_chain(20), SolverSettings::DEFAULT));
    }

    #[test]
    fn an_anchor_teleported_a_hundred_metres_never_drives_a_node_past_the_speed_limit() {
        assert_passes(&cases::anchor_teleport(&cases::canonical_chain(20), SolverSettings::DEFAULT));
    }

    #[test]
    fn radial_damping_keeps_the_pendulum_period_and_damps_the_bounce() {
        for damping in [5.0, 50.0] {
            assert_passes(&cases::radial_damping_keeps_the_period(SolverSettings::DEFAULT, damping));
        }
    }

    #[test]
    fn chains_of_many_lengths_give_the_same_state_hash_at_one_and_two_threads() {
        let mut chains = Vec::new();
        for index in 0..21 {
            let links = [3, 20, 40][index % 3];
            let from = DVec2::new(index as f64, 0.0);
            chains.push(ChainSpec::straight(from, from + DVec2::new(1.0, 0.2), links, 0.05, Some(index)));
        }
        let anchors: Vec<DVec2> = chains.iter().map(|chain| chain.positions[0]).collect();
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("valid test chain");
            pool.install(|| {
                let mut system = SilkSystem::new(SolverSettings::DEFAULT, &chains, &anchors).expect("valid test chain");
                for frame in 0..120 {
                    let moved: Vec<DVec2> =
                        anchors.iter().map(|a| *a + DVec2::new((frame as f64 * 0.1).sin(), 0.0)).collect();
                    system.step(&SilkFrame { gravity: cases::GRAVITY, wind: DVec2::new(3.0, 0.0), anchors: &moved });
                }
                let mut hasher = std::collections::hash_map::DefaultHasher::new();
                system.hash_state(&mut hasher);
                std::hash::Hasher::finish(&hasher)
            })
        };
        assert_eq!(run(1), run(2));
    }
}
