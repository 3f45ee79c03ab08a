//! Silk threads (digest §7): chains of nodes under position Verlet (§7.3) held together by XPBD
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

// The lane kernels index several arrays by the same lane on purpose.
#![allow(clippy::needless_range_loop)]

use glam::DVec2;
use rayon::prelude::*;
use thiserror::Error;

/// Chains per block: the width of the lane arrays every kernel loops over.
pub const LANES: usize = 16;
type Lanes = [f64; LANES];
const ZERO: Lanes = [0.0; LANES];

/// Below this length (m) a link has no direction: its constraint is skipped for the substep, and
/// the other links pull the nodes apart again.
pub const DEGENERATE_LENGTH: f64 = 1e-9;

/// Adjacent free nodes whose masses differ by more than this ratio need many substeps.
pub const MASS_RATIO_WARNING: f64 = 10.0;
/// Substep count from which a large mass ratio is handled well (measured: 1:1000 needs 32).
pub const MASS_RATIO_SAFE_SUBSTEPS: u32 = 32;

/// How neighbouring nodes are held at their rest distance.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkModel {
    /// XPBD distance constraint with compliance `alpha = 1 / k` (m/N; 0 is inextensible).
    /// Stable at any step.
    Xpbd,
    /// The talk's literal form: a spring force `k (|d| - L) n`, `k = 1 / compliance`, integrated
    /// explicitly by Verlet. Only accepted while `omega_max h < 2` (see [`spring_omega_h`]).
    Spring,
}

/// The solver's fixed step and cost knobs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolverSettings {
    /// The fixed frame step the system is advanced by, in seconds.
    pub frame_dt: f64,
    /// Substeps per frame, each a full Verlet step of `frame_dt / substeps`.
    pub substeps: u32,
    /// Gauss-Seidel sweeps over the links per substep (`lambda` accumulates across them).
    pub iterations: u32,
    pub model: LinkModel,
    /// How each iteration solves the XPBD links.
    pub solver: LinkSolver,
}

/// How one XPBD iteration solves a chain's links.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkSolver {
    /// One Gauss-Seidel sweep root to tip, each link by the local XPBD update (Macklin 2016):
    /// cheap, and accurate for short chains with substeps.
    GaussSeidel,
    /// One Newton step on the whole chain: the tridiagonal system `(J W J^T + alpha~) dl = -C -
    /// alpha~ lambda` solved exactly by the Thomas algorithm (after Han and Harada 2013). Long
    /// chains converge in one step where Gauss-Seidel needs hundreds of sweeps (measured: 1000
    /// links hanging at 32 substeps stretch 0.4% but move at metres per second).
    Direct,
    /// Gauss-Seidel up to [`AUTO_DIRECT_LINKS`] links, direct above.
    Auto,
}

/// Chains with more links than this use the direct solve under [`LinkSolver::Auto`].
pub const AUTO_DIRECT_LINKS: usize = 32;

impl SolverSettings {
    /// What sprig ships: 16 substeps of one iteration at 60 Hz (see the README: 20 links released
    /// horizontally stretch 1.7% and stay within 2.4 cm of the fine reference; 8 substeps sit at the
    /// edge of the 5 cm budget).
    pub const DEFAULT: Self =
        Self { frame_dt: 1.0 / 60.0, substeps: 16, iterations: 1, model: LinkModel::Xpbd, solver: LinkSolver::Auto };

    /// Length of one substep in seconds.
    pub fn substep_dt(&self) -> f64 {
        self.frame_dt / f64::from(self.substeps.max(1))
    }
}

impl Default for SolverSettings {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// One thread to simulate.
#[derive(Debug, Clone, PartialEq)]
pub struct ChainSpec {
    /// Initial node positions (at least two nodes); the chain starts at rest.
    pub positions: Vec<DVec2>,
    /// Mass of each node in kg; ignored for pinned nodes.
    pub masses: Vec<f64>,
    /// Rest length of each link (one fewer than the nodes), m.
    pub rest_lengths: Vec<f64>,
    /// Anchor slot pinning the first node, if any.
    pub root: Option<usize>,
    /// Anchor slot pinning the last node, if any.
    pub tip: Option<usize>,
    /// Compliance of every link, m/N (`1 / k`); 0 is inextensible.
    pub compliance: f64,
    /// Maximum node distance as a ratio of the rest length (§7.4), `>= 1`; infinity disables it.
    pub max_stretch: f64,
    /// Maximum node speed, m/s (§7.4); infinity disables it.
    pub max_speed: f64,
    /// Rate (1/s) at which a node's velocity relative to the swing centre loses its radial part.
    pub radial_damping: f64,
}

impl ChainSpec {
    /// A straight chain of `links` equal links from `from` to `to`, equal node masses, the root
    /// pinned to anchor slot `root`; the tricks at their defaults.
    pub fn straight(from: DVec2, to: DVec2, links: usize, node_mass: f64, root: Option<usize>) -> Self {
        let links = links.max(1);
        let positions: Vec<DVec2> = (0..=links).map(|i| from.lerp(to, i as f64 / links as f64)).collect();
        let rest = from.distance(to) / links as f64;
        Self {
            positions,
            masses: vec![node_mass; links + 1],
            rest_lengths: vec![rest; links],
            root,
            tip: None,
            compliance: 0.0,
            max_stretch: 1.01,
            max_speed: 50.0,
            radial_damping: 0.0,
        }
    }

    pub fn node_count(&self) -> usize {
        self.positions.len()
    }

    /// Total rest length, m.
    pub fn rest_length(&self) -> f64 {
        self.rest_lengths.iter().sum()
    }

    /// Mass of the free (unpinned) nodes, kg.
    pub fn free_mass(&self) -> f64 {
        (0..self.node_count()).filter(|&i| !self.is_pinned(i)).map(|i| self.masses[i]).sum()
    }

    fn is_pinned(&self, node: usize) -> bool {
        (node == 0 && self.root.is_some()) || (node + 1 == self.node_count() && self.tip.is_some())
    }
}

/// Why a set of chains cannot be simulated.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SilkError {
    #[error("silk chain {chain}: needs at least 2 nodes, has {nodes}")]
    TooFewNodes { chain: usize, nodes: usize },
    #[error("silk chain {chain}: {what} has {found} entries, expected {expected}")]
    WrongLength { chain: usize, what: &'static str, found: usize, expected: usize },
    #[error("silk chain {chain}: {what} must be {rule}, is {value}")]
    BadParameter { chain: usize, what: &'static str, rule: &'static str, value: f64 },
    #[error("silk chain {chain}: anchor slot {slot} does not exist ({slots} anchors)")]
    NoSuchAnchor { chain: usize, slot: usize, slots: usize },
    #[error("silk solver: {what} must be {rule}, is {value}")]
    BadSettings { what: &'static str, rule: &'static str, value: f64 },
    #[error(
        "silk chain {chain}: the spring form is unstable here (omega_max h = {omega_h:.3} >= 2); use the XPBD model or more substeps"
    )]
    SpringBeyondStabilityLimit { chain: usize, omega_h: f64 },
}

