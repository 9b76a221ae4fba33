//! The timing shared by every ping-pong row (iceoryx2, the socket, the bare cache line): warm
//! up, then time each round trip alone, then time as many together as iceoryx2's own
//! benchmark does, halving both.
//!
//! Each round trip timed alone costs two clock reads (about 20 ns on this VM, so 10 ns of the
//! half); the trips timed together cost none, and their mean is the figure upstream prints.
//! Both are kept so that the difference is measured, not assumed. While waiting, the clock is
//! read only every [`POLLS_PER_CLOCK_READ`] polls (for time-outs), not on every poll: a clock
//! read costs as much as a poll, and a loop that reads it each turn notices the answer later.

use std::sync::atomic::{AtomicBool, Ordering};

use detour_rt::monotonic_now_ns;

use super::stats::Distribution;

/// Round trips before measuring, to connect the ports and warm the caches.
pub const WARM_UP: u64 = 1_000;
/// Polls between two clock reads in a waiting loop (a round trip takes tens of polls).
pub const POLLS_PER_CLOCK_READ: u32 = 4_096;
/// A waiting end gives up after this long without an answer.
pub const SILENCE_NS: u64 = 2_000_000_000;

/// The sequence number of the last round trip of a run of `count` (warm-up, alone, together).
pub fn last_seq(count: usize) -> u64 {
    WARM_UP + 2 * count as u64
}

/// How one round trip went.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Trip {
    /// Sent once, answered.
    Clean,
    /// Answered, but only after sending again (ports still connecting): not a latency.
    Resent,
    /// No answer: the other end stopped.
    Lost,
}

/// Half of each round trip timed alone, and the mean half of as many timed together.
pub struct RoundTrips {
    pub halves: Distribution,
    /// Upstream's figure: (time of `count` back-to-back round trips) / (2 × `count`), ns;
    /// `None` when a trip of that run was resent or lost.
    pub batch_half_mean_ns: Option<f64>,
}

/// Runs `trip(seq)` for every sequence number up to [`last_seq`] and times it, until `stop`.
pub fn time(count: usize, stop: &AtomicBool, mut trip: impl FnMut(u64) -> Trip) -> RoundTrips {
    let stopped = || stop.load(Ordering::Relaxed);
    let mut halves = Vec::with_capacity(count);
    let alone = WARM_UP + count as u64;
    for seq in 1..=alone {
        if stopped() {
            return RoundTrips { halves: Distribution::from_u64(halves), batch_half_mean_ns: None };
        }
        let sent = monotonic_now_ns();
        match trip(seq) {
            Trip::Clean if seq > WARM_UP => halves.push((monotonic_now_ns() - sent) / 2),
            Trip::Clean | Trip::Resent => {}
            Trip::Lost => {
                return RoundTrips { halves: Distribution::from_u64(halves), batch_half_mean_ns: None };
            }
        }
    }
    let start = monotonic_now_ns();
    let all_clean = (alone + 1..=last_seq(count)).all(|seq| !stopped() && trip(seq) == Trip::Clean);
    let elapsed = monotonic_now_ns() - start;
    RoundTrips {
        halves: Distribution::from_u64(halves),
        batch_half_mean_ns: all_clean.then(|| elapsed as f64 / (2 * count) as f64),
    }
}

/// Polls `answered` until it returns true, or `resend` is due every `resend_ns` (`None`:
/// never), or [`SILENCE_NS`] passed. The clock is read only every [`POLLS_PER_CLOCK_READ`]
/// polls, so a prompt answer costs no clock read at all.
pub fn wait(mut answered: impl FnMut() -> bool, resend_ns: Option<u64>, mut resend: impl FnMut()) -> Trip {
    let mut outcome = Trip::Clean;
    let mut started: Option<u64> = None;
    let mut last_send = 0;
    let mut polls = 0u32;
    loop {
        if answered() {
            return outcome;
        }
        polls += 1;
        if polls < POLLS_PER_CLOCK_READ {
            continue;
        }
        polls = 0;
        let now = monotonic_now_ns();
        let start = *started.get_or_insert(now);
        if now - start > SILENCE_NS {
            return Trip::Lost;
        }
        match resend_ns {
            Some(every) if now - last_send.max(start) > every => {
                resend();
                last_send = now;
                outcome = Trip::Resent;
            }
            _ => {}
        }
    }
}

#[cfg(test)]
mod tests {
    use std::cell::Cell;

    use super::*;

    #[test]
    fn every_round_trip_is_run_once_and_only_the_measured_ones_are_timed() {
        let count = 50;
        let seen = Cell::new(0u64);
        let trips = time(count, &AtomicBool::new(false), |seq| {
            assert_eq!(seq, seen.get() + 1, "in order, none skipped");
            seen.set(seq);
            Trip::Clean
        });
        assert_eq!(seen.get(), last_seq(count));
        assert_eq!(trips.halves.count, count);
        assert!(trips.batch_half_mean_ns.is_some());
    }

    #[test]
    fn a_resent_trip_is_not_a_latency_and_spoils_the_batch_mean() {
        let count = 10;
        let trips = time(count, &AtomicBool::new(false), |seq| {
            if seq == WARM_UP + 3 || seq == last_seq(count) { Trip::Resent } else { Trip::Clean }
        });
        assert_eq!(trips.halves.count, count - 1);
        assert_eq!(trips.batch_half_mean_ns, None);
    }

    #[test]
    fn a_lost_trip_ends_the_run_with_what_was_measured() {
        let trips =
            time(10, &AtomicBool::new(false), |seq| if seq > WARM_UP + 4 { Trip::Lost } else { Trip::Clean });
        assert_eq!(trips.halves.count, 4);
        assert_eq!(trips.batch_half_mean_ns, None);
    }

    #[test]
    fn waiting_returns_at_the_first_answer_without_resending() {
        let mut polls = 0;
        let resent = Cell::new(0);
        let outcome = wait(
            || {
                polls += 1;
                polls == 3
            },
            Some(0),
            || resent.set(resent.get() + 1),
        );
        assert_eq!((outcome, resent.get(), polls), (Trip::Clean, 0, 3));
    }

    #[test]
    fn an_answer_that_needed_a_resend_is_marked_resent() {
        let resent = Cell::new(0);
        let outcome = wait(|| resent.get() > 0, Some(0), || resent.set(resent.get() + 1));
        assert_eq!((outcome, resent.get()), (Trip::Resent, 1));
    }
}
