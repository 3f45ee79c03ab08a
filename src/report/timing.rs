//! Wall-clock timing for the reports: repeated runs summarised by their median, minimum and
//! maximum (the median because the machine is shared and single runs are noisy).

use std::time::Instant;

/// Median, minimum and maximum of some wall times, in the unit they were given in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timings {
    pub median: f64,
    pub min: f64,
    pub max: f64,
}

impl Timings {
    /// The summary of `times` (at least one); the median of an even count is the upper middle.
    pub fn of(mut times: Vec<f64>) -> Self {
        times.sort_by(f64::total_cmp);
        Self { median: times[times.len() / 2], min: times[0], max: times[times.len() - 1] }
    }
}

/// The median of `values` (at least one), as [`Timings::of`] takes it.
pub fn median(values: Vec<f64>) -> f64 {
    Timings::of(values).median
}

/// Runs `work` `runs` times (at least once) after one warm-up and returns its last result and
/// the wall times of the timed runs in milliseconds.
pub fn time<T>(runs: usize, mut work: impl FnMut() -> T) -> (T, Timings) {
    let mut result = work();
    let mut times = Vec::with_capacity(runs);
    for _ in 0..runs.max(1) {
        let started = Instant::now();
        result = work();
        times.push(started.elapsed().as_secs_f64() * 1e3);
    }
    (result, Timings::of(times))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_median_of_an_even_count_is_the_upper_middle() {
        assert_eq!(Timings::of(vec![4.0, 1.0, 3.0, 2.0]), Timings { median: 3.0, min: 1.0, max: 4.0 });
        assert_eq!(median(vec![5.0, 1.0, 3.0]), 3.0);
    }
}
