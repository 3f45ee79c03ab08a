//! The check's time budget per scene: every phase and extreme case runs through [`Budget::run`],
//! which times it, and once the budget is spent cuts the case that was running (its long loops poll
//! [`expired`]) and skips the rest, each named with the reason as a failing metric. A check
//! therefore ends within about one step of its budget instead of running for as long as a scene's
//! sizes make it.

use std::cell::Cell;
use std::time::{Duration, Instant};

use serde::Serialize;

use super::metric::Metric;

thread_local! {
    /// The deadline of the case running on this thread. A thread-local rather than a parameter so
    /// that the cases' inner loops (shared with the tests, which run unbudgeted) need no new
    /// argument; every loop that polls it runs on the thread that called [`Budget::run`].
    static DEADLINE: Cell<Option<Instant>> = const { Cell::new(None) };
}

/// True once the running case's deadline has passed; false outside a budgeted run. Long loops of
/// the cases poll it once per frame and stop early (what they measured is then discarded).
pub fn expired() -> bool {
    DEADLINE.with(|deadline| deadline.get().is_some_and(|deadline| Instant::now() >= deadline))
}

/// How long one phase or case of a scene's check took, and why it was cut if it was.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CaseTiming {
    pub name: String,
    /// Wall seconds it ran (0 for one skipped because the budget was already spent).
    pub seconds: f64,
    /// Why it did not complete, when it did not.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cut: Option<String>,
}

/// The clock of one scene's check.
#[derive(Debug)]
pub struct Budget {
    limit: Option<Duration>,
    start: Instant,
    pub(super) timings: Vec<CaseTiming>,
}

impl Budget {
    /// A budget of `seconds` of wall time from now; `None` (or infinity) never cuts.
    pub fn new(seconds: Option<f64>) -> Self {
        let limit = seconds.filter(|s| s.is_finite()).map(|s| Duration::from_secs_f64(s.max(0.0)));
        Self { limit, start: Instant::now(), timings: Vec::new() }
    }

    fn deadline(&self) -> Option<Instant> {
        self.limit.map(|limit| self.start + limit)
    }

    fn limit_text(&self) -> String {
        self.limit.map_or_else(|| "no".into(), |limit| format!("{} s", limit.as_secs_f64()))
    }

    /// Runs `case` named `name` unless the budget is spent, timing it. `None` when it was skipped
    /// or cut, its outcome then replaced by the failing metric [`Self::cut_metrics`] reports.
    pub fn run<T>(&mut self, name: &str, case: impl FnOnce() -> T) -> Option<T> {
        let deadline = self.deadline();
        let elapsed = self.start.elapsed().as_secs_f64();
        if deadline.is_some_and(|deadline| Instant::now() >= deadline) {
            let cut = format!("not started: the time budget of {} was spent after {elapsed:.1} s", self.limit_text());
            self.timings.push(CaseTiming { name: name.into(), seconds: 0.0, cut: Some(cut) });
            return None;
        }
        let outer = DEADLINE.with(|cell| cell.replace(deadline));
        let started = Instant::now();
        let outcome = case();
        let seconds = started.elapsed().as_secs_f64();
        let over = expired();
        DEADLINE.with(|cell| cell.set(outer));
        let cut = over.then(|| {
            format!("cut after {seconds:.1} s: the time budget of {} ran out while it ran", self.limit_text())
        });
        let completed = cut.is_none();
        self.timings.push(CaseTiming { name: name.into(), seconds, cut });
        completed.then_some(outcome)
    }

    /// One failing metric per case that was cut or skipped, named after it, with the reason in the
    /// scene's timings.
    pub fn cut_metrics(&self) -> Vec<Metric> {
        let limit = self.limit.map_or(f64::INFINITY, |limit| limit.as_secs_f64());
        let mut metrics: Vec<Metric> = self
            .timings
            .iter()
            .filter(|timing| timing.cut.is_some())
            .map(|timing| Metric {
                name: format!("budget.cut: {}", timing.name),
                value: self.spent(),
                limit: Some(limit),
                unit: "s (case did not complete)",
                passed: false,
            })
            .collect();
        if let Some(metric) = metrics.first_mut() {
            // The first cut says how many more followed it, so the one-line verdict tells the scale.
            let more = self.timings.iter().filter(|t| t.cut.is_some()).count() - 1;
            if more > 0 {
                metric.name = format!("{} (and {more} more)", metric.name);
            }
        }
        metrics
    }

    /// Wall seconds since the budget started.
    pub fn spent(&self) -> f64 {
        self.start.elapsed().as_secs_f64()
    }

    /// The budget in seconds (infinite without one).
    pub fn limit_seconds(&self) -> f64 {
        self.limit.map_or(f64::INFINITY, |limit| limit.as_secs_f64())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_case_running_past_the_deadline_is_cut_and_the_rest_skipped_by_name() {
        let mut budget = Budget::new(Some(0.05));
        let first = budget.run("quick", || 1);
        assert_eq!(first, Some(1));
        // A loop polling the deadline the way the cases do: it stops soon after the budget.
        let mut iterations = 0u64;
        let cut = budget.run("endless", || {
            while !expired() {
                iterations += 1;
                std::thread::sleep(Duration::from_millis(1));
            }
        });
        assert_eq!(cut, None);
        assert!(iterations > 0);
        assert_eq!(budget.run("never started", || 3), None);
        assert!(!expired(), "outside a budgeted run nothing is expired");
        let names: Vec<_> = budget.cut_metrics().into_iter().map(|m| (m.name, m.passed)).collect();
        assert_eq!(
            names,
            vec![("budget.cut: endless (and 1 more)".to_string(), false), ("budget.cut: never started".into(), false)]
        );
        assert!(budget.timings[1].cut.as_deref().is_some_and(|why| why.starts_with("cut after")));
        assert!(budget.timings[2].cut.as_deref().is_some_and(|why| why.starts_with("not started")));
        assert!(budget.timings[0].cut.is_none());
    }

    #[test]
    fn without_a_budget_nothing_is_cut() {
        let mut budget = Budget::new(None);
        assert_eq!(budget.run("a", expired), Some(false));
        assert!(budget.cut_metrics().is_empty());
    }
}
