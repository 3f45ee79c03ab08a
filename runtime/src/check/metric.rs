//! One measured number of the check, with its limit when it has one.

use serde::Serialize;

/// One measured number, with its limit when it has one.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Metric {
    pub name: String,
    pub value: f64,
    /// Passing means `value <= limit`; `None` is reported, not judged.
    pub limit: Option<f64>,
    pub unit: &'static str,
    pub passed: bool,
}

impl Metric {
    pub fn at_most(name: &str, value: f64, limit: f64, unit: &'static str) -> Self {
        // NaN never passes.
        Self { name: name.into(), value, limit: Some(limit), unit, passed: value <= limit }
    }

    pub fn info(name: &str, value: f64, unit: &'static str) -> Self {
        Self { name: name.into(), value, limit: None, unit, passed: true }
    }

    /// How far the value is inside its limit, relative to the limit: 1 at zero, 0 at the limit,
    /// negative when failed; `None` without a limit. A zero limit has no scale, so meeting it
    /// counts as infinitely far and missing it as infinitely over; NaN counts as infinitely over.
    pub fn margin(&self) -> Option<f64> {
        let limit = self.limit?;
        let margin = if limit == 0.0 {
            if self.value <= 0.0 { f64::INFINITY } else { f64::NEG_INFINITY }
        } else {
            (limit - self.value) / limit.abs()
        };
        Some(if margin.is_nan() { f64::NEG_INFINITY } else { margin })
    }

    pub(super) fn prefixed(mut self, prefix: &str) -> Self {
        self.name = format!("{prefix}{}", self.name);
        self
    }
}
