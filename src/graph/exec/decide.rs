//! Deciding nodes: a node is up to date when its key (from its inputs' hashes now) equals the one
//! its record holds and every file it recorded is still as it left it. The dry run and the check
//! decide every node and run none; a build decides each node once all it needs is done.

use std::collections::VecDeque;

use super::options::Mode;
use super::session::{Session, Status, key_files, key_parts};
use crate::graph::files::Hash;
use crate::graph::key::{self, Reason};
use crate::graph::plan::Node;
use crate::graph::report::{Event, Reporter};

impl Session<'_> {
    /// Fresh (`None`) or why not. `hashes` are the inputs' hashes in declared order.
    fn staleness(&self, node: &Node, hashes: &[Hash]) -> Option<Reason> {
        let (inputs, outputs) = key_files(node, hashes);
        let parts = key_parts(node, &inputs, &outputs);
        let record = self.state.get(&node.id);
        key::key_change(&parts, record).or_else(|| {
            let record = record?;
            key::check_files(record, |path| self.files.get(path))
        })
    }

    /// Dry run and check: decide every node in order, assuming a node that would run reproduces
    /// its recorded outputs (so what depends on it shows as "may run").
    pub(super) fn plan_only(&mut self, reporter: &Reporter) {
        for &index in &self.graph.order {
            if self.status[index] == Status::Excluded {
                continue;
            }
            let node = &self.graph.nodes[index];
            let waits_for =
                node.deps.iter().copied().find(|&dep| matches!(self.status[dep], Status::Pending | Status::Blocked));
            let hashes = self.input_hashes(node);
            let reason = hashes.as_ref().map(|hashes| self.staleness(node, hashes));
            match (reason, waits_for) {
                (Some(None), None) => {
                    self.status[index] = Status::UpToDate;
                    self.output_hashes[index] = self.recorded_output_hashes(node);
                    self.summary.up_to_date += 1;
                }
                (Some(None), Some(dep)) | (None, Some(dep)) => {
                    let reason = format!("{} would run first", self.graph.nodes[dep].id);
                    self.status[index] = Status::Blocked;
                    self.output_hashes[index] = self.recorded_output_hashes(node);
                    self.summary.maybe += 1;
                    match self.options.mode {
                        Mode::Check => {
                            reporter.event(&Event::Stale { node: &node.id, reason: &format!("behind: {reason}") })
                        }
                        _ => reporter.event(&Event::Planned { node: &node.id, reason: &reason, certain: false }),
                    }
                }
                (Some(Some(reason)), _) => {
                    self.status[index] = Status::Pending;
                    self.output_hashes[index] = self.recorded_output_hashes(node);
                    self.summary.pending += 1;
                    let reason = reason.to_string();
                    self.report_pending(reporter, node, &reason);
                }
                (None, None) => {
                    // An input without a hash and no pending producer: its producer never built.
                    self.status[index] = Status::Pending;
                    self.summary.pending += 1;
                    self.report_pending(reporter, node, "an input has never been built");
                }
            }
        }
    }

    /// A node the dry run would run, or the check finds stale.
    fn report_pending(&self, reporter: &Reporter, node: &Node, reason: &str) {
        match self.options.mode {
            Mode::Check => reporter.event(&Event::Stale { node: &node.id, reason }),
            _ => reporter.event(&Event::Planned { node: &node.id, reason, certain: true }),
        }
    }

    /// Decides a node whose dependencies are all done: skipped (something it needs failed), up to
    /// date, or queued to run.
    pub(super) fn decide(
        &mut self,
        index: usize,
        reporter: &Reporter,
        ready: &mut VecDeque<usize>,
        queued: &mut VecDeque<usize>,
    ) {
        let node = &self.graph.nodes[index];
        if let Some(dep) = self.blocked_by[index] {
            self.status[index] = Status::Blocked;
            self.summary.skipped += 1;
            let because = format!("{} failed", self.graph.nodes[dep].id);
            reporter.event(&Event::Skipped { node: &node.id, because: &because });
            reporter.advance(&node.id);
            self.release_dependents(index, Some(self.blocked_by[index].unwrap_or(index)), ready);
            return;
        }
        let reason = match self.input_hashes(node) {
            Some(hashes) => self.staleness(node, &hashes),
            None => Some(Reason::OutputUnusable("an input has no hash".into())),
        };
        match reason {
            None => {
                self.status[index] = Status::UpToDate;
                self.output_hashes[index] = self.recorded_output_hashes(node);
                self.summary.up_to_date += 1;
                reporter.advance(&node.id);
                self.release_dependents(index, None, ready);
            }
            Some(reason) => {
                self.status[index] = Status::Queued;
                reporter.event(&Event::Planned { node: &node.id, reason: &reason.to_string(), certain: true });
                queued.push_back(index);
            }
        }
    }

    /// One dependency of each dependent is done (`failed` names the node that failed, if any);
    /// dependents with nothing left to wait for are ready.
    pub(super) fn release_dependents(&mut self, index: usize, failed: Option<usize>, ready: &mut VecDeque<usize>) {
        for &dependent in &self.graph.nodes[index].dependents {
            if let Status::Waiting(count) = self.status[dependent] {
                if let Some(failed) = failed {
                    self.blocked_by[dependent].get_or_insert(failed);
                }
                self.status[dependent] = Status::Waiting(count - 1);
                if count == 1 {
                    ready.push_back(dependent);
                }
            }
        }
    }
}
