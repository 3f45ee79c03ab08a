//! Splitting a spine into rigid simulation segments (docs/techniques.md §3.1) and giving each its
//! physical presets (docs/techniques.md §3.3: stiff at the root, soft at the tip).
//!
//! Cuts: the cost density c(s) = max(1 / max_length, |curvature(s)| / max_bend) is integrated
//! along the spine and the branch is cut into n = ceil(total) pieces of equal cost, so no segment
//! is longer than `max_length` or turns by more than `max_bend`, and curved parts get more
//! segments than straight ones.
//!
//! Presets: a segment is a strip of thickness t (its diameter at the joint it starts at) and unit
//! depth. Mass m = density * t * l; the joint's bending stiffness k = E I / l with the strip's
//! second moment I = t^3 / 12 (so stiffness grows with the cube of thickness); damping
//! c = 2 zeta sqrt(k J) with the segment's moment of inertia about its joint J = m l^2 / 3.

use serde::{Deserialize, Serialize};

use super::spline::Spine;

/// Named physical presets: multipliers of the default stiffness.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PresetName {
    /// Four times the default stiffness, damping ratio doubled.
    Stiff,
    /// The defaults.
    Normal,
    /// A quarter of the default stiffness.
    Floppy,
}

impl PresetName {
    fn stiffness_scale(self) -> f64 {
        match self {
            Self::Stiff => 4.0,
            Self::Normal => 1.0,
            Self::Floppy => 0.25,
        }
    }

    fn damping_scale(self) -> f64 {
        match self {
            Self::Stiff => 2.0,
            Self::Normal | Self::Floppy => 1.0,
        }
    }
}

/// Per-branch overrides of the physical presets (in a trace or a plant description).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct PresetOverride {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub preset: Option<PresetName>,
    /// Multiplies the stiffness (after the named preset).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stiffness_scale: Option<f64>,
    /// Replaces the damping ratio.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damping_ratio: Option<f64>,
    /// Replaces the density.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub density: Option<f64>,
}

impl PresetOverride {
    pub fn validate(&self) -> Result<(), String> {
        positive("stiffness_scale", self.stiffness_scale)?;
        positive("density", self.density)?;
        if let Some(ratio) = self.damping_ratio
            && !(ratio.is_finite() && ratio >= 0.0)
        {
            return Err(format!("\"damping_ratio\" {ratio} must be >= 0"));
        }
        Ok(())
    }
}

fn positive(name: &str, value: Option<f64>) -> Result<(), String> {
    match value {
        Some(value) if !(value.is_finite() && value > 0.0) => {
            Err(format!("\"{name}\" {value} must be a positive number"))
        }
        _ => Ok(()),
    }
}

/// Material constants behind the default presets.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PhysicsSettings {
    /// Mass per unit area of the strip, kg per px^2 (one px = one metre unless a scene scales).
    pub density: f64,
    /// Young's modulus E in N/px^2. The default makes a 256 px branch of 16 px thickness sag by
    /// about a tenth of its length under its own weight at g = 9.81 px/s^2.
    pub young_modulus: f64,
    /// Damping ratio zeta of every joint.
    pub damping_ratio: f64,
}

impl Default for PhysicsSettings {
    fn default() -> Self {
        Self { density: 1.0, young_modulus: 1.0e7, damping_ratio: 0.3 }
    }
}

impl PhysicsSettings {
    pub fn validate(&self) -> Result<(), String> {
        positive("physics.density", Some(self.density))?;
        positive("physics.young_modulus", Some(self.young_modulus))?;
        if !(self.damping_ratio.is_finite() && self.damping_ratio >= 0.0) {
            return Err(format!("physics.damping_ratio {} must be >= 0", self.damping_ratio));
        }
        Ok(())
    }

