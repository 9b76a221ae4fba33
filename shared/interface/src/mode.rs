//! What the daemon is doing, as `wheel_cmd.mode` and `status.mode` carry it: the modes the
//! core's step chooses, and those only the loop around it knows (stale inputs, overruns,
//! shutdown). The values are the contract's (`docs/interface.md`); a new mode takes a new value.

use detour_core::cycle::Mode as StepMode;

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
#[repr(u32)]
pub enum Mode {
    /// No goal yet, or no samples yet: the wheels are held at zero.
    #[default]
    Waiting = 0,
    /// Driving toward the final goal (Eq. 4.1–4.3, 4.12–4.13).
    GoToGoal = 1,
    /// At risk of collision (Eq. 4.4): driving toward the temporary goal (Eq. 4.7–4.11).
    Avoid = 2,
    /// At risk and no sensor reads collision-free: rotating in place toward the widest gap.
    Escape = 3,
    /// Within the goal tolerance: stopped.
    GoalReached = 4,
    /// An input sample is older than its timeout: stopped until fresh data returns.
    Stale = 5,
    /// A sample that failed validation reached the cycle: stopped.
    InvalidInput = 6,
    /// The controller is shutting down: the final zero command.
    Shutdown = 7,
    /// Deadlines were missed several cycles in a row (`[monitor]`): stopped until cycles are on
    /// time again.
    Overrun = 8,
    /// (Guarded) keeping a boundary on one side until the progress condition lets it go.
    FollowBoundary = 9,
    /// (Guarded) cold start: rotating in place to look around before translating.
    Scan = 10,
    /// (Guarded) near the goal: holonomic position control, heading held.
    Arrive = 11,
}

impl Mode {
    pub const ALL: [Mode; 12] = [
        Mode::Waiting,
        Mode::GoToGoal,
        Mode::Avoid,
        Mode::Escape,
        Mode::GoalReached,
        Mode::Stale,
        Mode::InvalidInput,
        Mode::Shutdown,
        Mode::Overrun,
        Mode::FollowBoundary,
        Mode::Scan,
        Mode::Arrive,
    ];

    /// The mode of a wire value, or `None` for a value this version does not know.
    pub fn from_wire(value: u32) -> Option<Mode> {
        Mode::ALL.into_iter().find(|m| *m as u32 == value)
    }

    /// Lower-case name used in logs, status output and recordings.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Waiting => "waiting",
            Mode::GoToGoal => "go-to-goal",
            Mode::Avoid => "avoid",
            Mode::Escape => "escape",
            Mode::GoalReached => "goal-reached",
            Mode::Stale => "stale",
            Mode::InvalidInput => "invalid-input",
            Mode::Shutdown => "shutdown",
            Mode::Overrun => "overrun",
            Mode::FollowBoundary => "follow-boundary",
            Mode::Scan => "scan",
            Mode::Arrive => "arrive",
        }
    }

    /// Whether the wheels may turn in this mode.
    pub fn moves(self) -> bool {
        matches!(
            self,
            Mode::GoToGoal | Mode::Avoid | Mode::Escape | Mode::FollowBoundary | Mode::Scan | Mode::Arrive
        )
    }
}

impl From<StepMode> for Mode {
    fn from(mode: StepMode) -> Self {
        match mode {
            StepMode::Waiting => Mode::Waiting,
            StepMode::GoToGoal => Mode::GoToGoal,
            StepMode::Avoid => Mode::Avoid,
            StepMode::Escape => Mode::Escape,
            StepMode::GoalReached => Mode::GoalReached,
            StepMode::InvalidInput => Mode::InvalidInput,
            StepMode::FollowBoundary => Mode::FollowBoundary,
            StepMode::Scan => Mode::Scan,
            StepMode::Arrive => Mode::Arrive,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_wire_value_names_one_mode() {
        for (value, mode) in Mode::ALL.into_iter().enumerate() {
            assert_eq!(Mode::from_wire(value as u32), Some(mode));
        }
        assert_eq!(Mode::from_wire(Mode::ALL.len() as u32), None);
    }
}
