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

    pub(super) fn prefixed(mut self, prefix: &str) -> Self {
        self.name = format!("{prefix}{}", self.name);
        self
    }
}
