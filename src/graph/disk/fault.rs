//! Fault injection for the crash tests: with `SPRIG_FAULT_ABORT_AT=N` in the environment, the
//! process aborts (no destructors, no clean-up: as abrupt as `kill -9`) at the N-th durable step of
//! a run (the build lock taken, an output staged or renamed, a file saved). The tests walk N over
//! every step and check that the next build still ends equal to a clean one.
//! `SPRIG_FAULT_STALL_AT=N` sleeps at that step instead (holding the build lock; 120 s, or
//! `SPRIG_FAULT_STALL_SECONDS`), for the tests of concurrent builds and of files swapped
//! mid-build. `SPRIG_FAULT_ABORT_ON=TEXT` and `SPRIG_FAULT_STALL_ON=TEXT` do the same at the first
//! step whose description contains TEXT (a step of one chosen file, whatever the order jobs run
//! in). [`super::real::RealDisk`] marks the steps; without the variables a step is a
//! relaxed atomic increment.

use std::fmt;
use std::sync::OnceLock;
use std::sync::atomic::{AtomicU64, Ordering};

const ABORT_AT_VARIABLE: &str = "SPRIG_FAULT_ABORT_AT";
const STALL_AT_VARIABLE: &str = "SPRIG_FAULT_STALL_AT";
const ABORT_ON_VARIABLE: &str = "SPRIG_FAULT_ABORT_ON";
const STALL_ON_VARIABLE: &str = "SPRIG_FAULT_STALL_ON";
/// How long a stall lasts, in seconds (120 unless set).
const STALL_SECONDS_VARIABLE: &str = "SPRIG_FAULT_STALL_SECONDS";

fn stall() {
    static SECONDS: OnceLock<u64> = OnceLock::new();
    let seconds = *SECONDS.get_or_init(|| read(STALL_SECONDS_VARIABLE).unwrap_or(120));
    std::thread::sleep(std::time::Duration::from_secs(seconds));
}

static STEPS: AtomicU64 = AtomicU64::new(0);

fn read(variable: &str) -> Option<u64> {
    std::env::var(variable).ok().and_then(|value| value.trim().parse().ok())
}

fn abort_at() -> Option<u64> {
    static ABORT_AT: OnceLock<Option<u64>> = OnceLock::new();
    *ABORT_AT.get_or_init(|| read(ABORT_AT_VARIABLE))
}

fn stall_at() -> Option<u64> {
    static STALL_AT: OnceLock<Option<u64>> = OnceLock::new();
    *STALL_AT.get_or_init(|| read(STALL_AT_VARIABLE))
}

/// The texts of `SPRIG_FAULT_ABORT_ON` and `SPRIG_FAULT_STALL_ON`, when set.
fn on_texts() -> &'static (Option<String>, Option<String>) {
    static ON: OnceLock<(Option<String>, Option<String>)> = OnceLock::new();
    let text = |variable| std::env::var(variable).ok().filter(|text: &String| !text.is_empty());
    ON.get_or_init(|| (text(ABORT_ON_VARIABLE), text(STALL_ON_VARIABLE)))
}

/// Marks a durable step; aborts (or stalls) here when this is the step the environment asked for.
/// `what` is formatted only when a variable asks for a step by its text, or for this one.
pub fn step(what: fmt::Arguments<'_>) {
    let count = STEPS.fetch_add(1, Ordering::Relaxed) + 1;
    let (abort_on, stall_on) = on_texts();
    if abort_on.is_some() || stall_on.is_some() {
        let described = what.to_string();
        if abort_on.as_deref().is_some_and(|text| described.contains(text)) {
            eprintln!("sprig: fault injection: aborting at step {count} ({described})");
            std::process::abort();
        }
        if stall_on.as_deref().is_some_and(|text| described.contains(text)) {
            eprintln!("sprig: fault injection: stalling at step {count} ({described})");
            stall();
        }
    }
    if abort_at() == Some(count) {
        eprintln!("sprig: fault injection: aborting at step {count} ({what})");
        std::process::abort();
    }
    if stall_at() == Some(count) {
        eprintln!("sprig: fault injection: stalling at step {count} ({what})");
        stall();
    }
}
