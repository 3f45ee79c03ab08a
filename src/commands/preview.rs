//! `sprig preview`: bring the named plants and scenes up to date, draw them, write the gallery;
//! with `--watch`, keep doing so on every change under `assets-src/`.

use std::time::Instant;

use anyhow::Result;

use crate::cli::PreviewArgs;
use crate::error::EXIT_FAILED;
use crate::preview::session::{Request, Session, describe};
use crate::preview::status::Timings;
use crate::preview::watch;

pub fn run(args: &PreviewArgs) -> Result<u8> {
    let request = Request {
        project: args.project.project.clone(),
        names: args.names.clone(),
        output: args.output.clone(),
        build: !args.no_build,
        watching: args.watch,
    };
    let mut session = Session::open(request)?;
    let outcome = session.refresh(&[], Instant::now())?;
    eprintln!("sprig: {}", describe(&outcome.status));
    if args.timings {
        eprintln!("sprig: {}", timings_line(&outcome.status.timings));
    }
    let index = session.output().join("index.html");
    if outcome.failed_cards > 0 {
        eprintln!("sprig: {} card(s) failed to build; their errors are on the page", outcome.failed_cards);
    }
    if outcome.failed_checks > 0 {
        eprintln!(
            "sprig: {} scene(s) failed `sprig check`; the failing metrics are on the page",
            outcome.failed_checks
        );
    }
    println!("{}", index.display());
    if args.watch {
        watch::watch(&mut session, None)?;
    }
    Ok(if outcome.failed_cards > 0 || outcome.failed_checks > 0 { EXIT_FAILED } else { 0 })
}

fn timings_line(timings: &Timings) -> String {
    format!(
        "timings: detect {:.1} ms, rebuild {:.1} ms, simulate {:.1} ms, render {:.1} ms, encode {:.1} ms, check {:.1} ms, write {:.1} ms, total {:.1} ms",
        timings.detect_ms,
        timings.rebuild_ms,
        timings.simulate_ms,
        timings.render_ms,
        timings.encode_ms,
        timings.check_ms,
        timings.write_ms,
        timings.total_ms
    )
}
