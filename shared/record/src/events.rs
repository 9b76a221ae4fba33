//! The record's events, told from its items as the writer sees them: mode changes (stale and
//! overrun among them), missed deadlines, rejected samples with their reason, the shutdown.
//! The start is the segment's own ([`crate::segment`]).

use detour_interface::messages::DaemonStatus;
use detour_interface::mode::Mode;
use detour_interface::validation::{check_goal, check_ir, check_pose};

use crate::record::Record;
use crate::view::Level;

/// What the events remember between items.
#[derive(Debug, Clone)]
pub struct Events {
    deadline_ns: u64,
    mode: Mode,
    /// IR, pose and goal samples rejected in all, as of the last status.
    rejected: [u64; 3],
}

/// One event: when, how grave, what.
pub type Event = (u64, Level, String);

impl Events {
    /// Events of a loop whose cycles must be done `deadline_ns` after their release.
    pub fn new(deadline_ns: u64) -> Self {
        Self { deadline_ns, mode: Mode::Waiting, rejected: [0; 3] }
    }

    /// The events `record` makes.
    pub fn of(&mut self, record: &Record) -> Vec<Event> {
        let payload = |channel: &str, seq: u64, t: u64, verdict: Result<(), _>| {
            verdict.err().map(|reason: detour_interface::validation::Rejection| {
                (t, Level::Warning, format!("{channel} sample {seq} rejected: {reason}"))
            })
        };
        match record {
            Record::Ir { received_ns, sample } => {
                payload("ir", sample.seq, *received_ns, check_ir(sample)).into_iter().collect()
            }
            Record::Pose { received_ns, sample } => {
                payload("pose", sample.seq, *received_ns, check_pose(sample)).into_iter().collect()
            }
            Record::Goal { received_ns, sample } => {
                payload("goal", sample.seq, *received_ns, check_goal(sample)).into_iter().collect()
            }
            Record::Command(c) if c.mode == Mode::Shutdown as u32 => {
                vec![(c.timestamp_ns, Level::Info, "shutdown: the final zero command was sent".to_owned())]
            }
            Record::Command(_) => Vec::new(),
            Record::Status(s) => self.rejections(s).into_iter().collect(),
            Record::Cycle(c) => {
                let t = c.timing;
                let mut events = Vec::new();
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

    /// The samples rejected since the last status, for any reason (payload, sequence, time).
    fn rejections(&mut self, s: &DaemonStatus) -> Option<Event> {
        let now = [s.rejected_ir, s.rejected_pose, s.rejected_goal];
        let new = std::array::from_fn::<u64, 3, _>(|i| now[i].saturating_sub(self.rejected[i]));
        self.rejected = now;
        (new != [0; 3]).then(|| {
            let message = format!(
                "rejected since the last status (payload, sequence or time): ir {}, pose {}, goal {}",
                new[0], new[1], new[2]
            );
            (s.timestamp_ns, Level::Warning, message)
        })
    }
}
