//! What a build tells its user: a progress bar on a terminal, nothing but problems and the summary
//! line otherwise, `--explain` lines, and with `--message-format json` one JSON object per event on
//! stdout for CI.

use std::io::{IsTerminal, Write};
use std::time::Duration;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde::Serialize;

/// How messages are written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum MessageFormat {
    #[default]
    Human,
    Json,
}

/// One output in a `finished` event.
#[derive(Debug, Serialize)]
pub struct OutputHash {
    pub path: String,
    pub hash: String,
}

/// Counts that end a run.
#[derive(Debug, Default, Clone, PartialEq, Eq, Serialize)]
pub struct Summary {
    /// Nodes whose outputs came from the remote cache.
    pub downloaded: usize,
    pub built: usize,
    pub up_to_date: usize,
    pub failed: usize,
    /// Not run because something they need failed.
    pub skipped: usize,
    /// Dry run and check: nodes that would run.
    pub pending: usize,
    /// Dry run and check: nodes that run only if what they need changes its bytes.
    pub maybe: usize,
    pub unused: usize,
    /// The nodes built or downloaded, in completion order (for tests and callers; not in JSON events).
    #[serde(skip)]
    pub built_nodes: Vec<String>,
    /// Nodes this run had to decide: the selection on the ordinary path, those a change concerns
    /// on the change path, none on a no-op (for tests and measurements; not in JSON events).
    #[serde(skip)]
    pub decided: usize,
    /// The most requests to the remote cache in flight at once (for tests and measurements; not
    /// in JSON events).
    #[serde(skip)]
    pub peak_remote_requests: usize,
}

/// Something that happened, in the order it happened.
#[derive(Debug, Serialize)]
#[serde(tag = "event", rename_all = "kebab-case")]
pub enum Event<'a> {
    /// The build's extent, once planning is done.
    Plan {
        nodes: usize,
        selected: usize,
        unused: &'a [String],
    },
    /// A node will run (`certain`) or may run once what it needs is rebuilt.
    Planned {
        node: &'a str,
        reason: &'a str,
        certain: bool,
    },
    Started {
        node: &'a str,
    },
    Finished {
        node: &'a str,
        duration_ms: f64,
        outputs: Vec<OutputHash>,
        warnings: &'a [String],
        /// With a remote cache: why this node was converted without asking it (the cost model).
        #[serde(skip_serializing_if = "Option::is_none")]
        converted_locally: Option<&'a str>,
    },
    /// A node's outputs came from the remote cache, verified, instead of converting; with the
    /// warnings its conversion gave where the entry was made, repeated here.
    Downloaded {
        node: &'a str,
        duration_ms: f64,
        bytes: u64,
        outputs: Vec<OutputHash>,
        warnings: &'a [String],
    },
    Failed {
        node: &'a str,
        stage: &'a str,
        asset: &'a str,
        error: &'a str,
    },
    Skipped {
        node: &'a str,
        because: &'a str,
    },
    /// `--check`: an output that is missing or differs from what its node built.
    Stale {
        node: &'a str,
        reason: &'a str,
    },
    /// Another run holds `build-out/` (its pid when known); this one waits for it.
    Waiting {
        pid: Option<u32>,
        message: &'a str,
    },
    /// Something the user should know that is not a node's business (an ignored state file).
    Note {
        message: &'a str,
    },
    Summary {
        summary: &'a Summary,
        duration_ms: f64,
        mode: &'a str,
    },
}

/// Writes events for the user.
pub struct Reporter {
    format: MessageFormat,
    explain: bool,
    bar: Option<ProgressBar>,
    /// Nodes a bar counts (the selection); dry runs and checks show no bar.
    total: u64,
    silent: bool,
}

impl std::fmt::Debug for Reporter {
    fn fmt(&self, formatter: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        formatter.debug_struct("Reporter").field("format", &self.format).field("explain", &self.explain).finish()
    }
}

impl Reporter {
    pub fn new(format: MessageFormat, explain: bool) -> Self {
        Self { format, explain, bar: None, total: 0, silent: false }
    }

    /// Writes nothing (for callers that read the summary, and tests).
    pub fn silent() -> Self {
        Self { silent: true, ..Self::new(MessageFormat::Human, false) }
    }

    /// Shows a bar over `total` nodes when stderr is a terminal and messages are for humans.
    pub fn start_bar(&mut self, total: usize) {
        self.total = total as u64;
        if self.format == MessageFormat::Human && std::io::stderr().is_terminal() && total > 0 {
            let bar = ProgressBar::with_draw_target(Some(self.total), ProgressDrawTarget::stderr());
            bar.set_style(
                ProgressStyle::with_template("{spinner} [{elapsed}] {bar:30} {pos}/{len} {wide_msg}")
                    .unwrap_or_else(|_| ProgressStyle::default_bar()),
            );
            bar.enable_steady_tick(Duration::from_millis(120));
            self.bar = Some(bar);
        }
    }

    /// One more node decided or done.
    pub fn advance(&self, message: &str) {
        if let Some(bar) = &self.bar {
            bar.inc(1);
            bar.set_message(message.to_owned());
        }
    }

