//! What the silk is built from and fed with: the solver settings, the chains, the per-frame input,
//! and the validation that refuses what the step could not handle (construction validates; a step
//! cannot fail) or warns about what it would handle badly.

use glam::DVec2;
use thiserror::Error;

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
    /// What sprig ships: 16 substeps of one iteration at 60 Hz (measured: 20 links released
    /// horizontally stretch 1.7% and stay within 2.4 cm of the fine reference; 8 substeps sit at the
    /// edge of the 5 cm budget; see docs/perf/effects.md).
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
    /// Maximum node distance as a ratio of the rest length (docs/techniques.md §7.4), `>= 1`; infinity disables it.
    pub max_stretch: f64,
    /// Maximum node speed, m/s (docs/techniques.md §7.4); infinity disables it.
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

    pub(super) fn is_pinned(&self, node: usize) -> bool {
        (node == 0 && self.root.is_some()) || (node + 1 == self.node_count() && self.tip.is_some())
    }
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
    /// Fewer than [`ACCURATE_SUBSTEPS`] substeps: the solver alone lets the links stretch (only the
    /// maximum node distance holds them) and the thread moves visibly wrong.
    FewSubsteps { substeps: u32 },
}

/// Substeps below which a system is warned about ([`SilkWarning::FewSubsteps`]): 8 substeps sit at
/// the edge of the 5 cm error budget of 20 links released horizontally (docs/perf/effects.md).
pub const ACCURATE_SUBSTEPS: u32 = 8;

impl std::fmt::Display for SilkWarning {
    fn fmt(&self, formatter: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::MassRatio { chain, link, ratio, substeps } => write!(
                formatter,
                "silk chain {chain}: link {link} joins masses 1:{ratio:.0} with only {substeps} substeps \
                 (use at least {MASS_RATIO_SAFE_SUBSTEPS} or even out the masses)"
            ),
            Self::FewSubsteps { substeps } => write!(
                formatter,
                "silk: {substeps} substep(s) per step: the links stretch until the maximum node distance \
                 holds them (use at least {ACCURATE_SUBSTEPS})"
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

pub(super) fn validate_settings(settings: &SolverSettings) -> Result<(), SilkError> {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::check::cases::silk as cases;
    use crate::sim::silk::SilkSystem;

    #[test]
    fn a_large_adjacent_mass_ratio_with_few_substeps_is_warned_about() {
        let mut chain = cases::canonical_chain(20);
        chain.masses[20] = 1000.0 * chain.masses[19];
        let system = SilkSystem::new(SolverSettings::DEFAULT, std::slice::from_ref(&chain), &[DVec2::ZERO])
            .expect("valid test chain");
        assert!(matches!(system.warnings(), [SilkWarning::MassRatio { link: 19, .. }]), "{:?}", system.warnings());
        let many = SolverSettings { substeps: 32, ..SolverSettings::DEFAULT };
        assert!(
            SilkSystem::new(many, std::slice::from_ref(&chain), &[DVec2::ZERO])
                .expect("valid test chain")
                .warnings()
                .is_empty()
        );
    }

    #[test]
    fn a_stiffness_of_1e9_stays_finite_and_the_spring_form_is_refused() {
        let report = cases::very_stiff(&cases::canonical_chain(20), SolverSettings::DEFAULT);
        assert!(report.passed, "{report}");
    }

    #[test]
    fn bad_parameters_are_refused_with_a_named_error() {
        let good = cases::canonical_chain(4);
        let build =
            |chain: &ChainSpec| SilkSystem::new(SolverSettings::DEFAULT, std::slice::from_ref(chain), &[DVec2::ZERO]);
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
        let zero = SolverSettings { substeps: 0, ..SolverSettings::DEFAULT };
        assert!(matches!(
            SilkSystem::new(zero, std::slice::from_ref(&good), &[DVec2::ZERO]),
            Err(SilkError::BadSettings { what: "substeps", .. })
        ));
    }
}
