//! Figure 2c: the floor of any shared-memory transport on this machine. Two threads, pinned and
//! scheduled as the ping-pong's two ends (`ipc_pingpong::pin_to`), hand one cache line
//! back and forth: the pinging thread stores a sequence number into its line, the echo spins
//! until it sees it and stores it into the other line, and so on; timed as the ping-pong is
//! ([`super::round_trip`]). A shared-memory message cannot reach the other CPU faster than one
//! such hand-over, so a transport's one-way latency over this figure is how many hand-overs
//! (or their equivalent in work) it costs.
//!
//! Threads rather than processes: a cache line moves between CPUs the same way whoever maps it,
//! and threads need no shared-memory set-up (nor `unsafe`). Each flag has a 128-byte line pair
//! of its own, so the adjacent-line prefetcher does not couple them.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use super::ipc_pingpong::{pin_to, usable_cpus};
use super::round_trip::{self, RoundTrips, Trip};

/// One flag, alone on its (pair of) cache lines.
#[repr(align(128))]
#[derive(Default)]
struct Line(AtomicU64);

/// Hands one cache line back and forth `count` times (after the warm-up, then as many again
/// timed together), between a thread pinned to the first usable CPU and one on the last.
pub fn measure(count: usize, stop: &AtomicBool) -> RoundTrips {
    let (ping, pong) = (Line::default(), Line::default());
    let echo_done = AtomicBool::new(false);
    let last = round_trip::last_seq(count);
    std::thread::scope(|scope| {
        scope.spawn(|| {
            pin_to(usable_cpus().last().copied());
            for seq in 1..=last {
                let seen = || ping.0.load(Ordering::Acquire) >= seq || echo_done.load(Ordering::Relaxed);
                if round_trip::wait(seen, None, || {}) == Trip::Lost || echo_done.load(Ordering::Relaxed) {
                    return;
                }
                pong.0.store(seq, Ordering::Release);
            }
        });
        let pinger = scope.spawn(|| {
            pin_to(usable_cpus().first().copied());
            let trips = round_trip::time(count, stop, |seq| {
                ping.0.store(seq, Ordering::Release);
                round_trip::wait(|| pong.0.load(Ordering::Acquire) == seq, None, || {})
            });
            // Releases the echo if the run stopped early.
            echo_done.store(true, Ordering::Relaxed);
            trips
        });
        pinger.join().expect("the pinging thread does not panic")
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cache_line_goes_back_and_forth_every_round_trip_of_the_run() {
        let trips = measure(100, &AtomicBool::new(false));
        assert_eq!(trips.halves.count, 100);
        assert!(trips.batch_half_mean_ns.is_some_and(|mean| mean > 0.0));
    }

    #[test]
    fn a_stopped_run_ends_and_releases_the_echo() {
        let trips = measure(100, &AtomicBool::new(true));
        assert_eq!((trips.halves.count, trips.batch_half_mean_ns), (0, None));
    }
}
