//! Whether asking the cache is worth it for a node: a read-only build converts locally when a
//! conversion is predicted to cost less than a download, so a project of tiny assets is never
//! slower with the cache than without it (docs/remote-cache.md, "Cheap nodes").
//!
//! Per stage, the cost of converting is a rate per input byte: measured on this machine when the
//! build converted nodes of that stage, else as the entries report it (the uploader's measured
//! duration, in the `ActionResult`'s execution metadata), shared by the `-j` jobs that convert at
//! once. A download's cost is what it costs the build with many in flight: the time the build had
//! requests in flight divided by the lookups answered in it, or the fastest single download (lookup,
//! verification and write) if that is less. Over a network a lookup mostly waits, so many overlap:
//! 40 ms of round trips with 16 in flight cost a node 2.5 ms. The errors are not alike: converting a
//! costly node by mistake can cost seconds, downloading a cheap one costs a millisecond, so the
//! estimate leans towards the cache: a first download that also paid for the connection, or one
//! that met a stalled server, must not send costly nodes to local conversion (a mean did, at load
//! 12: 993 of 1,000 fields of 256 px converted locally, x0.57). Until both are known the
//! build asks. Of the nodes it would convert, the [`FIRST_PROBE`]th asks anyway, then the one
//! twice as many after it, and so on, so that the download estimate follows the server (a first
//! download also pays for the connection) for a number of requests that grows with the log of the
//! nodes.
//!
//! Local jobs never wait on the network while there is work the cache will not reach soon: the
//! cache is asked for queued nodes from the front, and an idle local job converts one from the back
//! when it would be done before the cache could answer for it ([`CostModel::race`]: the lookups
//! ahead of it, `--remote-jobs` at a time, each taking as long as lookups have been answering in).
//! Before the first answer nothing is measured; an idle job then converts a node only if at least
//! two whole windows of lookups are ahead of it. The last nodes are not asked for once the local jobs
//! would convert all that is left before an answer came ([`CostModel::choose`]).

use std::collections::{HashMap, HashSet};
use std::time::Duration;

fn nanos(value: f64) -> Duration {
    Duration::from_nanos(value as u64)
}

/// A mean that follows the last few values: the first, then a quarter of the way to each next.
fn running_mean(mean: Option<f64>, value: Duration) -> f64 {
    let value = value.as_nanos() as f64;
    mean.map_or(value, |mean| mean + (value - mean) / 4.0)
}

/// Where a node the cache was not asked for stands: how many such nodes are queued ahead of it,
/// the tasks on the request threads not answered, `--remote-jobs`, and the local jobs running.
#[derive(Debug, Clone, Copy)]
pub struct Backlog {
    pub ahead: usize,
    pub in_flight: usize,
    pub remote_jobs: usize,
    pub running: usize,
}

/// Of the nodes the model would convert, this-many-th asks the cache anyway; each probe doubles
/// the gap to the next.
pub const FIRST_PROBE: u32 = 16;

/// What to do with a node.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Choice {
    /// Look the node up in the cache (and download it on a hit).
    Ask,
    /// Convert it here without asking: predicted to be cheaper than a download. The two estimates,
    /// per node with the build's jobs and requests in flight.
    Convert { download: Duration, convert: Duration },
    /// Convert it here without asking: a local job would be done with it before the cache could
    /// answer for it. The two estimates (when the cache's answer would come, and how long the
    /// node and those the local jobs convert before it take), or `None` before anything was
    /// measured.
    Sooner { answer: Option<Duration>, convert: Option<Duration> },
}

