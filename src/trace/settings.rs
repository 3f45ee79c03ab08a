//! The trace stage's settings: every knob of [`super::trace_part`], embeddable in a TOML manifest
//! (unknown keys are errors), and their validation.

use serde::{Deserialize, Serialize};

use super::auto::AutoTraceSettings;
use super::segments::PhysicsSettings;
use super::spline::SplineKind;
use super::straighten::Sampler;
use crate::image_io;

/// Every setting of the trace stage. Embeddable in a TOML manifest; unknown keys are errors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TraceSettings {
    /// The spline that smooths a trace.
    pub spline: SplineKind,
    /// The filter that samples the painting when straightening.
    pub sampler: Sampler,
    /// Longest segment, pixels.
    pub max_segment_length: f64,
    /// Largest bend within one segment, degrees.
    pub max_segment_bend_degrees: f64,
    /// Transparent margin kept around the branch in its strip rectangle, on each side, pixels.
    pub strip_margin: f64,
    /// Texels of colour bleed around every rectangle of the strip texture (2 to 4 recommended).
    pub bleed: u32,
    /// Store premultiplied colour in the strip instead of straight colour with edge extension.
    pub premultiplied: bool,
    /// Widest branch that is measured, pixels (the coverage walk stops there).
    pub max_thickness: f64,
    /// Thickness from the painting's coverage, or from the radii of the trace's points.
    pub thickness_from: ThicknessFrom,
    /// Refuse paintings with more pixels than this.
    pub max_pixels: u64,
    pub physics: PhysicsSettings,
    pub growth: GrowthSettings,
    pub gates: QualityGates,
    /// The automatic trace, used when no hand trace is given.
    pub auto: AutoTraceSettings,
    /// Skip closed paths, shapes and text in an SVG trace (with a warning listing them) instead
    /// of refusing the file.
    pub ignore_closed: bool,
}

impl Default for TraceSettings {
    fn default() -> Self {
        Self {
            spline: SplineKind::default(),
            sampler: Sampler::default(),
            max_segment_length: 16.0,
            max_segment_bend_degrees: 10.0,
            strip_margin: 2.0,
            bleed: 3,
            premultiplied: false,
            max_thickness: 128.0,
            thickness_from: ThicknessFrom::default(),
            max_pixels: image_io::DEFAULT_MAX_PIXELS,
            physics: PhysicsSettings::default(),
            growth: GrowthSettings::default(),
            gates: QualityGates::default(),
            auto: AutoTraceSettings::default(),
            ignore_closed: false,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ThicknessFrom {
    /// The integral of alpha across the branch (accurate to about 0.1 px).
    #[default]
    Coverage,
    /// Twice the radius given with every trace point (falls back to coverage without radii).
    TraceRadius,
}

/// Growth timing (docs/techniques.md §3.4, §3.5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GrowthSettings {
    /// Seconds from the first segment's start to the last one's.
    pub duration: f64,
    /// Time constant of each segment's exponential chase, seconds.
    pub tau: f64,
    /// Top-left corner of the part inside the depth map, pixels, when the depth map covers the
    /// whole plant rather than just this part.
    pub depth_origin: [u32; 2],
}

impl Default for GrowthSettings {
    fn default() -> Self {
        Self { duration: 2.0, tau: 0.25, depth_origin: [0, 0] }
    }
}

/// Gates the user may set; a failed gate makes `sprig trace` exit with 1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct QualityGates {
    /// Lowest acceptable PSNR of the rest-pose re-skin against the painting, dB.
    pub min_reskin_psnr_db: Option<f64>,
    /// Most warnings accepted.
    pub max_warnings: Option<usize>,
}

impl TraceSettings {
    /// Every problem with the settings, as one message naming the setting and its allowed range.
    pub fn validate(&self) -> Result<(), String> {
        let mut problems = Vec::new();
        let mut range = |name: &str, value: f64, low: f64, high: f64| {
            if !(value.is_finite() && value >= low && value <= high) {
                problems.push(format!("{name} = {value} is outside [{low}, {high}]"));
            }
        };
        range("max_segment_length", self.max_segment_length, 1.0, 4096.0);
        range("max_segment_bend_degrees", self.max_segment_bend_degrees, 0.5, 90.0);
        range("strip_margin", self.strip_margin, 0.0, 64.0);
        range("bleed", f64::from(self.bleed), 0.0, 16.0);
        range("max_thickness", self.max_thickness, 1.0, 4096.0);
        range("growth.duration", self.growth.duration, 0.0, 1e6);
        range("growth.tau", self.growth.tau, 1e-4, 1e6);
        if let Some(psnr) = self.gates.min_reskin_psnr_db {
            range("gates.min_reskin_psnr_db", psnr, 0.0, 200.0);
        }
        if self.max_pixels == 0 {
            problems.push("max_pixels must be at least 1".into());
        }
        if let Err(problem) = self.physics.validate() {
            problems.push(problem);
        }
        if let Err(problem) = self.auto.validate() {
            problems.push(problem);
        }
        if problems.is_empty() { Ok(()) } else { Err(problems.join("; ")) }
    }
}