    /// (mass, stiffness, damping) of a segment of `length` starting at a joint of `thickness`.
    pub fn presets(&self, thickness: f64, length: f64, overrides: &PresetOverride) -> (f64, f64, f64) {
        let named = overrides.preset.unwrap_or(PresetName::Normal);
        let density = overrides.density.unwrap_or(self.density);
        let zeta = overrides.damping_ratio.unwrap_or(self.damping_ratio * named.damping_scale());
        let stiffness_scale = named.stiffness_scale() * overrides.stiffness_scale.unwrap_or(1.0);
        let thickness = thickness.max(0.25);
        let length = length.max(1e-3);
        let mass = density * thickness * length;
        let stiffness = stiffness_scale * self.young_modulus * thickness.powi(3) / 12.0 / length;
        let inertia = mass * length * length / 3.0;
        let damping = 2.0 * zeta * (stiffness * inertia).sqrt();
        (mass, stiffness, damping)
    }
}

/// Arc lengths of the cuts, from 0 to the spine's length inclusive.
pub fn cut_points(spine: &Spine, max_length: f64, max_bend: f64) -> Vec<f64> {
    let length = spine.length();
    const STEP: f64 = 0.25;
    let steps = ((length / STEP).ceil() as usize).max(1);
    let h = length / steps as f64;
    let mut cumulative = Vec::with_capacity(steps + 1);
    cumulative.push(0.0);
    let mut total = 0.0;
    for i in 0..steps {
        let curvature = spine.at((i as f64 + 0.5) * h).curvature.abs();
        total += h * (1.0 / max_length).max(curvature / max_bend);
        cumulative.push(total);
    }
    let pieces = ((total - 1e-9).ceil() as usize).max(1);
    let mut cuts = Vec::with_capacity(pieces + 1);
    cuts.push(0.0);
    let mut cursor = 0;
    for piece in 1..pieces {
        let target = total * piece as f64 / pieces as f64;
        while cumulative[cursor + 1] < target {
            cursor += 1;
        }
        let span = cumulative[cursor + 1] - cumulative[cursor];
        let fraction = if span > 0.0 { (target - cumulative[cursor]) / span } else { 0.0 };
        cuts.push((cursor as f64 + fraction) * h);
    }
    cuts.push(length);
    cuts
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::trace::spline::SplineKind;

    #[test]
    fn a_straight_branch_is_cut_by_length_alone() {
        let spine = Spine::through(&[[0.0, 0.0], [100.0, 0.0]], SplineKind::Natural).expect("spine");
        let cuts = cut_points(&spine, 16.0, 0.2);
        assert_eq!(cuts.len(), 8); // ceil(100 / 16) = 7 pieces
        for pair in cuts.windows(2) {
            assert!((pair[1] - pair[0] - 100.0 / 7.0).abs() < 1e-9);
        }
    }

    #[test]
    fn a_tight_arc_is_cut_by_bend_and_no_piece_turns_more_than_the_limit() {
        let radius = 20.0;
        let points: Vec<[f64; 2]> = (0..=60)
            .map(|i| {
                let angle = std::f64::consts::PI * i as f64 / 60.0;
                [radius * angle.cos(), radius * angle.sin()]
            })
            .collect();
        let spine = Spine::through(&points, SplineKind::Natural).expect("spine");
        let max_bend = 10f64.to_radians();
        let cuts = cut_points(&spine, 50.0, max_bend);
        for pair in cuts.windows(2) {
            let turning = spine.turning(pair[0], pair[1]);
            assert!(turning <= max_bend * 1.001, "piece turns {turning}");
        }
        // Half a circle needs at least 18 pieces of 10 degrees.
        assert!(cuts.len() > 18, "{} pieces", cuts.len() - 1);
    }

    #[test]
    fn stiffness_grows_with_the_cube_of_thickness() {
        let physics = PhysicsSettings::default();
        let (_, thin, _) = physics.presets(4.0, 10.0, &PresetOverride::default());
        let (_, thick, _) = physics.presets(8.0, 10.0, &PresetOverride::default());
        assert!((thick / thin - 8.0).abs() < 1e-9);
        let floppy = PresetOverride { preset: Some(PresetName::Floppy), ..Default::default() };
        let (_, soft, _) = physics.presets(8.0, 10.0, &floppy);
        assert!((soft / thick - 0.25).abs() < 1e-9);
    }
}
