//! A TCP proxy on loopback that makes a round trip cost waiting, as on a real network: every chunk
//! read from one side is written to the other a fixed one-way delay later, in each direction (so a
//! request and its answer take two delays). It counts the connections open at once, which for a
//! client that opens a connection only when it has no idle one is the requests in flight. No
//! privileges and no daemon: a thread accepts, and each connection has a reader and a delayed
//! writer per direction.

use std::io::{Read, Write};
use std::net::{Shutdown, TcpListener, TcpStream};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// A running proxy; it lives as long as the test process (its threads end with the connections).
pub struct LatencyProxy {
    pub port: u16,
    peak: Arc<AtomicUsize>,
    accepted: Arc<AtomicUsize>,
}

impl LatencyProxy {
    /// A proxy in front of `127.0.0.1:upstream`, delaying each direction by `one_way`.
    pub fn start(upstream: u16, one_way: Duration) -> Self {
        let listener = TcpListener::bind("127.0.0.1:0").expect("bind the proxy");
        let port = listener.local_addr().expect("address").port();
        let (peak, accepted): (Arc<AtomicUsize>, Arc<AtomicUsize>) = (Arc::default(), Arc::default());
        let counters = (Arc::clone(&peak), Arc::clone(&accepted));
        std::thread::spawn(move || {
            let (peak, accepted) = counters;
            let open = Arc::new(AtomicUsize::new(0));
            for client in listener.incoming() {
                let Ok(client) = client else { return };
                let Ok(server) = TcpStream::connect(("127.0.0.1", upstream)) else { continue };
                accepted.fetch_add(1, Ordering::SeqCst);
                let now_open = open.fetch_add(1, Ordering::SeqCst) + 1;
                peak.fetch_max(now_open, Ordering::SeqCst);
                let open = Arc::clone(&open);
                std::thread::spawn(move || {
                    let _ = (client.set_nodelay(true), server.set_nodelay(true));
                    let (Ok(client_reader), Ok(server_reader)) = (client.try_clone(), server.try_clone()) else {
                        open.fetch_sub(1, Ordering::SeqCst);
                        return;
                    };
                    let upward = std::thread::spawn(move || pump(client_reader, server, one_way));
                    pump(server_reader, client, one_way);
                    let _ = upward.join();
                    open.fetch_sub(1, Ordering::SeqCst);
                });
            }
        });
        Self { port, peak, accepted }
    }

    pub fn url(&self) -> String {
        format!("http://127.0.0.1:{}/team", self.port)
    }

    /// The most connections that were open at once.
    pub fn peak(&self) -> usize {
        self.peak.load(Ordering::SeqCst)
    }

    /// Connections accepted so far.
    pub fn accepted(&self) -> usize {
        self.accepted.load(Ordering::SeqCst)
    }
}

/// Copies `from` to `to`, each chunk `delay` after it was read; when `from` ends, ends `to`'s
/// writing side once the last chunk is out.
fn pump(mut from: TcpStream, mut to: TcpStream, delay: Duration) {
    let (sender, receiver) = mpsc::channel::<(Instant, Vec<u8>)>();
    let writer = std::thread::spawn(move || {
        for (due, bytes) in receiver {
            let now = Instant::now();
            if due > now {
                std::thread::sleep(due - now);
            }
            if to.write_all(&bytes).is_err() {
                break;
            }
        }
        let _ = to.shutdown(Shutdown::Write);
    });
    let mut buffer = vec![0u8; 64 * 1024];
    loop {
        match from.read(&mut buffer) {
            Ok(0) | Err(_) => break,
            Ok(read) => {
                if sender.send((Instant::now() + delay, buffer[..read].to_vec())).is_err() {
                    break;
                }
            }
        }
    }
    drop(sender);
    let _ = writer.join();
    let _ = from.shutdown(Shutdown::Read);
}