impl Choice {
    /// Why a node was converted without asking, in words (for `--explain` and the JSON events).
    pub fn reason(&self) -> Option<String> {
        let ms = |duration: &Duration| duration.as_secs_f64() * 1e3;
        match self {
            Choice::Ask => None,
            Choice::Convert { download, convert } => Some(format!(
                "the cache is slower than converting this stage (est. {:.3} ms vs {:.3} ms a node)",
                ms(download),
                ms(convert)
            )),
            Choice::Sooner { answer: Some(answer), convert: Some(convert) } => Some(format!(
                "converting here is sooner than the cache could answer (est. {:.3} ms vs {:.3} ms)",
                ms(answer),
                ms(convert)
            )),
            Choice::Sooner { .. } => Some("converted while the cache's first answers were awaited".to_owned()),
        }
    }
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
    /// The fastest of this build's downloads.
    download_nanos: Option<f64>,
    /// What a lookup costs with many in flight: time with requests in flight per lookup answered.
    overlapped_nanos: Option<f64>,
    /// How long lookups take from being asked to being answered: a running mean that follows the
    /// last few (the connections' first requests are slower).
    answer_nanos: Option<f64>,
    /// The processor time a lookup costs this process (its request thread's: reading, verifying,
    /// writing), a running mean.
    lookup_cpu_nanos: Option<f64>,
    /// Conversions that run at once (`-j`) and requests in flight (`--remote-jobs`); 0 is taken
    /// as 1.
    local_jobs: u32,
    remote_jobs: u32,
    /// Nodes the model would convert since the last probe, and the gap before the next (0: not
    /// probed yet).
    would_convert: u32,
    probe_gap: u32,
}

impl CostModel {
    /// A model for a build converting `local_jobs` nodes at once, with up to `remote_jobs`
    /// requests in flight.
    pub fn new(local_jobs: usize, remote_jobs: usize) -> Self {
        let count = |jobs: usize| u32::try_from(jobs).unwrap_or(u32::MAX);
        Self { local_jobs: count(local_jobs), remote_jobs: count(remote_jobs), ..Self::default() }
    }

    /// The choice for a node of `stage` whose inputs hold `input_bytes`, with `left` nodes (this
    /// one among them) queued and not yet asked for.
    pub fn choose(&mut self, stage: &str, input_bytes: u64, left: usize) -> Choice {
        let Some(rate) = self.rate(stage) else { return Choice::Ask };
        let convert = rate.predict(input_bytes) / f64::from(self.local_jobs.max(1));
        // The local jobs would have converted everything left before an answer came back.
        let all_left = convert * left as f64;
        if let Some(answer) = self.answer_nanos
            && all_left < answer
        {
            return Choice::Sooner { answer: Some(nanos(answer)), convert: Some(nanos(all_left)) };
        }
        let Some(fastest) = self.download_nanos else { return Choice::Ask };
        // The lookups' share while the request threads are all busy: at the first answers, the
        // measured overlap is still mostly the wait for them.
        let shared = self.answer_nanos.map_or(f64::INFINITY, |answer| answer / f64::from(self.remote_jobs.max(1)));
        let download = self.overlapped_nanos.map_or(fastest, |overlapped| overlapped.min(fastest)).min(shared);
        if convert >= download {
            return Choice::Ask;
        }
        self.would_convert += 1;
        let gap = self.probe_gap.max(FIRST_PROBE);
        if self.would_convert < gap {
            return Choice::Convert { download: nanos(download), convert: nanos(convert) };
        }
        self.would_convert = 0;
        self.probe_gap = gap.saturating_mul(2);
        Choice::Ask
    }

    /// Whether a local job that would otherwise wait converts a queued node of `stage` the cache
    /// was not asked for: the cache answers for it once the lookups in flight and those of the
    /// nodes ahead of it are answered, `remote_jobs` at a time, each taking as long as answers have
    /// been taking. Before both that and the stage's cost are known, it does when at least two
    /// whole windows of lookups are ahead of it (a conversion costlier than expected then still
    /// has the time of two rounds of answers). Never when the lookups in flight keep the processors
    /// busy (a cache near by is bound by verifying and writing, not by the network): a job more
    /// would only slow them down.
    pub fn race(&self, stage: &str, input_bytes: u64, backlog: Backlog) -> Option<Choice> {
        let remote_jobs = backlog.remote_jobs.max(1);
        let (Some(answer), Some(rate)) = (self.answer_nanos, self.rate(stage)) else {
            return (backlog.ahead >= 2 * remote_jobs).then_some(Choice::Sooner { answer: None, convert: None });
        };
        if let Some(cpu) = self.lookup_cpu_nanos {
            // Processors the lookups in flight keep busy, and the jobs' with this one.
            let busy = backlog.in_flight as f64 * cpu / answer + (backlog.running + 1) as f64;
            if busy > f64::from(self.local_jobs.max(1)) + 0.5 {
                return None;
            }
        }
        let cache = ((backlog.ahead + backlog.in_flight) as f64 / remote_jobs as f64 + 1.0) * answer;
        let convert = rate.predict(input_bytes);
        (convert < cache).then(|| Choice::Sooner { answer: Some(nanos(cache)), convert: Some(nanos(convert)) })
    }

