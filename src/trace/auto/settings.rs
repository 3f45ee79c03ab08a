//! What the automatic trace is told and what it tells: its settings, what it found beside the
//! trace (for warnings and the preview), and why it can refuse a part.

use serde::{Deserialize, Serialize};

use crate::trace::spline::Vec2;

/// Settings of the automatic trace.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AutoTraceSettings {
    /// Alpha at or above which a pixel belongs to the branch.
    pub threshold: f64,
    /// Tip edges shorter than this many times the radius at their junction are spurs.
    pub spur_factor: f64,
    /// Junction-junction edges shorter than this many times the radius are one junction.
    pub junction_merge_factor: f64,
    /// A branch continues through a junction when the straightest way on turns by less than this
    /// (degrees) and by at least `continue_margin_degrees` less than the next straightest.
    pub continue_angle_degrees: f64,
    pub continue_margin_degrees: f64,
    /// Connected pieces smaller than this many pixels are specks, ignored with a warning.
    pub min_component_pixels: usize,
    /// Smoothing of the pixel path, pixels (Gaussian sigma; at least a third of the branch's
    /// radius).
    pub smoothing: f64,
    /// Spacing of the control points written into the trace, pixels (at least half the branch's
    /// radius, up to 8).
    pub control_spacing: f64,
    /// Enclosed transparent holes of at most `max_hole_pixels` pixels and no wider than
    /// `max_hole_fraction` of the branch's width around them are filled before thinning (with a
    /// warning); larger ones are kept.
    pub max_hole_pixels: usize,
    pub max_hole_fraction: f64,
}

impl Default for AutoTraceSettings {
    fn default() -> Self {
        Self {
            threshold: 0.5,
            spur_factor: 2.0,
            junction_merge_factor: 1.0,
            continue_angle_degrees: 40.0,
            continue_margin_degrees: 20.0,
            min_component_pixels: 12,
            smoothing: 2.0,
            control_spacing: 4.0,
            max_hole_pixels: 16,
            max_hole_fraction: 0.5,
        }
    }
}

impl AutoTraceSettings {
    pub fn validate(&self) -> Result<(), String> {
        let checks = [
            ("auto.threshold", self.threshold, 0.01, 0.99),
            ("auto.spur_factor", self.spur_factor, 0.0, 100.0),
            ("auto.junction_merge_factor", self.junction_merge_factor, 0.0, 100.0),
            ("auto.continue_angle_degrees", self.continue_angle_degrees, 0.0, 180.0),
            ("auto.continue_margin_degrees", self.continue_margin_degrees, 0.0, 180.0),
            ("auto.smoothing", self.smoothing, 0.0, 64.0),
            ("auto.control_spacing", self.control_spacing, 1.0, 256.0),
            ("auto.max_hole_fraction", self.max_hole_fraction, 0.0, 1.0),
        ];
        for (name, value, low, high) in checks {
            if !(value.is_finite() && value >= low && value <= high) {
                return Err(format!("{name} = {value} is outside [{low}, {high}]"));
            }
        }
        if self.max_hole_pixels > 1 << 20 {
            return Err(format!("auto.max_hole_pixels = {} is outside [0, {}]", self.max_hole_pixels, 1 << 20));
        }
        Ok(())
    }
}

/// What the automatic trace found, beside the trace itself (for warnings and the preview).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct AutoTraceInfo {
    /// Junction nodes after merging, part pixels.
    pub junctions: Vec<Vec2>,
    /// Free ends (tips and the root's base), part pixels.
    pub ends: Vec<Vec2>,
    /// Pruned spurs as pixel paths.
    pub pruned_spurs: Vec<Vec<Vec2>>,
    /// Skeleton edges left after simplification.
    pub edges: usize,
    /// Pieces of the mask too small to trace.
    pub specks: usize,
    /// Separate pieces traced (each one a root branch).
    pub components: usize,
    /// Holes filled before thinning: centre (part pixels) and size in pixels.
    pub filled_holes: Vec<(Vec2, usize)>,
}

/// Why the automatic trace cannot trace this part.
#[derive(Debug, Clone, PartialEq)]
pub enum AutoTraceError {
    /// Nothing above the threshold.
    Empty,
    /// The skeleton has a loop: a self-touching curl or a closed ring, or a hole in the paint too
    /// wide to fill; `around` is the enclosed transparent area nearest the loop.
    Cycle { at: Vec2, around: Option<LoopHole> },
}

/// The transparent area a skeleton loop goes around.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopHole {
    pub centre: Vec2,
    pub pixels: usize,
    pub extent: usize,
    pub branch_width: f64,
}

impl LoopHole {
    /// An area no wider than the branch and smaller than a quarter of its width squared is
    /// missing paint inside it (a hole); a larger one lies between separate turns of paint (a
    /// curl touching itself, or a ring).
    pub fn is_hole_in_the_paint(&self) -> bool {
        (self.extent as f64) <= self.branch_width && (self.pixels as f64) <= self.branch_width.powi(2) / 4.0
    }
}
