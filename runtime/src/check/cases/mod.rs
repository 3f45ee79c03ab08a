//! The stiff and extreme cases of plants, silk and particles, as functions: the tests assert them
//! on canonical parameters, and `sprig check` runs them on each scene's own.

pub mod particles;
pub mod plants;
pub mod silk;

/// A case to run later (through the check's time budget), by name.
pub type NamedCase<'a, T = CaseReport> = (&'static str, Box<dyn FnOnce() -> T + 'a>);

/// One extreme case's outcome: what was measured, the criterion, and whether it held.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct CaseReport {
    /// Short identifier, e.g. `silk.horizontal_release`.
    pub name: String,
    /// The pass criterion in words.
    pub criterion: String,
    /// Every metric measured, by name (SI units unless the name says otherwise).
    pub metrics: Vec<(String, f64)>,
    /// The metrics that broke their requirement.
    pub failures: Vec<String>,
    pub passed: bool,
}

impl CaseReport {
    pub fn new(name: impl Into<String>, criterion: impl Into<String>) -> Self {
        Self { name: name.into(), criterion: criterion.into(), metrics: Vec::new(), failures: Vec::new(), passed: true }
    }

    /// Records a metric.
    pub fn metric(&mut self, name: impl Into<String>, value: f64) -> &mut Self {
        self.metrics.push((name.into(), value));
        self
    }

    /// Records a metric that must satisfy `holds`; a failed (or non-finite) one fails the case.
    pub fn require(&mut self, name: impl Into<String>, value: f64, holds: bool) -> &mut Self {
        let name = name.into();
        if !(holds && value.is_finite()) {
            self.passed = false;
            self.failures.push(name.clone());
        }
        self.metric(name, value)
    }

    /// Whether one metric met its requirement (a case that could not run fails them all).
    pub fn metric_passed(&self, name: &str) -> bool {
        self.passed || (!self.failures.is_empty() && !self.failures.iter().any(|failed| failed == name))
    }

    /// Looks a metric up by name.
    pub fn get(&self, name: &str) -> Option<f64> {
        self.metrics.iter().find(|(key, _)| key == name).map(|&(_, value)| value)
    }
}

impl std::fmt::Display for CaseReport {
    fn fmt(&self, formatter: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(formatter, "{} {} ({})", if self.passed { "ok  " } else { "FAIL" }, self.name, self.criterion)?;
        for (name, value) in &self.metrics {
            write!(formatter, " {name}={value:.4e}")?;
        }
        Ok(())
    }
}
