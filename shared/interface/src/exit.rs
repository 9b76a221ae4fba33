//! The exit codes of Detour's binaries, after sysexits.h where one fits. One table for all, so
//! a code means the same whichever binary returns it; the README lists which binary uses which.

/// How a Detour process ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum ExitCode {
    /// Success: stopped by SIGINT/SIGTERM, a check passed, a run reached its goal.
    Ok = 0,
    /// `detour-sim run`: the robot touched an obstacle.
    Collision = 3,
    /// `detour-sim run`: the goal was not reached in the scenario's time.
    Timeout = 4,
    /// `detour-sim replay`: a replayed command differs from the recorded one.
    Diverged = 5,
    /// `detour-sim replay`: the commands compared are equal, but the record lacks items the
    /// daemon dropped, and the cycles after them are not compared.
    Incomplete = 6,
    /// A command-line argument is invalid (EX_USAGE).
    Usage = 64,
    /// An input file's data is unusable, e.g. a calibration table (EX_DATAERR).
    Data = 65,
    /// No daemon answers on the namespace, or another controller owns the robot
    /// (EX_UNAVAILABLE).
    Unavailable = 69,
    /// IPC set-up or another internal step failed (EX_SOFTWARE).
    Software = 70,
    /// `detourd`: the runtime directory was deleted or replaced while running, so peers could
    /// no longer find the daemon (EX_OSFILE); systemd's `Restart=on-failure` starts it afresh.
    RuntimeDirLost = 72,
    /// The runtime directory or iceoryx2's management segment is not safe to use: planted or
    /// writable by another user (EX_CANTCREAT). The message names what to remove.
    Insecure = 73,
    /// `detourd`: the deadline monitor's policy stopped the loop after sustained overruns
    /// (EX_TEMPFAIL: systemd's `Restart=on-failure` starts it again).
    Overrun = 75,
    /// `detourd`: `realtime.strict` and a real-time setting could not be applied;
    /// `detourctl --connect … goal`: the robot's bridge refused the goal (EX_NOPERM).
    NoPermission = 77,
    /// The configuration is invalid (EX_CONFIG).
    Config = 78,
    /// Interrupted by SIGINT/SIGTERM before finishing (128 + SIGINT).
    Interrupted = 130,
}

impl From<ExitCode> for std::process::ExitCode {
    fn from(code: ExitCode) -> Self {
        std::process::ExitCode::from(code as u8)
    }
}