/// Something legal but likely to look bad, reported at build time.
#[derive(Debug, Clone, PartialEq)]
pub enum SilkWarning {
    /// Adjacent node masses differ by more than [`MASS_RATIO_WARNING`] with fewer than
    /// [`MASS_RATIO_SAFE_SUBSTEPS`] substeps: the light side will stretch.
    MassRatio { chain: usize, link: usize, ratio: f64, substeps: u32 },
}

impl std::fmt::Display for SilkWarning {
    fn fmt(&self, formatter: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::MassRatio { chain, link, ratio, substeps } => write!(
                formatter,
                "silk chain {chain}: link {link} joins masses 1:{ratio:.0} with only {substeps} substeps \
                 (use at least {MASS_RATIO_SAFE_SUBSTEPS} or even out the masses)"
            ),
        }
    }
}

/// Largest `omega h` of the spring form for a chain, where `omega_max` is bounded by Gershgorin's
/// theorem on the mass-weighted stiffness matrix `M^-1/2 K M^-1/2` and `h` is the substep.
/// Verlet is stable while this is below 2.
pub fn spring_omega_h(chain: &ChainSpec, substep_dt: f64) -> f64 {
    let stiffness = if chain.compliance > 0.0 { 1.0 / chain.compliance } else { f64::INFINITY };
    let inverse_mass = |i: usize| if chain.is_pinned(i) { 0.0 } else { 1.0 / chain.masses[i] };
    let mut bound: f64 = 0.0;
    for i in 0..chain.node_count() {
        let wi = inverse_mass(i);
        let mut row = 0.0;
        for j in [i.wrapping_sub(1), i + 1] {
            if j < chain.node_count() {
                row += stiffness * (wi + (wi * inverse_mass(j)).sqrt());
            }
        }
        bound = bound.max(row);
    }
    bound.sqrt() * substep_dt
}

/// Where one chain lives in the block layout.
#[derive(Debug, Clone, Copy)]
struct Slot {
    block: usize,
    lane: usize,
}

/// [`LANES`] chains with the same node count, node-major.
#[derive(Debug, Clone)]
struct ChainBlock {
    nodes: usize,
    lanes_used: usize,
    x: Vec<Lanes>,
    y: Vec<Lanes>,
    previous_x: Vec<Lanes>,
    previous_y: Vec<Lanes>,
    inverse_mass: Vec<Lanes>,
    rest: Vec<Lanes>,
    max_distance: Vec<Lanes>,
    lambda: Vec<Lanes>,
    /// `1 / (w_a + w_b + alpha~)` for the current substep length, 0 for a link with nothing free.
    inverse_denominator: Vec<Lanes>,
    /// Scratch of the direct solve: link directions and the Thomas algorithm's sweep values.
    direction_x: Vec<Lanes>,
    direction_y: Vec<Lanes>,
    upper: Vec<Lanes>,
    right: Vec<Lanes>,
    compliance: Lanes,
    max_speed: Lanes,
    radial_damping: Lanes,
    root_anchor: [Option<usize>; LANES],
    tip_anchor: [Option<usize>; LANES],
    any_radial_damping: bool,
    any_max_distance: bool,
    any_max_speed: bool,
}

/// The swing centre of a block's substep: the first node's position and velocity per lane.
#[derive(Debug, Clone, Copy)]
struct Pivot {
    x: Lanes,
    y: Lanes,
    vx: Lanes,
    vy: Lanes,
    /// Whether any lane damps radially at all.
    damp: bool,
}

/// Per-frame input: the environment and where every anchor is at the end of the frame.
#[derive(Debug, Clone, Copy)]
pub struct SilkFrame<'a> {
    /// Gravity, m/s^2.
    pub gravity: DVec2,
    /// Wind as an acceleration on every free node, m/s^2.
    pub wind: DVec2,
    /// Anchor positions at the end of this frame, one per anchor slot; pinned nodes move linearly
    /// from the previous frame's positions across the substeps. Missing slots hold still.
    pub anchors: &'a [DVec2],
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

fn check_positive(chain: usize, what: &'static str, value: f64) -> Result<(), SilkError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(SilkError::BadParameter { chain, what, rule: "finite and > 0", value })
    }
}

fn check_non_negative(chain: usize, what: &'static str, value: f64) -> Result<(), SilkError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(SilkError::BadParameter { chain, what, rule: "finite and >= 0", value })
    }
}

/// Checks one chain against the settings; returns the warnings it deserves.
pub fn validate_chain(
    chain_index: usize,
    chain: &ChainSpec,
    settings: &SolverSettings,
    anchor_count: usize,
) -> Result<Vec<SilkWarning>, SilkError> {
    let nodes = chain.node_count();
    if nodes < 2 {
        return Err(SilkError::TooFewNodes { chain: chain_index, nodes });
    }
    let expect = |what, found, expected| {
        if found == expected {
            Ok(())
        } else {
            Err(SilkError::WrongLength { chain: chain_index, what, found, expected })
        }
    };
    expect("masses", chain.masses.len(), nodes)?;
    expect("rest_lengths", chain.rest_lengths.len(), nodes - 1)?;
    for position in &chain.positions {
        if !position.is_finite() {
            return Err(SilkError::BadParameter {
                chain: chain_index,
                what: "a node position",
                rule: "finite",
                value: if position.x.is_finite() { position.y } else { position.x },
            });
        }
    }
    for node in 0..nodes {
        if !chain.is_pinned(node) {
            check_positive(chain_index, "a free node's mass", chain.masses[node])?;
        }
    }
    for &rest in &chain.rest_lengths {
        check_non_negative(chain_index, "a rest length", rest)?;
    }
    check_non_negative(chain_index, "compliance", chain.compliance)?;
    check_non_negative(chain_index, "radial_damping", chain.radial_damping)?;
    if chain.max_stretch.is_nan() || chain.max_stretch < 1.0 {
        return Err(SilkError::BadParameter {
            chain: chain_index,
            what: "max_stretch",
            rule: ">= 1 (or infinite)",
            value: chain.max_stretch,
        });
    }
    if chain.max_speed.is_nan() || chain.max_speed <= 0.0 {
        return Err(SilkError::BadParameter {
            chain: chain_index,
            what: "max_speed",
            rule: "> 0 (or infinite)",
            value: chain.max_speed,
        });
    }
    for slot in [chain.root, chain.tip].into_iter().flatten() {
        if slot >= anchor_count {
            return Err(SilkError::NoSuchAnchor { chain: chain_index, slot, slots: anchor_count });
        }
    }
    if settings.model == LinkModel::Spring {
        if chain.compliance <= 0.0 {
            return Err(SilkError::BadParameter {
                chain: chain_index,
                what: "compliance of a spring",
                rule: "> 0 (an infinitely stiff spring has no stable step)",
                value: chain.compliance,
            });
        }
        let omega_h = spring_omega_h(chain, settings.substep_dt());
        if omega_h >= 2.0 {
            return Err(SilkError::SpringBeyondStabilityLimit { chain: chain_index, omega_h });
        }
    }
    let mut warnings = Vec::new();
    if settings.substeps < MASS_RATIO_SAFE_SUBSTEPS {
        for link in 0..nodes - 1 {
            if chain.is_pinned(link) || chain.is_pinned(link + 1) {
                continue;
            }
            let (a, b) = (chain.masses[link], chain.masses[link + 1]);
            let ratio = a.max(b) / a.min(b);
            if ratio > MASS_RATIO_WARNING {
                warnings.push(SilkWarning::MassRatio { chain: chain_index, link, ratio, substeps: settings.substeps });
            }
        }
    }
    Ok(warnings)
}