    /// A lookup was answered (hit or miss) `took` after it was asked for.
    pub fn answered_in(&mut self, took: Duration) {
        self.answer_nanos = Some(running_mean(self.answer_nanos, took));
    }

    /// A lookup cost its request thread `took` of processor time.
    pub fn lookup_cpu(&mut self, took: Duration) {
        self.lookup_cpu_nanos = Some(running_mean(self.lookup_cpu_nanos, took));
    }

    fn rate(&self, stage: &str) -> Option<Rate> {
        self.stages.get(stage).and_then(|cost| cost.here.or(cost.reported))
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
        let nanos = took.as_nanos() as f64;
        self.download_nanos = Some(self.download_nanos.map_or(nanos, |fastest| fastest.min(nanos)));
    }

    /// The build has had requests in flight for `busy` in all, in which `lookups` were answered.
    pub fn overlapped(&mut self, busy: Duration, lookups: u64) {
        if lookups > 0 {
            self.overlapped_nanos = Some(busy.as_nanos() as f64 / lookups as f64);
        }
    }

    fn stage(&mut self, stage: &str) -> &mut StageCost {
        self.stages.entry(stage.to_owned()).or_default()
    }
}

/// `HEAD`s that find nothing before a build sends blobs without asking.
pub const HEAD_TRIAL: u32 = 8;

/// Whether an upload asks before sending a blob. A `HEAD` saves the `PUT` of a blob the server
/// has, and is a request more for one it lacks. A build asks while at least a quarter of the
/// answers find the blob; past the first [`HEAD_TRIAL`] answers with fewer (a cold fill, where
/// every blob is new) it sends without asking, and asks again at doubling gaps in case the server
/// starts having them. A blob this build already sent or found is neither asked for nor sent again
/// (outputs repeat across nodes).
#[derive(Debug, Default)]
pub struct HeadPolicy {
    asked: u32,
    found: u32,
    sent_unasked: u32,
    gap: u32,
    known: HashSet<String>,
}

impl HeadPolicy {
    /// The server has this blob: this build sent it, or a `HEAD` found it.
    pub fn knows(&self, hash: &str) -> bool {
        self.known.contains(hash)
    }

    pub fn remember(&mut self, hash: &str) {
        self.known.insert(hash.to_owned());
    }

    pub fn should_ask(&mut self) -> bool {
        if self.asked < HEAD_TRIAL || self.found.saturating_mul(4) >= self.asked {
            return true;
        }
        self.sent_unasked += 1;
        let gap = self.gap.max(HEAD_TRIAL);
        if self.sent_unasked < gap {
            return false;
        }
        self.sent_unasked = 0;
        self.gap = gap.saturating_mul(2);
        true
    }

