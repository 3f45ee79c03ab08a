//! The machine-readable report of one traced part: per branch figures, the warnings, the rest-pose
//! re-skin's PSNR and the quality gates.

use serde::{Deserialize, Serialize};
use sprig_runtime::format::plant::SegmentList;

use super::document::{Trace, TraceSource};
use super::geometry::BuiltBranch;
use super::settings::QualityGates;
use super::spline::Vec2;

pub const REPORT_FORMAT: &str = "sprig-trace-report";
pub const REPORT_VERSION: u32 = 1;

/// The machine-readable report of one traced part.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TraceReport {
    pub format: String,
    pub format_version: u32,
    pub part: String,
    pub trace_source: TraceSource,
    pub branches: Vec<BranchReport>,
    pub warnings: Vec<Warning>,
    /// PSNR of the rest-pose re-skin against the painting (premultiplied RGBA), dB.
    pub reskin_psnr_db: f64,
    pub gates: Vec<GateResult>,
    /// False when any gate failed.
    pub passed: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BranchReport {
    pub name: String,
    pub length: f64,
    pub segments: usize,
    pub thickness_min: f64,
    pub thickness_max: f64,
    /// Largest curvature times half the strip height: 1 means the inner edge folds over.
    pub max_bend: f64,
    pub clipped_tip: bool,
}

/// Something the artist should look at; never fatal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Warning {
    /// Stable kebab-case identifier, e.g. `fold-over`.
    pub code: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub branch: Option<String>,
    /// Where, in part pixels.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub at: Option<[f32; 2]>,
    pub message: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GateResult {
    pub gate: String,
    pub limit: f64,
    pub measured: f64,
    pub passed: bool,
}

impl Warning {
    /// A warning about the whole part.
    pub(super) fn part(code: &str, message: String) -> Self {
        Self { code: code.into(), branch: None, at: None, message }
    }

    /// A warning about one branch, at a point of it.
    pub(super) fn branch(code: &str, branch: &str, at: Vec2, message: String) -> Self {
        Self { code: code.into(), branch: Some(branch.into()), at: Some([at[0] as f32, at[1] as f32]), message }
    }
}

/// The report of a traced part; `passed` is false when a gate failed.
pub(super) fn report(
    part: &str,
    trace: &Trace,
    built: &[BuiltBranch],
    segment_list: &SegmentList,
    warnings: Vec<Warning>,
    reskin_psnr_db: f64,
    gates: &QualityGates,
) -> TraceReport {
    let gates = gate_results(gates, reskin_psnr_db, warnings.len());
    TraceReport {
        format: REPORT_FORMAT.into(),
        format_version: REPORT_VERSION,
        part: part.into(),
        trace_source: trace.source,
        branches: trace
            .branches
            .iter()
            .zip(built)
            .zip(&segment_list.branches)
            .map(|((branch, built_branch), out)| BranchReport {
                name: branch.name.clone(),
                length: built_branch.spine.length(),
                segments: out.segments.len(),
                thickness_min: built_branch.profile.values.iter().copied().fold(f64::INFINITY, f64::min),
                thickness_max: built_branch.profile.max(),
                max_bend: built_branch.spine.max_curvature(0.0, built_branch.spine.length()) * built_branch.rows as f64
                    / 2.0,
                clipped_tip: out.clipped_tip,
            })
            .collect(),
        passed: gates.iter().all(|gate| gate.passed),
        warnings,
        reskin_psnr_db,
        gates,
    }
}

/// The gates the settings ask for, measured.
fn gate_results(gates: &QualityGates, reskin_psnr_db: f64, warnings: usize) -> Vec<GateResult> {
    let mut results = Vec::new();
    if let Some(limit) = gates.min_reskin_psnr_db {
        results.push(GateResult {
            gate: "min_reskin_psnr_db".into(),
            limit,
            measured: reskin_psnr_db,
            passed: reskin_psnr_db >= limit,
        });
    }
    if let Some(limit) = gates.max_warnings {
        results.push(GateResult {
            gate: "max_warnings".into(),
            limit: limit as f64,
            measured: warnings as f64,
            passed: warnings <= limit,
        });
    }
    results
}