fn validate_settings(settings: &SolverSettings) -> Result<(), SilkError> {
    if !(settings.frame_dt.is_finite() && settings.frame_dt > 0.0) {
        return Err(SilkError::BadSettings { what: "frame_dt", rule: "finite and > 0", value: settings.frame_dt });
    }
    if settings.substeps == 0 {
        return Err(SilkError::BadSettings { what: "substeps", rule: ">= 1", value: 0.0 });
    }
    if settings.iterations == 0 {
        return Err(SilkError::BadSettings { what: "iterations", rule: ">= 1", value: 0.0 });
    }
    Ok(())
}

impl SilkSystem {
    /// Validates every chain and packs them into blocks. `anchors` are the anchor slots' initial
    /// positions; a pinned node starts where its anchor is.
    pub fn new(settings: SolverSettings, chains: &[ChainSpec], anchors: &[DVec2]) -> Result<Self, SilkError> {
        validate_settings(&settings)?;
        let mut warnings = Vec::new();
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
            let fits = blocks.last().is_some_and(|block| block.nodes == nodes && block.lanes_used < LANES);
            if !fits {
                blocks.push(ChainBlock::empty(nodes));
            }
            let block_index = blocks.len() - 1;
            let block = &mut blocks[block_index];
            let lane = block.lanes_used;
            block.lanes_used += 1;
            block.insert(lane, chain, anchors);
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

    /// Node positions of one chain.
    pub fn positions(&self, chain: usize) -> Vec<DVec2> {
        let Slot { block, lane } = self.slots[chain];
        let block = &self.blocks[block];
        (0..block.nodes).map(|i| DVec2::new(block.x[i][lane], block.y[i][lane])).collect()
    }

    /// Node velocities of one chain over the last substep, m/s.
    pub fn velocities(&self, chain: usize) -> Vec<DVec2> {
        let Slot { block, lane } = self.slots[chain];
        let block = &self.blocks[block];
        let h = self.settings.substep_dt();
        (0..block.nodes)
            .map(|i| {
                DVec2::new(block.x[i][lane] - block.previous_x[i][lane], block.y[i][lane] - block.previous_y[i][lane])
                    / h
            })
            .collect()
    }

    /// Largest `|len - L| / L` over the links of one chain (links of rest length 0 measure
    /// `len` instead).
    pub fn max_strain(&self, chain: usize) -> f64 {
        let Slot { block, lane } = self.slots[chain];
        let block = &self.blocks[block];
        (0..block.nodes - 1)
            .map(|i| {
                let length = (block.x[i + 1][lane] - block.x[i][lane]).hypot(block.y[i + 1][lane] - block.y[i][lane]);
                let rest = block.rest[i][lane];
                if rest > 0.0 { (length - rest).abs() / rest } else { length }
            })
            .fold(0.0, f64::max)
    }

    /// Rest length of every link of one chain.
    pub fn rest_lengths(&self, chain: usize) -> Vec<f64> {
        let Slot { block, lane } = self.slots[chain];
        self.blocks[block].rest.iter().map(|rest| rest[lane]).collect()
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
        let Slot { block, lane } = self.slots[chain];
        let block = &self.blocks[block];
        let (mut length, mut rest) = (0.0, 0.0);
        for i in 0..block.nodes - 1 {
            length += (block.x[i + 1][lane] - block.x[i][lane]).hypot(block.y[i + 1][lane] - block.y[i][lane]);
            rest += block.rest[i][lane];
        }
        if rest > 0.0 { (length - rest) / rest } else { length }
    }

    /// Largest node speed of one chain over the last substep, m/s (pinned nodes excluded: they
    /// move with their anchor).
    pub fn max_free_speed(&self, chain: usize) -> f64 {
        let Slot { block, lane } = self.slots[chain];
        let block = &self.blocks[block];
        let h = self.settings.substep_dt();
        (0..block.nodes)
            .filter(|&i| block.inverse_mass[i][lane] > 0.0)
            .map(|i| {
                (block.x[i][lane] - block.previous_x[i][lane]).hypot(block.y[i][lane] - block.previous_y[i][lane]) / h
            })
            .fold(0.0, f64::max)
    }

    /// Mechanical energy of one chain's free nodes, J: kinetic (velocity over the last substep),
    /// gravitational (`-m g . x`) and, for a compliant chain, the links' elastic energy.
    pub fn energy(&self, chain: usize, gravity: DVec2) -> f64 {
        let Slot { block, lane } = self.slots[chain];
        let block = &self.blocks[block];
        let masses = &self.masses[chain];
        let h = self.settings.substep_dt();
        let mut energy = 0.0;
        for i in 0..block.nodes {
            if block.inverse_mass[i][lane] == 0.0 {
                continue;
            }
            let position = DVec2::new(block.x[i][lane], block.y[i][lane]);
            let velocity =
                DVec2::new(block.x[i][lane] - block.previous_x[i][lane], block.y[i][lane] - block.previous_y[i][lane])
                    / h;
            energy += masses[i] * (0.5 * velocity.length_squared() - gravity.dot(position));
        }
        let compliance = block.compliance[lane];
        if compliance > 0.0 {
            for i in 0..block.nodes - 1 {
                let length = (block.x[i + 1][lane] - block.x[i][lane]).hypot(block.y[i + 1][lane] - block.y[i][lane]);
                energy += 0.5 * (length - block.rest[i][lane]).powi(2) / compliance;
            }
        }
        energy
    }

    /// True when every position and previous position is finite.
    pub fn is_finite(&self) -> bool {
        self.blocks.iter().all(|block| {
            [&block.x, &block.y, &block.previous_x, &block.previous_y]
                .iter()
                .all(|values| values.iter().all(|lanes| lanes.iter().all(|value| value.is_finite())))
        })
    }

    /// Feeds the exact state (every position bit, chain by chain) to a hasher.
    pub fn hash_state<H: std::hash::Hasher>(&self, hasher: &mut H) {
        for &Slot { block, lane } in &self.slots {
            let block = &self.blocks[block];
            for values in [&block.x, &block.y, &block.previous_x, &block.previous_y] {
                for lanes in values {
                    hasher.write_u64(lanes[lane].to_bits());
                }
            }
        }
    }
}

impl ChainBlock {
    fn empty(nodes: usize) -> Self {
        let links = nodes - 1;
        Self {
            nodes,
            lanes_used: 0,
            x: vec![ZERO; nodes],
            y: vec![ZERO; nodes],
            previous_x: vec![ZERO; nodes],
            previous_y: vec![ZERO; nodes],
            inverse_mass: vec![ZERO; nodes],
            rest: vec![ZERO; links],
            max_distance: vec![[f64::INFINITY; LANES]; links],
            lambda: vec![ZERO; links],
            inverse_denominator: vec![ZERO; links],
            direction_x: Vec::new(),
            direction_y: Vec::new(),
            upper: Vec::new(),
            right: Vec::new(),
            compliance: ZERO,
            max_speed: [f64::INFINITY; LANES],
            radial_damping: ZERO,
            root_anchor: [None; LANES],
            tip_anchor: [None; LANES],
            any_radial_damping: false,
            any_max_distance: false,
            any_max_speed: false,
        }
    }

