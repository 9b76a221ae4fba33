//! A fake clock and scripted ports for driving `ControlLoop::run` in a test: time moves only
//! when the loop sleeps or a cycle is charged its cost, and each cycle's inputs come from a
//! script.

use std::cell::{Cell, RefCell};
use std::collections::VecDeque;

use detour_control::clock::Clock;
use detour_control::memory_ports::MemoryPorts;
use detour_control::ports::{PortError, Ports};

use detour_interface::messages::{DaemonStatus, Goal, IrSample, PoseSample, WheelCommand};

/// A clock that jumps to each deadline the loop sleeps until, and charges each cycle a cost.
/// While the loop spins (wake-on-sample), time moves a microsecond per poll.
///
/// `ControlLoop::run` reads the clock once to schedule its first release, then once when each
/// cycle wakes and once when it is done; that last read advances time by the cycle's cost:
/// the next of [`FakeClock::charge`]'s costs, or zero. So a test makes a cycle overrun by
/// charging it more than the deadline.
#[derive(Debug)]
pub struct FakeClock {
    now_ns: Cell<u64>,
    just_woke: Cell<bool>,
    costs: RefCell<VecDeque<u64>>,
}

impl FakeClock {
    pub fn starting_at(now_ns: u64) -> Self {
        Self { now_ns: Cell::new(now_ns), just_woke: Cell::new(true), costs: RefCell::default() }
    }

    /// How far time moves between two polls of a spinning loop: a poll's cost on real hardware.
    pub const SPIN_STEP_NS: u64 = 1_000;

    /// The time, without moving it (for scripts that stamp samples).
    pub fn peek_ns(&self) -> u64 {
        self.now_ns.get()
    }

    /// The next cycles take these many nanoseconds each, in order.
    pub fn charge(&self, costs: impl IntoIterator<Item = u64>) {
        self.costs.borrow_mut().extend(costs);
    }
}

impl Clock for FakeClock {
    fn now_ns(&self) -> u64 {
        if !self.just_woke.replace(false) {
            let cost = self.costs.borrow_mut().pop_front().unwrap_or(0);
            self.now_ns.set(self.now_ns.get() + cost);
        }
        self.now_ns.get()
    }

    fn sleep_until_ns(&self, deadline_ns: u64) {
        self.now_ns.set(self.now_ns.get().max(deadline_ns));
        self.just_woke.set(true);
    }

    /// Moves time in steps of [`FakeClock::SPIN_STEP_NS`] until `ready()` or the deadline; the
    /// read that follows counts as a wake-up's (no cost).
    fn spin_until_ns(&self, deadline_ns: u64, ready: &mut dyn FnMut() -> bool) -> bool {
        self.just_woke.set(true);
        loop {
            if ready() {
                return true;
            }
            if self.now_ns.get() >= deadline_ns {
                return false;
            }
            self.now_ns.set((self.now_ns.get() + Self::SPIN_STEP_NS).min(deadline_ns));
        }
    }
}

/// In-memory ports whose inputs a script fills at the start of every cycle, and which keep
/// every command the loop published.
pub struct ScriptedPorts<F> {
    pub ports: MemoryPorts,
    pub commands: Vec<WheelCommand>,
    cycle: u64,
    script: F,
}

impl<F: FnMut(u64, &mut MemoryPorts)> ScriptedPorts<F> {
    /// `script(cycle, ports)` runs before cycle `cycle` (0, 1, …) receives its inputs.
    pub fn new(script: F) -> Self {
        Self { ports: MemoryPorts::default(), commands: Vec::new(), cycle: 0, script }
    }
}

impl<F: FnMut(u64, &mut MemoryPorts)> Ports for ScriptedPorts<F> {
    fn receive_ir(&mut self, accept: &mut dyn FnMut(IrSample)) -> Result<(), PortError> {
        (self.script)(self.cycle, &mut self.ports);
        self.cycle += 1;
        self.ports.receive_ir(accept)
    }
    fn pending_ir_ns(&mut self) -> Result<Option<u64>, PortError> {
        self.ports.pending_ir_ns()
    }
    fn receive_pose(&mut self, accept: &mut dyn FnMut(PoseSample)) -> Result<(), PortError> {
        self.ports.receive_pose(accept)
    }
    fn receive_goal(&mut self, accept: &mut dyn FnMut(Goal)) -> Result<(), PortError> {
        self.ports.receive_goal(accept)
    }
    fn publish_command(&mut self, command: &WheelCommand) -> Result<(), PortError> {
        self.commands.push(*command);
        self.ports.publish_command(command)
    }
    fn publish_status(&mut self, status: &DaemonStatus) -> Result<(), PortError> {
        self.ports.publish_status(status)
    }
}
