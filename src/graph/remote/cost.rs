//! Whether asking the cache is worth it for a node: a read-only build converts locally when a
//! conversion is predicted to cost less than a download, so a project of tiny assets is never
//! slower with the cache than without it (docs/remote-cache.md, "Cheap nodes").
//!
//! Per stage, the cost of converting is a rate per input byte: measured on this machine when the
//! build converted nodes of that stage, else as the entries report it (the uploader's measured
//! duration, in the `ActionResult`'s execution metadata). A download's cost is the mean of what
//! this build's downloads took (lookup, verification and write): a mean, because one stalled
//! request must not send costly nodes to local conversion. Until both are known the
//! build asks. Of the nodes it would convert, the [`FIRST_PROBE`]th asks anyway, then the one
//! twice as many after it, and so on, so that the download estimate follows the server (a first
//! download also pays for the connection) for a number of requests that grows with the log of the
//! nodes.

use std::collections::HashMap;
use std::time::Duration;

/// Of the nodes the model would convert, this-many-th asks the cache anyway; each probe doubles
/// the gap to the next.
pub const FIRST_PROBE: u32 = 16;

/// What to do with a node.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Choice {
    /// Look the node up in the cache (and download it on a hit).
    Ask,
    /// Convert it here without asking: predicted to be cheaper than a download.
    Convert,
}

/// Nanoseconds and input bytes, summed over a stage's observed nodes.
#[derive(Debug, Default, Clone, Copy)]
struct Rate {
    nanos: f64,
    bytes: f64,
}

impl Rate {
    fn add(&mut self, took: Duration, input_bytes: u64) {
        self.nanos += took.as_nanos() as f64;
        self.bytes += input_bytes.max(1) as f64;
    }

    fn predict(&self, input_bytes: u64) -> f64 {
        self.nanos / self.bytes * input_bytes.max(1) as f64
    }
}

#[derive(Debug, Default)]
struct StageCost {
    /// Measured by this build's own conversions: preferred, since this machine is what the choice
    /// is about.
    here: Option<Rate>,
    /// From the durations the cache's entries report.
    reported: Option<Rate>,
}

/// The running estimates of one build.
#[derive(Debug, Default)]
pub struct CostModel {
    stages: HashMap<String, StageCost>,
    /// Summed over this build's downloads, and their count.
    download_nanos: f64,
    downloads: u32,
    /// Nodes the model would convert since the last probe, and the gap before the next (0: not
    /// probed yet).
    would_convert: u32,
    probe_gap: u32,
}

impl CostModel {
    /// The choice for a node of `stage` whose inputs hold `input_bytes`.
    pub fn choose(&mut self, stage: &str, input_bytes: u64) -> Choice {
        if self.downloads == 0 {
            return Choice::Ask;
        }
        let download = self.download_nanos / f64::from(self.downloads);
        let Some(rate) = self.stages.get(stage).and_then(|cost| cost.here.or(cost.reported)) else {
            return Choice::Ask;
        };
        if rate.predict(input_bytes) >= download {
            return Choice::Ask;
        }
        self.would_convert += 1;
        let gap = self.probe_gap.max(FIRST_PROBE);
        if self.would_convert < gap {
            return Choice::Convert;
        }
        self.would_convert = 0;
        self.probe_gap = gap.saturating_mul(2);
        Choice::Ask
    }

    /// This build converted a node of `stage` in `took`.
    pub fn converted_here(&mut self, stage: &str, input_bytes: u64, took: Duration) {
        self.stage(stage).here.get_or_insert_with(Rate::default).add(took, input_bytes);
    }

    /// An entry says its node of `stage` took this long to convert where it was made.
    pub fn reported(&mut self, stage: &str, input_bytes: u64, took: Duration) {
        self.stage(stage).reported.get_or_insert_with(Rate::default).add(took, input_bytes);
    }

    /// This build downloaded a node in `took`.
    pub fn downloaded(&mut self, took: Duration) {
        self.download_nanos += took.as_nanos() as f64;
        self.downloads = self.downloads.saturating_add(1);
    }

    fn stage(&mut self, stage: &str) -> &mut StageCost {
        self.stages.entry(stage.to_owned()).or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: Duration = Duration::from_millis(1);

    #[test]
    fn asks_until_both_costs_are_known() {
        let mut model = CostModel::default();
        assert_eq!(model.choose("sdf", 4096), Choice::Ask);
        model.reported("sdf", 4096, MS / 10);
        assert_eq!(model.choose("sdf", 4096), Choice::Ask, "no download measured yet");
        let mut other = CostModel::default();
        other.downloaded(2 * MS);
        assert_eq!(other.choose("sdf", 4096), Choice::Ask, "no conversion cost known");
    }

    #[test]
    fn converts_what_is_cheaper_than_a_download_and_asks_for_the_rest() {
        let mut model = CostModel::default();
        model.downloaded(2 * MS);
        // 1 ms per 4 KiB: a 4 KiB node (1 ms) is cheaper than the 2 ms download, a 64 KiB one
        // (16 ms) is not, nor is a node of a stage never seen.
        model.reported("sdf", 4096, MS);
        assert_eq!(model.choose("sdf", 4096), Choice::Convert);
        assert_eq!(model.choose("sdf", 65536), Choice::Ask);
        assert_eq!(model.choose("plant", 10), Choice::Ask);
        // This machine's own measurement wins over the reported one: here it is 10 ms per 4 KiB.
        model.converted_here("sdf", 4096, 10 * MS);
        assert_eq!(model.choose("sdf", 4096), Choice::Ask);
    }

    #[test]
    fn cheap_nodes_still_ask_at_doubling_gaps() {
        let mut model = CostModel::default();
        model.downloaded(2 * MS);
        model.converted_here("sdf", 100, MS / 10);
        let asked: Vec<u32> = (1..=1000).filter(|_| model.choose("sdf", 100) == Choice::Ask).collect();
        // The 16th, then 32 and 64 and 128 and 256 nodes later.
        assert_eq!(asked, [16, 48, 112, 240, 496]);
    }

    #[test]
    fn the_download_estimate_is_the_mean() {
        let mut model = CostModel::default();
        model.downloaded(8 * MS);
        model.downloaded(4 * MS);
        model.downloaded(6 * MS);
        // 6 ms: a 5.9 ms conversion is cheaper, a 6.1 ms one is not.
        model.converted_here("a", 1000, Duration::from_micros(5900));
        model.converted_here("b", 1000, Duration::from_micros(6100));
        assert_eq!(model.choose("a", 1000), Choice::Convert);
        assert_eq!(model.choose("b", 1000), Choice::Ask);
    }
}