    /// Fills one lane. Unused lanes keep inverse mass 0 everywhere: they never move.
    fn insert(&mut self, lane: usize, chain: &ChainSpec, anchors: &[DVec2]) {
        for (i, position) in chain.positions.iter().enumerate() {
            let mut position = *position;
            if i == 0
                && let Some(slot) = chain.root
            {
                position = anchors[slot];
            }
            if i + 1 == self.nodes
                && let Some(slot) = chain.tip
            {
                position = anchors[slot];
            }
            self.x[i][lane] = position.x;
            self.y[i][lane] = position.y;
            self.previous_x[i][lane] = position.x;
            self.previous_y[i][lane] = position.y;
            self.inverse_mass[i][lane] = if chain.is_pinned(i) { 0.0 } else { 1.0 / chain.masses[i] };
        }
        for (i, &rest) in chain.rest_lengths.iter().enumerate() {
            self.rest[i][lane] = rest;
            self.max_distance[i][lane] = rest * chain.max_stretch;
        }
        self.compliance[lane] = chain.compliance;
        self.max_speed[lane] = chain.max_speed;
        self.radial_damping[lane] = chain.radial_damping;
        self.root_anchor[lane] = chain.root;
        self.tip_anchor[lane] = chain.tip;
        self.any_radial_damping |= chain.radial_damping > 0.0;
        self.any_max_distance |= chain.max_stretch.is_finite();
        self.any_max_speed |= chain.max_speed.is_finite();
    }

    fn step_frame(
        &mut self,
        settings: &SolverSettings,
        frame: &SilkFrame<'_>,
        anchor_at: &impl Fn(usize, f64) -> DVec2,
        allow_fused: bool,
    ) {
        let substeps = settings.substeps.max(1);
        let h = settings.substep_dt();
        let acceleration = frame.gravity + frame.wind;
        let step_x = acceleration.x * h * h;
        let step_y = acceleration.y * h * h;
        let mut alpha_tilde = ZERO;
        let mut damping_fraction = ZERO;
        let mut max_step = ZERO;
        for lane in 0..LANES {
            alpha_tilde[lane] = self.compliance[lane] / (h * h);
            // Exact exponential decay of the radial velocity over one substep: frame-rate independent.
            damping_fraction[lane] = 1.0 - (-self.radial_damping[lane] * h).exp();
            max_step[lane] = self.max_speed[lane] * h;
        }
        for link in 0..self.nodes - 1 {
            for lane in 0..LANES {
                let denominator = self.inverse_mass[link][lane] + self.inverse_mass[link + 1][lane] + alpha_tilde[lane];
                self.inverse_denominator[link][lane] = if denominator > 0.0 { 1.0 / denominator } else { 0.0 };
            }
        }
        let spring = settings.model == LinkModel::Spring;
        let direct = match settings.solver {
            LinkSolver::GaussSeidel => false,
            LinkSolver::Direct => true,
            LinkSolver::Auto => self.nodes - 1 > AUTO_DIRECT_LINKS,
        };
        if direct && self.upper.len() != self.nodes - 1 {
            for scratch in [&mut self.direction_x, &mut self.direction_y, &mut self.upper, &mut self.right] {
                *scratch = vec![ZERO; self.nodes - 1];
            }
        }
        let fused = allow_fused && !spring && !direct && settings.iterations == 1;
        for substep in 0..substeps {
            let t = f64::from(substep + 1) / f64::from(substeps);
            self.move_pinned_nodes(t, anchor_at);
            if fused {
                self.substep_fused(step_x, step_y, &damping_fraction, &max_step);
                continue;
            }
            if spring {
                self.integrate::<true>(step_x, step_y, h, &damping_fraction);
            } else {
                self.integrate::<false>(step_x, step_y, h, &damping_fraction);
                self.lambda.fill(ZERO);
                for _ in 0..settings.iterations {
                    if direct {
                        self.solve_links_directly(&alpha_tilde);
                    } else {
                        self.project_links(&alpha_tilde);
                    }
                }
            }
            if self.any_max_distance {
                self.clamp_node_distance();
            }
            if self.any_max_speed {
                self.clamp_node_speed(&max_step);
            }
        }
    }

    fn move_pinned_nodes(&mut self, t: f64, anchor_at: &impl Fn(usize, f64) -> DVec2) {
        let last = self.nodes - 1;
        for lane in 0..self.lanes_used {
            for (node, anchor) in [(0, self.root_anchor[lane]), (last, self.tip_anchor[lane])] {
                if let Some(slot) = anchor {
                    let target = anchor_at(slot, t);
                    self.previous_x[node][lane] = self.x[node][lane];
                    self.previous_y[node][lane] = self.y[node][lane];
                    self.x[node][lane] = target.x;
                    self.y[node][lane] = target.y;
                }
            }
        }
    }

    /// Position Verlet for the free nodes: `x+ = x + v h + a h^2` with `v h = x - x-` (§7.3). The
    /// swing centre is the first node; the radial part of a node's velocity relative to it decays.
    /// With `SPRING`, the link forces join the acceleration (the explicit model).
    fn integrate<const SPRING: bool>(&mut self, step_x: f64, step_y: f64, h: f64, damping_fraction: &Lanes) {
        let mut force_x = Vec::new();
        let mut force_y = Vec::new();
        if SPRING {
            (force_x, force_y) = self.spring_accelerations(h);
        }
        let pivot = self.pivot();
        for node in 0..self.nodes {
            let (mut ax, mut ay) = ([step_x; LANES], [step_y; LANES]);
            if SPRING {
                for lane in 0..LANES {
                    ax[lane] += force_x[node][lane];
                    ay[lane] += force_y[node][lane];
                }
            }
            self.integrate_node(node, &ax, &ay, &pivot, damping_fraction);
        }
    }

    /// The swing centre of this substep (the first node) and its velocity, before integration.
    fn pivot(&self) -> Pivot {
        let mut pivot = Pivot { x: self.x[0], y: self.y[0], vx: ZERO, vy: ZERO, damp: self.any_radial_damping };
        for lane in 0..LANES {
            pivot.vx[lane] = self.x[0][lane] - self.previous_x[0][lane];
            pivot.vy[lane] = self.y[0][lane] - self.previous_y[0][lane];
        }
        pivot
    }

    /// Position Verlet of one node row; `ax`, `ay` are accelerations times `h^2`.
    #[inline(always)]
    fn integrate_node(&mut self, node: usize, ax: &Lanes, ay: &Lanes, pivot: &Pivot, damping_fraction: &Lanes) {
        integrate_row(
            &mut self.x[node],
            &mut self.y[node],
            &mut self.previous_x[node],
            &mut self.previous_y[node],
            &self.inverse_mass[node],
            ax,
            ay,
            pivot,
            damping_fraction,
        );
    }

