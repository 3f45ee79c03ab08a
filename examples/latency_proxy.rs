//! The tests' latency proxy as a program, for `benches/remote_cache.py --rtt`: a TCP proxy on
//! loopback in front of `127.0.0.1:UPSTREAM` that delays each direction by ONE_WAY_MS (a round
//! trip costs twice that). Prints the port it listens on, then serves until killed, writing to
//! stderr the connections accepted and the most open at once whenever they change.
//!
//! ```sh
//! cargo run --release --example latency_proxy -- 8080 2.5   # a 5 ms round trip
//! ```

#[path = "../tests/latency_proxy/mod.rs"]
mod latency_proxy;

use std::io::Write;
use std::time::Duration;

fn main() {
    let arguments: Vec<String> = std::env::args().skip(1).collect();
    let parsed = match arguments.as_slice() {
        [port, millis] => port.parse::<u16>().ok().zip(millis.parse::<f64>().ok().filter(|ms| *ms >= 0.0)),
        _ => None,
    };
    let Some((upstream, millis)) = parsed else {
        eprintln!("usage: latency_proxy UPSTREAM_PORT ONE_WAY_MS");
        std::process::exit(2);
    };
    let proxy = latency_proxy::LatencyProxy::start(upstream, Duration::from_secs_f64(millis / 1e3));
    println!("{}", proxy.port);
    let _ = std::io::stdout().flush();
    eprintln!("latency_proxy: {} (as the tests name it) delays each direction by {millis} ms", proxy.url());
    let mut said = (0, 0);
    loop {
        std::thread::sleep(Duration::from_millis(100));
        let now = (proxy.accepted(), proxy.peak());
        if now != said {
            eprintln!("latency_proxy: {} connections, at most {} at once", now.0, now.1);
            said = now;
        }
    }
}
