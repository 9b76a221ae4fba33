//! Wiring of the `detourd` binary: logging, configuration, real-time settings, channels,
//! signals and exit codes. `main` only parses arguments and calls [`run`].

use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use detour_core::messages::{DaemonStatus, Goal, IrSample, PoseSample, WheelCommand};
use nalgebra::Point2;

use crate::config::DaemonConfig;
use crate::control_loop::{ControlLoop, LoopSettings, MonotonicClock, Ports};
use crate::ipc::{IpcError, Link, Publisher, Subscriber};
use crate::supervisor::{Heartbeat, Supervisor};

/// Exit codes of `detourd`, after sysexits.h where one fits.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum ExitCode {
    Ok = 0,
    /// Another process (or internal failure) broke the IPC set-up.
    Software = 70,
    /// Another controller already owns the robot's wheel_cmd channel (EX_UNAVAILABLE).
    Unavailable = 69,
    /// `realtime.strict` and a real-time setting could not be applied (EX_NOPERM).
    NoPermission = 77,
    /// The configuration is invalid (EX_CONFIG).
    Config = 78,
}

impl From<ExitCode> for std::process::ExitCode {
    fn from(code: ExitCode) -> Self {
        std::process::ExitCode::from(code as u8)
    }
}

/// Why the daemon could not run.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error(transparent)]
    Realtime(#[from] crate::realtime::RealtimeError),
    #[error("cannot install the SIGINT/SIGTERM handler: {0}")]
    Signal(#[from] ctrlc::Error),
}

impl RunError {
    pub fn exit_code(&self) -> ExitCode {
        match self {
            RunError::Ipc(IpcError::Owned { .. }) => ExitCode::Unavailable,
            RunError::Ipc(_) | RunError::Signal(_) => ExitCode::Software,
            RunError::Realtime(_) => ExitCode::NoPermission,
        }
    }
}

/// Installs the tracing subscriber: level from `RUST_LOG` (default `default_level`), written to stderr
/// through a non-blocking writer so the loop never waits on the terminal or the journal. Keep
/// the returned guard alive until exit: dropping it flushes the log.
pub fn init_logging(default_level: &str) -> tracing_appender::non_blocking::WorkerGuard {
    let (writer, guard) = tracing_appender::non_blocking(std::io::stderr());
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default_level));
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr());
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(writer)
        .with_target(false)
        .with_ansi(ansi)
        .init();
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Warn);
    guard
}

/// A handle that SIGINT and SIGTERM set.
pub fn shutdown_on_signals() -> Result<Arc<AtomicBool>, ctrlc::Error> {
    let flag = Arc::new(AtomicBool::new(false));
    let handler_flag = Arc::clone(&flag);
    ctrlc::set_handler(move || handler_flag.store(true, std::sync::atomic::Ordering::Relaxed))?;
    Ok(flag)
}

/// The daemon's channels over iceoryx2.
pub struct IpcPorts {
    ir: Subscriber<IrSample>,
    pose: Subscriber<PoseSample>,
    goal: Subscriber<Goal>,
    command: Publisher<WheelCommand>,
    status: Publisher<DaemonStatus>,
}

impl IpcPorts {
    /// Opens the channels; the command publisher first, so a second daemon is refused before
    /// it touches anything else.
    pub fn open(link: &Link) -> Result<Self, IpcError> {
        let command = link.publisher()?;
        let status = link.publisher()?;
        Ok(Self {
            ir: link.subscriber()?,
            pose: link.subscriber()?,
            goal: link.subscriber()?,
            command,
            status,
        })
    }
}

impl Ports for IpcPorts {
    fn receive_ir(&mut self, accept: &mut dyn FnMut(IrSample)) -> Result<(), IpcError> {
        self.ir.drain(accept)
    }
    fn receive_pose(&mut self, accept: &mut dyn FnMut(PoseSample)) -> Result<(), IpcError> {
        self.pose.drain(accept)
    }
    fn receive_goal(&mut self, accept: &mut dyn FnMut(Goal)) -> Result<(), IpcError> {
        self.goal.drain(accept)
    }
    fn publish_command(&mut self, command: &WheelCommand) -> Result<(), IpcError> {
        self.command.send(*command)
    }
    fn publish_status(&mut self, status: &DaemonStatus) -> Result<(), IpcError> {
        self.status.send(*status)
    }
}

/// Runs the daemon on `namespace` until `shutdown` is set.
pub fn run(config: &DaemonConfig, namespace: &str, shutdown: &AtomicBool) -> Result<(), RunError> {
    let controller = config.controller().expect("validated when the configuration was loaded");
    let link = Link::attach(&config.ipc, namespace, "detourd")?;
    let mut ports = IpcPorts::open(&link)?;
    // Threads started from here on inherit the loop's real-time settings: start the supervisor
    // first, so it never competes with the loop at its priority or on its pinned CPU.
    let heartbeat = Arc::new(Heartbeat::default());
    let supervisor = Supervisor::start(Arc::clone(&heartbeat));
    config.realtime.apply()?;
    let settings = LoopSettings::from_config(config);
    let goal = config.goal.map(|g| Point2::new(g.x, g.y));
    let mut control = ControlLoop::new(controller, settings, goal);
    tracing::info!(
        namespace,
        rate_hz = config.control_loop.rate_hz,
        deadline_ms = settings.deadline_ns as f64 / 1e6,
        "detourd running"
    );
    control.run(&MonotonicClock, &mut ports, shutdown, |c| heartbeat.beat(c));
    supervisor.stop();
    Ok(())
}