    /// One substep of the shipped path (XPBD, one Gauss-Seidel iteration) as a single sweep root
    /// to tip: node `i + 1` is integrated just before link `i` is projected, and each node is
    /// clamped (distance, then speed) as soon as nothing later in the sweep changes what its
    /// clamp reads. Every node sees the same operations in the same order as in the separate
    /// passes (integrate, project, clamp distance, clamp speed), so the result is bit-identical
    /// to them, but each row is revisited while it is still in L1.
    fn substep_fused(&mut self, step_x: f64, step_y: f64, damping_fraction: &Lanes, max_step: &Lanes) {
        let pivot = self.pivot();
        let (ax, ay) = ([step_x; LANES], [step_y; LANES]);
        let (distance, speed) = (self.any_max_distance, self.any_max_speed);
        self.integrate_node(0, &ax, &ay, &pivot, damping_fraction);
        let last = self.nodes - 1;
        for link in 0..last {
            self.integrate_node(link + 1, &ax, &ay, &pivot, damping_fraction);
            self.project_link_once(link);
            if link >= 1 {
                // Node `link` is final: clamp it against its (clamped) predecessor, then the
                // predecessor's speed, which that clamp read.
                if distance {
                    self.clamp_distance_node(link);
                }
                if speed {
                    self.clamp_speed_node(link - 1, max_step);
                }
            }
        }
        if distance {
            self.clamp_distance_node(last);
        }
        if speed {
            self.clamp_speed_node(last - 1, max_step);
            self.clamp_speed_node(last, max_step);
        }
    }

    /// [`Self::project_links`] for one link with `lambda = 0` (the first and only iteration).
    #[inline(always)]
    fn project_link_once(&mut self, link: usize) {
        let (head, tail) = self.x.split_at_mut(link + 1);
        let (xa, xb) = (&mut head[link], &mut tail[0]);
        let (head, tail) = self.y.split_at_mut(link + 1);
        let (ya, yb) = (&mut head[link], &mut tail[0]);
        let (wa, wb) = (&self.inverse_mass[link], &self.inverse_mass[link + 1]);
        project_row(xa, ya, xb, yb, wa, wb, &self.rest[link], &self.inverse_denominator[link]);
    }

    /// Spring accelerations times `h^2` per node: `w k (|d| - L) n`, with `k = 1 / compliance`.
    fn spring_accelerations(&self, h: f64) -> (Vec<Lanes>, Vec<Lanes>) {
        let mut ax = vec![ZERO; self.nodes];
        let mut ay = vec![ZERO; self.nodes];
        for link in 0..self.nodes - 1 {
            for lane in 0..LANES {
                let dx = self.x[link + 1][lane] - self.x[link][lane];
                let dy = self.y[link + 1][lane] - self.y[link][lane];
                let length = (dx * dx + dy * dy).sqrt();
                let compliance = self.compliance[lane];
                if length <= DEGENERATE_LENGTH || compliance <= 0.0 {
                    continue;
                }
                let scale = (length - self.rest[link][lane]) / (compliance * length) * h * h;
                ax[link][lane] += self.inverse_mass[link][lane] * scale * dx;
                ay[link][lane] += self.inverse_mass[link][lane] * scale * dy;
                ax[link + 1][lane] -= self.inverse_mass[link + 1][lane] * scale * dx;
                ay[link + 1][lane] -= self.inverse_mass[link + 1][lane] * scale * dy;
            }
        }
        (ax, ay)
    }

    /// One Gauss-Seidel sweep of XPBD distance constraints, root to tip:
    /// `dl = (-C - alpha~ lambda) / (w_a + w_b + alpha~)`, `x_a -= w_a dl n`, `x_b += w_b dl n`.
    fn project_links(&mut self, alpha_tilde: &Lanes) {
        for link in 0..self.nodes - 1 {
            let (head, tail) = self.x.split_at_mut(link + 1);
            let (xa, xb) = (&mut head[link], &mut tail[0]);
            let (head, tail) = self.y.split_at_mut(link + 1);
            let (ya, yb) = (&mut head[link], &mut tail[0]);
            let wa = &self.inverse_mass[link];
            let wb = &self.inverse_mass[link + 1];
            let rest = &self.rest[link];
            let lambda = &mut self.lambda[link];
            let inverse_denominator = &self.inverse_denominator[link];
            for lane in 0..LANES {
                let dx = xb[lane] - xa[lane];
                let dy = yb[lane] - ya[lane];
                let length = (dx * dx + dy * dy).sqrt();
                // A coincident pair has no direction: skip it this substep (its neighbours recover it).
                let inverse_length = if length > DEGENERATE_LENGTH { 1.0 / length } else { 0.0 };
                let violation = length - rest[lane];
                let delta = (-violation - alpha_tilde[lane] * lambda[lane]) * inverse_denominator[lane];
                let delta = if length > DEGENERATE_LENGTH { delta } else { 0.0 };
                lambda[lane] += delta;
                let nx = dx * inverse_length * delta;
                let ny = dy * inverse_length * delta;
                xa[lane] -= wa[lane] * nx;
                ya[lane] -= wa[lane] * ny;
                xb[lane] += wb[lane] * nx;
                yb[lane] += wb[lane] * ny;
            }
        }
    }