    /// A `HEAD` found the blob (`true`) or not.
    pub fn answered(&mut self, found: bool) {
        self.asked = self.asked.saturating_add(1);
        self.found = self.found.saturating_add(u32::from(found));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cold_fill_stops_asking_and_a_warm_server_keeps_being_asked() {
        let mut cold = HeadPolicy::default();
        let mut asked = Vec::new();
        for blob in 1..=100 {
            if cold.should_ask() {
                asked.push(blob);
                cold.answered(false);
            }
        }
        // The 8 trial answers, then the 8th, 16th and 32nd blobs sent after them.
        assert_eq!(asked, [1, 2, 3, 4, 5, 6, 7, 8, 16, 32, 64]);
        let mut warm = HeadPolicy::default();
        for blob in 0..100 {
            assert!(warm.should_ask());
            // A quarter found is enough to keep asking.
            warm.answered(blob % 4 == 0);
        }
        assert!(!warm.knows("ab"));
        warm.remember("ab");
        assert!(warm.knows("ab"));
    }

    const MS: Duration = Duration::from_millis(1);
    /// Nodes left to ask for: many, so the end game does not apply.
    const LEFT: usize = 1000;

    /// `ahead` nodes before one, 16 lookups in flight of 16, no local job running.
    fn backlog(ahead: usize) -> Backlog {
        Backlog { ahead, in_flight: 16, remote_jobs: 16, running: 0 }
    }

    #[test]
    fn asks_until_both_costs_are_known() {
        let mut model = CostModel::default();
        assert_eq!(model.choose("sdf", 4096, LEFT), Choice::Ask);
        model.reported("sdf", 4096, MS / 10);
        assert_eq!(model.choose("sdf", 4096, LEFT), Choice::Ask, "no download measured yet");
        let mut other = CostModel::default();
        other.downloaded(2 * MS);
        assert_eq!(other.choose("sdf", 4096, LEFT), Choice::Ask, "no conversion cost known");
    }

    #[test]
    fn converts_what_is_cheaper_than_a_download_and_asks_for_the_rest() {
        let mut model = CostModel::default();
        model.downloaded(2 * MS);
        // 1 ms per 4 KiB: a 4 KiB node (1 ms) is cheaper than the 2 ms download, a 64 KiB one
        // (16 ms) is not, nor is a node of a stage never seen.
        model.reported("sdf", 4096, MS);
        assert_eq!(model.choose("sdf", 4096, LEFT), Choice::Convert { download: 2 * MS, convert: MS });
        assert_eq!(model.choose("sdf", 65536, LEFT), Choice::Ask);
        assert_eq!(model.choose("plant", 10, LEFT), Choice::Ask);
        // This machine's own measurement wins over the reported one: here it is 10 ms per 4 KiB.
        model.converted_here("sdf", 4096, 10 * MS);
        assert_eq!(model.choose("sdf", 4096, LEFT), Choice::Ask);
    }

    #[test]
    fn cheap_nodes_still_ask_at_doubling_gaps() {
        let mut model = CostModel::default();
        model.downloaded(2 * MS);
        model.converted_here("sdf", 100, MS / 10);
        let asked: Vec<u32> = (1..=1000).filter(|_| model.choose("sdf", 100, LEFT) == Choice::Ask).collect();
        // The 16th, then 32 and 64 and 128 and 256 nodes later.
        assert_eq!(asked, [16, 48, 112, 240, 496]);
    }

    #[test]
    fn the_download_estimate_is_the_fastest_download() {
        let mut model = CostModel::default();
        model.downloaded(80 * MS);
        model.downloaded(6 * MS);
        model.downloaded(9 * MS);
        // 6 ms, however slow the first (connecting) one was: a 5.9 ms conversion is cheaper, a
        // 6.1 ms one is not.
        model.converted_here("a", 1000, Duration::from_micros(5900));
        model.converted_here("b", 1000, Duration::from_micros(6100));
        assert!(matches!(model.choose("a", 1000, LEFT), Choice::Convert { .. }));
        assert_eq!(model.choose("b", 1000, LEFT), Choice::Ask);
    }

    #[test]
    fn overlapped_downloads_cost_their_share_and_jobs_share_conversions() {
        // 40 ms a lookup (two 20 ms round trips), but 16 in flight: 2.5 ms each.
        let mut model = CostModel::new(2, 16);
        model.downloaded(40 * MS);
        model.overlapped(100 * MS, 40);
        // 4 ms on one core, 2 ms a node with 2 jobs: cheaper than 2.5 ms; 6 ms (3 a node) is not.
        model.converted_here("small", 1000, 4 * MS);
        model.converted_here("large", 1000, 6 * MS);
        let choice = model.choose("small", 1000, LEFT);
        assert_eq!(choice, Choice::Convert { download: MS * 5 / 2, convert: 2 * MS });
        assert_eq!(
            choice.reason().as_deref(),
            Some("the cache is slower than converting this stage (est. 2.500 ms vs 2.000 ms a node)")
        );
        assert_eq!(model.choose("large", 1000, LEFT), Choice::Ask);
        // A single download faster than the overlapped share (loopback, little in flight) wins.
        model.downloaded(MS);
        assert_eq!(model.choose("small", 1000, LEFT), Choice::Ask);
        assert_eq!(Choice::Ask.reason(), None);
    }

    #[test]
    fn the_first_answer_of_many_in_flight_counts_as_their_share() {
        // 16 lookups asked at once, the first answered after 640 ms (400 of them downloading):
        // alone that is 400 ms a node, but all 16 are answered in about that time, 40 ms each,
        // less than the 50 ms a node costs 2 jobs.
        let mut model = CostModel::new(2, 16);
        model.downloaded(400 * MS);
        model.overlapped(640 * MS, 1);
        model.converted_here("sdf", 1000, 100 * MS);
        assert_eq!(model.choose("sdf", 1000, LEFT), Choice::Convert { download: 400 * MS, convert: 50 * MS });
        model.answered_in(640 * MS);
        assert_eq!(model.choose("sdf", 1000, LEFT), Choice::Ask);
    }

    #[test]
    fn an_idle_job_converts_what_the_cache_would_answer_for_later() {
        let mut model = CostModel::new(2, 16);
        // Nothing measured: only a node two windows of lookups away (16 at a time).
        assert_eq!(model.race("sdf", 100, backlog(31)), None);
        let warm_up = model.race("sdf", 100, backlog(32));
        assert_eq!(warm_up, Some(Choice::Sooner { answer: None, convert: None }));
        assert_eq!(
            warm_up.and_then(|choice| choice.reason()).as_deref(),
            Some("converted while the cache's first answers were awaited")
        );
        // Answers take 20 ms, then 60: a running mean of 30 ms. With 16 in flight and none ahead,
        // the cache answers in two rounds, 60 ms; a 5 ms conversion is sooner, a 100 ms one only
        // once 22 nodes are ahead of it (38 lookups before its own: 101.25 ms; with 21, 99.4 ms).
        model.answered_in(20 * MS);
        model.answered_in(60 * MS);
        model.converted_here("sdf", 100, 5 * MS);
        model.converted_here("big", 100, 100 * MS);
        let sooner = model.race("sdf", 100, backlog(0));
        assert_eq!(sooner, Some(Choice::Sooner { answer: Some(60 * MS), convert: Some(5 * MS) }));
        assert_eq!(
            sooner.and_then(|choice| choice.reason()).as_deref(),
            Some("converting here is sooner than the cache could answer (est. 60.000 ms vs 5.000 ms)")
        );
        assert_eq!(model.race("big", 100, backlog(0)), None);
        assert_eq!(model.race("big", 100, backlog(21)), None);
        assert!(model.race("big", 100, backlog(22)).is_some());
        // A stage not converted here yet: the warm-up's rule again.
        assert_eq!(model.race("plant", 100, backlog(3)), None);
        // Lookups costing 1 ms of processor time each, answered in 30 ms, 16 in flight: half a
        // processor; with this job 1.53 of the 2.5 allowed with 2 jobs, with another running 2.53.
        model.lookup_cpu(MS);
        assert!(model.race("sdf", 100, backlog(0)).is_some());
        assert_eq!(model.race("sdf", 100, Backlog { running: 1, ..backlog(0) }), None);
        // At 4 ms each (1 + 12 / 4) the lookups alone keep 2.13 processors busy: no job more.
        model.lookup_cpu(13 * MS);
        assert_eq!(model.race("sdf", 100, backlog(0)), None);
    }

    #[test]
    fn the_last_nodes_are_not_asked_for_once_the_jobs_would_be_done_first() {
        // 4 ms a node on one job, 2 ms with 2 jobs; a download costs 1 ms, answers take 20 ms.
        let mut model = CostModel::new(2, 16);
        model.converted_here("sdf", 100, 4 * MS);
        model.downloaded(MS);
        assert_eq!(model.choose("sdf", 100, 5), Choice::Ask, "no answer timed yet");
        model.answered_in(20 * MS);
        // 10 nodes left take the jobs 20 ms: as long as an answer, so the cache is asked; with 9
        // left they are done in 18 ms.
        assert_eq!(model.choose("sdf", 100, 10), Choice::Ask);
        let end = model.choose("sdf", 100, 9);
        assert_eq!(end, Choice::Sooner { answer: Some(20 * MS), convert: Some(18 * MS) });
        assert_eq!(
            end.reason().as_deref(),
            Some("converting here is sooner than the cache could answer (est. 20.000 ms vs 18.000 ms)")
        );
    }
}