    pub fn finish_bar(&mut self) {
        if let Some(bar) = self.bar.take() {
            bar.finish_and_clear();
        }
    }

    pub fn event(&self, event: &Event<'_>) {
        if self.silent {
            return;
        }
        match self.format {
            MessageFormat::Json => {
                if let Ok(line) = serde_json::to_string(event) {
                    let mut out = std::io::stdout().lock();
                    let _ = writeln!(out, "{line}");
                }
            }
            MessageFormat::Human => self.human(event),
        }
    }

    fn human(&self, event: &Event<'_>) {
        match event {
            Event::Planned { node, reason, certain } if self.explain => {
                let line = if *certain { format!("{node}: {reason}") } else { format!("{node}: may run: {reason}") };
                self.println(&line);
            }
            Event::Finished { node, warnings, converted_locally, .. } => {
                if self.explain
                    && let Some(reason) = converted_locally
                {
                    self.println(&format!("{node}: converted locally: {reason}"));
                }
                for warning in *warnings {
                    self.eprintln(&format!("sprig: warning: {node}: {warning}"));
                }
            }
            Event::Downloaded { node, bytes, warnings, .. } => {
                if self.explain {
                    self.println(&format!("{node}: downloaded from the remote cache ({bytes} bytes)"));
                }
                for warning in *warnings {
                    self.eprintln(&format!("sprig: warning: {node}: {warning}"));
                }
            }
            Event::Failed { node, stage, asset, error } => {
                self.eprintln(&format!("sprig: error: {node} ({asset}, stage {stage}): {error}"));
            }
            Event::Skipped { node, because } if self.explain => self.println(&format!("{node}: skipped: {because}")),
            Event::Stale { node, reason } => self.println(&format!("stale: {node}: {reason}")),
            Event::Waiting { message, .. } | Event::Note { message } => self.eprintln(&format!("sprig: {message}")),
            Event::Summary { summary, mode, .. } => self.println(&summary_line(summary, mode)),
            _ => {}
        }
    }

    fn println(&self, line: &str) {
        match &self.bar {
            Some(bar) => bar.suspend(|| println!("{line}")),
            None => println!("{line}"),
        }
    }

    fn eprintln(&self, line: &str) {
        match &self.bar {
            Some(bar) => bar.suspend(|| eprintln!("{line}")),
            None => eprintln!("{line}"),
        }
    }
}

/// A duration as events give it: milliseconds, to the microsecond.
pub fn millis(duration: Duration) -> f64 {
    (duration.as_secs_f64() * 1e6).round() / 1e3
}

/// `12 built, 40 up to date, 1 failed`, plus what else there is to say.
pub fn summary_line(summary: &Summary, mode: &str) -> String {
    let mut parts = Vec::new();
    match mode {
        "dry-run" => {
            parts.push(format!("{} to build", summary.pending));
            if summary.maybe > 0 {
                parts.push(format!("{} may need building", summary.maybe));
            }
            parts.push(format!("{} up to date", summary.up_to_date));
        }
        "check" => {
            parts.push(format!("{} stale", summary.pending));
            if summary.maybe > 0 {
                parts.push(format!("{} behind a stale node", summary.maybe));
            }
            parts.push(format!("{} up to date", summary.up_to_date));
        }
        _ => {
            if summary.downloaded > 0 {
                parts.push(format!("{} downloaded", summary.downloaded));
            }
            parts.push(format!("{} built", summary.built));
            parts.push(format!("{} up to date", summary.up_to_date));
            if summary.failed > 0 {
                parts.push(format!("{} failed", summary.failed));
            }
            if summary.skipped > 0 {
                parts.push(format!("{} skipped", summary.skipped));
            }
        }
    }
    let mut line = parts.join(", ");
    if summary.unused > 0 {
        line.push_str(&format!("; {} unused (no selected scene needs them; --all builds them)", summary.unused));
    }
    line
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_summary_line_reads_as_documented() {
        let summary = Summary { built: 12, up_to_date: 40, failed: 1, ..Summary::default() };
        assert_eq!(summary_line(&summary, "build"), "12 built, 40 up to date, 1 failed");
        let summary = Summary { downloaded: 30, built: 2, up_to_date: 40, ..Summary::default() };
        assert_eq!(summary_line(&summary, "build"), "30 downloaded, 2 built, 40 up to date");
        let summary = Summary { built: 1, skipped: 2, unused: 3, ..Summary::default() };
        assert_eq!(
            summary_line(&summary, "build"),
            "1 built, 0 up to date, 2 skipped; 3 unused (no selected scene needs them; --all builds them)"
        );
    }

    #[test]
    fn events_serialise_as_one_tagged_object() {
        let text = serde_json::to_string(&Event::Planned { node: "sdf:a", reason: "never built", certain: true })
            .expect("json");
        assert_eq!(text, r#"{"event":"planned","node":"sdf:a","reason":"never built","certain":true}"#);
        let text = serde_json::to_string(&Event::Waiting { pid: Some(7), message: "waiting" }).expect("json");
        assert_eq!(text, r#"{"event":"waiting","pid":7,"message":"waiting"}"#);
    }
}