    /// One Newton step of XPBD on whole chains. With `n_i` the direction of link `i`, the system
    /// `A dl = -C - alpha~ lambda` has `A_ii = w_i + w_i+1 + alpha~` and
    /// `A_i,i+1 = -w_i+1 (n_i . n_i+1)`; it is weakly diagonally dominant, so the Thomas algorithm
    /// needs no pivoting. Then `x_i += w_i (n_i-1 dl_i-1 - n_i dl_i)`. A coincident link gets an
    /// empty row (dl = 0), like the Gauss-Seidel skip.
    fn solve_links_directly(&mut self, alpha_tilde: &Lanes) {
        let links = self.nodes - 1;
        // Directions and right-hand sides `-C - alpha~ lambda` (0 for a coincident link).
        for link in 0..links {
            for lane in 0..LANES {
                let dx = self.x[link + 1][lane] - self.x[link][lane];
                let dy = self.y[link + 1][lane] - self.y[link][lane];
                let length = (dx * dx + dy * dy).sqrt();
                let valid = length > DEGENERATE_LENGTH;
                let inverse_length = if valid { 1.0 / length } else { 0.0 };
                self.direction_x[link][lane] = dx * inverse_length;
                self.direction_y[link][lane] = dy * inverse_length;
                let right = -(length - self.rest[link][lane]) - alpha_tilde[lane] * self.lambda[link][lane];
                self.right[link][lane] = if valid { right } else { 0.0 };
            }
        }
        // Thomas forward sweep: `upper` becomes c'_i = c_i / p_i and `right` d'_i, with the pivot
        // p_i = b_i - a_i c'_i-1 and a_i = c_i-1 (the matrix is symmetric).
        let mut previous_upper = ZERO;
        let mut previous_right = ZERO;
        for link in 0..links {
            for lane in 0..LANES {
                let (nx, ny) = (self.direction_x[link][lane], self.direction_y[link][lane]);
                let wa = self.inverse_mass[link][lane];
                let wb = self.inverse_mass[link + 1][lane];
                let lower = if link > 0 {
                    -wa * (nx * self.direction_x[link - 1][lane] + ny * self.direction_y[link - 1][lane])
                } else {
                    0.0
                };
                let upper = if link + 1 < links {
                    -wb * (nx * self.direction_x[link + 1][lane] + ny * self.direction_y[link + 1][lane])
                } else {
                    0.0
                };
                let diagonal = wa + wb + alpha_tilde[lane];
                let pivot = diagonal - lower * previous_upper[lane];
                let inverse_pivot = if pivot > 1e-12 * diagonal { 1.0 / pivot } else { 0.0 };
                previous_upper[lane] = upper * inverse_pivot;
                previous_right[lane] = (self.right[link][lane] - lower * previous_right[lane]) * inverse_pivot;
                self.upper[link][lane] = previous_upper[lane];
                self.right[link][lane] = previous_right[lane];
            }
        }
        // Back substitution: dl_i = d'_i - c'_i dl_i+1, in place in `right`.
        for link in (0..links.saturating_sub(1)).rev() {
            for lane in 0..LANES {
                self.right[link][lane] -= self.upper[link][lane] * self.right[link + 1][lane];
            }
        }
        for link in 0..links {
            for lane in 0..LANES {
                let delta = self.right[link][lane];
                self.lambda[link][lane] += delta;
                let (nx, ny) = (self.direction_x[link][lane] * delta, self.direction_y[link][lane] * delta);
                let (wa, wb) = (self.inverse_mass[link][lane], self.inverse_mass[link + 1][lane]);
                self.x[link][lane] -= wa * nx;
                self.y[link][lane] -= wa * ny;
                self.x[link + 1][lane] += wb * nx;
                self.y[link + 1][lane] += wb * ny;
            }
        }
    }

    /// Maximum node distance (§7.4, FTL-like, Müller, Kim, Chentanez 2012): sweep root to tip and
    /// pull each free node back to `max_stretch * L` from its predecessor, shifting its previous
    /// position by the same vector so the clamp injects no velocity. Shifting alone would keep the
    /// node's outward velocity, which then grows substep after substep (measured: 15-20 m/s hidden
    /// in a chain hanging at rest); so a clamped node also loses the outward part of its velocity
    /// relative to its predecessor, as a taut inextensible thread would.
    fn clamp_node_distance(&mut self) {
        for node in 1..self.nodes {
            self.clamp_distance_node(node);
        }
    }

    /// The maximum node distance of node `node` against node `node - 1`.
    #[inline(always)]
    fn clamp_distance_node(&mut self, node: usize) {
        let (head, tail) = self.x.split_at_mut(node);
        let (xa, xb) = (&head[node - 1], &mut tail[0]);
        let (head, tail) = self.y.split_at_mut(node);
        let (ya, yb) = (&head[node - 1], &mut tail[0]);
        let (head, tail) = self.previous_x.split_at_mut(node);
        let (pxa, pxb) = (&head[node - 1], &mut tail[0]);
        let (head, tail) = self.previous_y.split_at_mut(node);
        let (pya, pyb) = (&head[node - 1], &mut tail[0]);
        let (w, max_distance) = (&self.inverse_mass[node], &self.max_distance[node - 1]);
        clamp_distance_row(xb, yb, pxb, pyb, xa, ya, pxa, pya, w, max_distance);
    }

    /// Maximum node speed (§7.4): `|x - x-| <= v_max h`, by moving the previous position.
    fn clamp_node_speed(&mut self, max_step: &Lanes) {
        for node in 0..self.nodes {
            self.clamp_speed_node(node, max_step);
        }
    }

