//! The record's events, told from its items as the writer sees them: mode changes (stale and
//! overrun among them), missed deadlines, rejected samples with their reason, the shutdown.
//! The start is the segment's own ([`crate::segment`]).

use detour_control::control_loop::LoopSettings;
use detour_control::throttle::Throttle;
use detour_interface::mode::Mode;
use detour_interface::validation::{Limits, Rejection, StreamGate, check_goal, check_ir, check_pose};

use crate::record::Record;
use crate::view::Level;

/// The input streams, in the order of [`Events`]' arrays.
const STREAMS: [&str; 3] = ["ir", "pose", "goal"];

/// What the events remember between items.
#[derive(Debug, Clone)]
pub struct Events {
    deadline_ns: u64,
    mode: Mode,
    /// Per stream, the loop's limits and a gate like its own: a cycle's samples are judged at
    /// its wake time as the loop judged them, so each rejection is told with its reason.
    limits: [Limits; 3],
    gates: [StreamGate; 3],
    /// At most one rejection event a second per stream, as the loop logs them.
    throttles: [Throttle; 3],
    /// The samples of the cycle being read: (stream, seq, timestamp, content check).
    taken: Vec<(usize, u64, u64, Result<(), Rejection>)>,
}

/// One event: when, how grave, what.
pub type Event = (u64, Level, String);

impl Events {
    /// Events of a loop with `settings`: its deadline and its inputs' limits.
    pub fn new(settings: &LoopSettings) -> Self {
        Self {
            deadline_ns: settings.deadline_ns,
            mode: Mode::Waiting,
            limits: [settings.ir_limits, settings.pose_limits, settings.goal_limits],
            gates: [StreamGate::default(); 3],
            throttles: [Throttle::default(); 3],
            taken: Vec::new(),
        }
    }

    /// The events `record` makes.
    pub fn of(&mut self, record: &Record) -> Vec<Event> {
        let mut take = |stream: usize, seq: u64, t: u64, content: Result<(), Rejection>| {
            self.taken.push((stream, seq, t, content));
            Vec::new()
        };
        match record {
            Record::Ir { sample, .. } => take(0, sample.seq, sample.timestamp_ns, check_ir(sample)),
            Record::Pose { sample, .. } => take(1, sample.seq, sample.timestamp_ns, check_pose(sample)),
            Record::Goal { sample, .. } => take(2, sample.seq, sample.timestamp_ns, check_goal(sample)),
            Record::Command(c) if c.mode == Mode::Shutdown as u32 => {
                vec![(c.timestamp_ns, Level::Info, "shutdown: the final zero command was sent".to_owned())]
            }
            Record::Command(_) | Record::Status(_) => Vec::new(),
            Record::Cycle(c) => {
                let t = c.timing;
                let mut events = self.rejections(t.wake_ns);
                if c.mode != self.mode {
                    let level = if matches!(c.mode, Mode::Stale | Mode::Overrun) {
                        Level::Warning
                    } else {
                        Level::Info
                    };
                    events.push((
                        t.wake_ns,
                        level,
                        format!("mode: {} → {}", self.mode.name(), c.mode.name()),
                    ));
                    self.mode = c.mode;
                }
                let took_ns = t.done_ns.saturating_sub(t.release_ns);
                if took_ns > self.deadline_ns || t.skipped > 0 {
                    let message = format!(
                        "deadline missed: done {} µs after the release (deadline {} µs), {} releases skipped",
                        took_ns / 1000,
                        self.deadline_ns / 1000,
                        t.skipped
                    );
                    events.push((t.wake_ns, Level::Error, message));
                }
                events
            }
        }
    }

    /// The cycle's samples the loop rejected at `now_ns`, each with its reason (payload,
    /// sequence or time), at most one a second per stream with the count of those left out.
    fn rejections(&mut self, now_ns: u64) -> Vec<Event> {
        let mut events = Vec::new();
        for (stream, seq, timestamp_ns, content) in self.taken.drain(..) {
            let (gate, limits) = (&mut self.gates[stream], &self.limits[stream]);
            let Err(reason) = content.and_then(|()| gate.admit(seq, timestamp_ns, now_ns, limits)) else {
                continue;
            };
            let Some(suppressed) = self.throttles[stream].admit(now_ns) else { continue };
            let more = if suppressed > 0 {
                format!(" ({suppressed} more rejected since the last such event)")
            } else {
                String::new()
            };
            let message = format!("{} sample {seq} rejected: {reason}{more}", STREAMS[stream]);
            events.push((now_ns, Level::Warning, message));
        }
        events
    }
}

#[cfg(test)]
mod tests {
    use detour_control::config::DaemonConfig;
    use detour_control::control_loop::CycleTiming;
    use detour_interface::messages::{IrSample, PoseSample};

    use super::*;
    use crate::record::CycleRecord;

    const SECOND: u64 = 1_000_000_000;

    fn events() -> Events {
        Events::new(&LoopSettings::from_config(&DaemonConfig::default()))
    }

    fn ir(seq: u64, timestamp_ns: u64) -> Record {
        Record::Ir {
            received_ns: timestamp_ns,
            sample: IrSample { seq, timestamp_ns, raw: [100; 6], reserved: 0 },
        }
    }

    /// The events of a cycle at `wake_ns` that took `samples`.
    fn cycle(events: &mut Events, samples: &[Record], wake_ns: u64) -> Vec<String> {
        let mut told: Vec<String> = samples.iter().flat_map(|s| events.of(s)).map(|e| e.2).collect();
        let timing = CycleTiming { release_ns: wake_ns, wake_ns, done_ns: wake_ns, skipped: 0 };
        let end = Record::Cycle(CycleRecord { timing, mode: Mode::Waiting, safety: None });
        told.extend(events.of(&end).into_iter().map(|e| e.2));
        told
    }

    #[test]
    fn each_sequence_and_time_rejection_is_told_with_its_reason() {
        let mut events = events();
        assert!(cycle(&mut events, &[ir(5, SECOND)], SECOND).is_empty());
        let repeated = cycle(&mut events, &[ir(5, SECOND + 10)], SECOND + 20);
        assert_eq!(repeated, ["ir sample 5 rejected: sequence number 5 does not follow 5"]);
        let ahead = Record::Pose {
            received_ns: 2 * SECOND,
            sample: PoseSample { seq: 1, timestamp_ns: 3 * SECOND, x: 0.0, y: 0.0, theta: 0.0 },
        };
        let future = cycle(&mut events, &[ahead], 2 * SECOND);
        assert_eq!(
            future,
            [format!(
                "pose sample 1 rejected: timestamp is {SECOND} ns in the future of this host's CLOCK_MONOTONIC"
            )]
        );
    }

    #[test]
    fn a_flood_of_rejections_is_told_once_a_second_with_the_count_left_out() {
        // Samples stamped a second ahead of the loop's clock: each is rejected.
        let mut events = events();
        let ahead = |k: u64| ir(k, 2 * SECOND + k * 1_000_000);
        let told: Vec<String> =
            (1..=1000).flat_map(|k| cycle(&mut events, &[ahead(k)], SECOND + k * 1_000_000)).collect();
        assert_eq!(told.len(), 1, "{told:?}");
        let next = cycle(&mut events, &[ahead(1005)], SECOND + 1005 * 1_000_000);
        assert_eq!(
            next,
            [
                "ir sample 1005 rejected: timestamp is 1000000000 ns in the future of this host's CLOCK_MONOTONIC (999 more rejected since the last such event)"
            ]
        );
    }
}