    #[inline(always)]
    fn clamp_speed_node(&mut self, node: usize, max_step: &Lanes) {
        let (x, y) = (&self.x[node], &self.y[node]);
        let (px, py) = (&mut self.previous_x[node], &mut self.previous_y[node]);
        clamp_speed_row(x, y, px, py, &self.inverse_mass[node], max_step);
    }
}

// The row kernels: one node (or link) of every lane of a block. Each takes its rows as separate
// reference parameters, which the compiler knows do not alias, and uses selects instead of
// branches, so the lane loops vectorise; they are kept out of line because inlined into the
// sweep they lose that knowledge and stay scalar (measured: 2.5x the instructions).

/// Position Verlet of one node row: `x+ = x + v h + a h^2` with `v h = x - x-` (§7.3), the radial
/// part of the velocity relative to the swing centre decaying by `damping_fraction`.
#[inline(never)]
#[allow(clippy::too_many_arguments)]
fn integrate_row(
    x: &mut Lanes,
    y: &mut Lanes,
    px: &mut Lanes,
    py: &mut Lanes,
    w: &Lanes,
    ax: &Lanes,
    ay: &Lanes,
    pivot: &Pivot,
    damping_fraction: &Lanes,
) {
    for lane in 0..LANES {
        let mut vx = x[lane] - px[lane];
        let mut vy = y[lane] - py[lane];
        if pivot.damp {
            let rx = pivot.x[lane] - x[lane];
            let ry = pivot.y[lane] - y[lane];
            let r2 = rx * rx + ry * ry;
            let inverse_r2 = if r2 > DEGENERATE_LENGTH * DEGENERATE_LENGTH { 1.0 / r2 } else { 0.0 };
            let radial =
                ((vx - pivot.vx[lane]) * rx + (vy - pivot.vy[lane]) * ry) * inverse_r2 * damping_fraction[lane];
            vx -= radial * rx;
            vy -= radial * ry;
        }
        let moving = w[lane] > 0.0;
        let next_x = x[lane] + vx + ax[lane];
        let next_y = y[lane] + vy + ay[lane];
        px[lane] = if moving { x[lane] } else { px[lane] };
        py[lane] = if moving { y[lane] } else { py[lane] };
        x[lane] = if moving { next_x } else { x[lane] };
        y[lane] = if moving { next_y } else { y[lane] };
    }
}

/// One XPBD projection of a link row with `lambda = 0` (see [`ChainBlock::project_links`]).
#[inline(never)]
#[allow(clippy::too_many_arguments)]
fn project_row(
    xa: &mut Lanes,
    ya: &mut Lanes,
    xb: &mut Lanes,
    yb: &mut Lanes,
    wa: &Lanes,
    wb: &Lanes,
    rest: &Lanes,
    inverse_denominator: &Lanes,
) {
    for lane in 0..LANES {
        let dx = xb[lane] - xa[lane];
        let dy = yb[lane] - ya[lane];
        let length = (dx * dx + dy * dy).sqrt();
        // A coincident pair has no direction: skip it this substep (its neighbours recover it).
        let valid = length > DEGENERATE_LENGTH;
        let inverse_length = if valid { 1.0 / length } else { 0.0 };
        let delta = -(length - rest[lane]) * inverse_denominator[lane];
        let delta = if valid { delta } else { 0.0 };
        let nx = dx * inverse_length * delta;
        let ny = dy * inverse_length * delta;
        xa[lane] -= wa[lane] * nx;
        ya[lane] -= wa[lane] * ny;
        xb[lane] += wb[lane] * nx;
        yb[lane] += wb[lane] * ny;
    }
}

/// The maximum node distance of node row `b` against its predecessor `a` (see
/// [`ChainBlock::clamp_node_distance`]).
#[inline(never)]
#[allow(clippy::too_many_arguments)]
fn clamp_distance_row(
    xb: &mut Lanes,
    yb: &mut Lanes,
    pxb: &mut Lanes,
    pyb: &mut Lanes,
    xa: &Lanes,
    ya: &Lanes,
    pxa: &Lanes,
    pya: &Lanes,
    w: &Lanes,
    max_distance: &Lanes,
) {
    // The clamp rarely acts: test squared lengths first and skip the row when no lane needs it.
    let mut any = false;
    for lane in 0..LANES {
        let dx = xb[lane] - xa[lane];
        let dy = yb[lane] - ya[lane];
        any |= (dx * dx + dy * dy > max_distance[lane] * max_distance[lane]) & (w[lane] > 0.0);
    }
    if !any {
        return;
    }
    for lane in 0..LANES {
        let dx = xb[lane] - xa[lane];
        let dy = yb[lane] - ya[lane];
        let length = (dx * dx + dy * dy).sqrt();
        let too_far = (length > max_distance[lane]) & (w[lane] > 0.0);
        let inverse_length = if too_far { 1.0 / length } else { 0.0 };
        let scale = max_distance[lane] * inverse_length - 1.0;
        let shift_x = if too_far { dx * scale } else { 0.0 };
        let shift_y = if too_far { dy * scale } else { 0.0 };
        let (nx, ny) = (dx * inverse_length, dy * inverse_length);
        let outward = ((xb[lane] - pxb[lane]) - (xa[lane] - pxa[lane])) * nx
            + ((yb[lane] - pyb[lane]) - (ya[lane] - pya[lane])) * ny;
        xb[lane] += shift_x;
        yb[lane] += shift_y;
        let removed = if outward > 0.0 { outward } else { 0.0 };
        pxb[lane] += shift_x + removed * nx;
        pyb[lane] += shift_y + removed * ny;
    }
}

/// The maximum node speed of one node row (see [`ChainBlock::clamp_node_speed`]).
#[inline(never)]
fn clamp_speed_row(x: &Lanes, y: &Lanes, px: &mut Lanes, py: &mut Lanes, w: &Lanes, max_step: &Lanes) {
    let mut any = false;
    for lane in 0..LANES {
        let vx = x[lane] - px[lane];
        let vy = y[lane] - py[lane];
        any |= (vx * vx + vy * vy > max_step[lane] * max_step[lane]) & (w[lane] > 0.0);
    }
    if !any {
        return;
    }
    for lane in 0..LANES {
        let vx = x[lane] - px[lane];
        let vy = y[lane] - py[lane];
        let speed = (vx * vx + vy * vy).sqrt();
        let too_fast = (speed > max_step[lane]) & (w[lane] > 0.0);
        let keep = max_step[lane] / speed;
        px[lane] = if too_fast { x[lane] - vx * keep } else { px[lane] };
        py[lane] = if too_fast { y[lane] - vy * keep } else { py[lane] };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::check::cases::CaseReport;
    use crate::check::cases::silk as cases;

    fn shipped() -> SolverSettings {
        SolverSettings::DEFAULT
    }

    fn one_centimetre_links(links: usize) -> ChainSpec {
        ChainSpec::straight(DVec2::ZERO, DVec2::new(0.0, 0.01 * links as f64), links, 0.01, Some(0))
    }

    fn assert_passes(report: &CaseReport) {
        assert!(report.passed, "{report}");
    }

    #[test]
    fn twenty_links_released_horizontally_stay_close_to_the_fine_reference() {
        let report = cases::horizontal_release(&cases::canonical_chain(20), shipped());
        assert_passes(&report);
        // Without the node-distance clamp the solver alone must still meet the budget.
        let mut unclamped = cases::canonical_chain(20);
        unclamped.max_stretch = f64::INFINITY;
        assert_passes(&cases::horizontal_release(&unclamped, shipped()));
    }

    #[test]
    fn substeps_beat_iterations_at_equal_cost() {
        let mut chain = cases::laid_out(&cases::canonical_chain(20), DVec2::X);
        chain.max_stretch = f64::INFINITY;
        let reference = SolverSettings { substeps: 1024, solver: LinkSolver::GaussSeidel, ..shipped() };
        let substeps = SolverSettings { substeps: 16, iterations: 1, solver: LinkSolver::GaussSeidel, ..shipped() };
        let iterations = SolverSettings { substeps: 1, iterations: 16, solver: LinkSolver::GaussSeidel, ..shipped() };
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
        assert_passes(&cases::heavy_tip(&cases::canonical_chain(20), shipped()));
        // The raw solver needs 32 substeps for the same bound (sim-anchors S2).
        let mut unclamped = cases::canonical_chain(20);
        unclamped.max_stretch = f64::INFINITY;
        let settings = SolverSettings { substeps: 32, ..shipped() };
        assert_passes(&cases::heavy_tip(&unclamped, settings));
    }

    #[test]
    fn a_large_adjacent_mass_ratio_with_few_substeps_is_warned_about() {
        let mut chain = cases::canonical_chain(20);
        chain.masses[20] = 1000.0 * chain.masses[19];
        let system =
            SilkSystem::new(shipped(), std::slice::from_ref(&chain), &[DVec2::ZERO]).expect("valid test chain");
        assert!(matches!(system.warnings(), [SilkWarning::MassRatio { link: 19, .. }]), "{:?}", system.warnings());
        let many = SolverSettings { substeps: 32, ..shipped() };
        assert!(
            SilkSystem::new(many, std::slice::from_ref(&chain), &[DVec2::ZERO])
                .expect("valid test chain")
                .warnings()
                .is_empty()
        );
    }

    #[test]
    fn a_stiffness_of_1e9_stays_finite_and_the_spring_form_is_refused() {
        assert_passes(&cases::very_stiff(&cases::canonical_chain(20), shipped()));
    }

    #[test]
    fn the_spring_form_runs_inside_its_stability_limit_and_matches_xpbd() {
        // k = 100 N/m on 1 kg nodes is well inside the limit at 16 substeps.
        let mut chain = cases::laid_out(&cases::canonical_chain(4), DVec2::X);
        chain.masses = vec![1.0; 5];
        chain.compliance = 0.01;
        chain.max_stretch = f64::INFINITY;
        let spring = SolverSettings { model: LinkModel::Spring, substeps: 64, ..shipped() };
        assert!(spring_omega_h(&chain, spring.substep_dt()) < 2.0);
        let xpbd = SolverSettings { model: LinkModel::Xpbd, substeps: 64, ..shipped() };
        let mut a = SilkSystem::new(spring, std::slice::from_ref(&chain), &[DVec2::ZERO]).expect("valid test chain");
        let mut b = SilkSystem::new(xpbd, std::slice::from_ref(&chain), &[DVec2::ZERO]).expect("valid test chain");
        let frame = SilkFrame { gravity: cases::GRAVITY, wind: DVec2::ZERO, anchors: &[DVec2::ZERO] };
        for _ in 0..30 {
            a.step(&frame);
            b.step(&frame);
        }
        let gap = a.positions(0).iter().zip(b.positions(0)).map(|(p, q)| p.distance(q)).fold(0.0, f64::max);
        assert!(a.is_finite() && gap < 0.05, "spring and XPBD differ by {gap} m");
    }

    #[test]
    fn the_fused_sweep_equals_the_separate_passes_bit_for_bit() {
        // Chains of several lengths (partly filled blocks), with and without every trick, pinned
        // at one or both ends, under a swaying anchor, gusty wind and the clamps acting.
        let mut chains = Vec::new();
        for index in 0..40usize {
            let links = 3 + index % 7;
            let from = DVec2::new(index as f64, 0.0);
            let mut chain = ChainSpec::straight(from, from + DVec2::new(0.8, 0.3), links, 0.02, Some(index));
            chain.radial_damping = if index % 3 == 0 { 0.0 } else { 4.0 };
            chain.max_stretch = if index % 4 == 0 { f64::INFINITY } else { 1.02 };
            chain.max_speed = if index % 5 == 0 { f64::INFINITY } else { 3.0 };
            chain.compliance = if index % 2 == 0 { 0.0 } else { 1e-3 };
            if index % 6 == 0 {
                chain.tip = Some(40 + index);
            }
            chains.push(chain);
        }
        let mut anchors: Vec<DVec2> = (0..40).map(|index| DVec2::new(index as f64, 0.0)).collect();
        anchors.extend(chains.iter().map(|chain| *chain.positions.last().expect("nodes")));
        let settings = SolverSettings { substeps: 8, solver: LinkSolver::GaussSeidel, ..shipped() };
        let mut fused = SilkSystem::new(settings, &chains, &anchors).expect("valid test chains");
        let mut separate = fused.clone();
        for frame_index in 0..240 {
            let t = f64::from(frame_index) / 60.0;
            let moved: Vec<DVec2> =
                anchors.iter().map(|anchor| *anchor + DVec2::new((t * 7.0).sin() * 0.3, 0.0)).collect();
            let frame =
                SilkFrame { gravity: cases::GRAVITY, wind: DVec2::new(20.0 * (t * 3.0).sin(), 0.0), anchors: &moved };
            fused.step(&frame);
            separate.step_unfused(&frame);
        }
        let hash = |system: &SilkSystem| {
            let mut hasher = std::collections::hash_map::DefaultHasher::new();
            system.hash_state(&mut hasher);
            std::hash::Hasher::finish(&hasher)
        };
        assert!(fused.is_finite());
        assert_eq!(hash(&fused), hash(&separate));
        assert!((0..40).any(|chain| fused.max_free_speed(chain) > 1.0), "the test must move the chains");
    }

    #[test]
    fn long_chains_hanging_at_rest_stretch_under_one_percent() {
        assert_passes(&cases::hanging_at_rest(&one_centimetre_links(100), shipped(), "100 links"));
        assert_passes(&cases::hanging_at_rest(&one_centimetre_links(1000), shipped(), "1000 links"));
    }

    #[test]
    fn the_node_distance_clamp_holds_a_gauss_seidel_chain_at_rest_without_hidden_velocity() {
        let settings = SolverSettings { solver: LinkSolver::GaussSeidel, ..shipped() };
        let report = cases::hanging_at_rest(&one_centimetre_links(100), settings, "100 links, Gauss-Seidel");
        assert_passes(&report);
        assert!(report.get("final_max_node_speed").expect("valid test chain") < 1e-6, "{report}");
    }

    #[test]
    fn a_gale_of_fifty_g_keeps_the_stretch_within_the_clamp() {
        assert_passes(&cases::gale(&cases::canonical_chain(20), shipped()));
    }

    #[test]
    fn energy_never_grows_over_a_hundred_thousand_undamped_frames() {
        assert_passes(&cases::energy_without_damping(&cases::canonical_chain(20), shipped(), 100_000));
    }

    #[test]
    fn coincident_nodes_recover_their_rest_length_within_a_second() {
        assert_passes(&cases::all_nodes_coincident(&cases::canonical_chain(20), shipped()));
    }

    #[test]
    fn an_anchor_teleported_a_hundred_metres_never_drives_a_node_past_the_speed_limit() {
        assert_passes(&cases::anchor_teleport(&cases::canonical_chain(20), shipped()));
    }

    #[test]
    fn radial_damping_keeps_the_pendulum_period_and_damps_the_bounce() {
        for damping in [5.0, 50.0] {
            assert_passes(&cases::radial_damping_keeps_the_period(shipped(), damping));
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
                let mut system = SilkSystem::new(shipped(), &chains, &anchors).expect("valid test chain");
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

    #[test]
    fn bad_parameters_are_refused_with_a_named_error() {
        let good = cases::canonical_chain(4);
        let build = |chain: &ChainSpec| SilkSystem::new(shipped(), std::slice::from_ref(chain), &[DVec2::ZERO]);
        let mut chain = good.clone();
        chain.masses[2] = f64::NAN;
        assert!(matches!(build(&chain), Err(SilkError::BadParameter { what: "a free node's mass", .. })));
        let mut chain = good.clone();
        chain.masses[2] = -1.0;
        assert!(matches!(build(&chain), Err(SilkError::BadParameter { .. })));
        let mut chain = good.clone();
        chain.max_stretch = 0.5;
        assert!(matches!(build(&chain), Err(SilkError::BadParameter { what: "max_stretch", .. })));
        let mut chain = good.clone();
        chain.rest_lengths.pop();
        assert!(matches!(build(&chain), Err(SilkError::WrongLength { what: "rest_lengths", .. })));
        let mut chain = good.clone();
        chain.root = Some(3);
        assert!(matches!(build(&chain), Err(SilkError::NoSuchAnchor { slot: 3, .. })));
        let zero = SolverSettings { substeps: 0, ..shipped() };
        assert!(matches!(
            SilkSystem::new(zero, std::slice::from_ref(&good), &[DVec2::ZERO]),
            Err(SilkError::BadSettings { what: "substeps", .. })
        ));
    }

    #[test]
    fn the_direct_solve_equals_gauss_seidel_on_a_single_link() {
        // One link has a 1x1 system: both solvers take the identical step.
        let chain = cases::laid_out(&cases::canonical_chain(1), DVec2::X);
        let frame = SilkFrame { gravity: cases::GRAVITY, wind: DVec2::ZERO, anchors: &[DVec2::ZERO] };
        let run = |solver| {
            let settings = SolverSettings { solver, ..shipped() };
            let mut system =
                SilkSystem::new(settings, std::slice::from_ref(&chain), &[DVec2::ZERO]).expect("valid test chain");
            for _ in 0..30 {
                system.step(&frame);
            }
            system.positions(0)
        };
        let (a, b) = (run(LinkSolver::GaussSeidel), run(LinkSolver::Direct));
        for (p, q) in a.iter().zip(&b) {
            assert!(p.distance(*q) < 1e-12, "{p} {q}");
        }
    }
}
