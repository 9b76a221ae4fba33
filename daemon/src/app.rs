//! Wiring of the `detourd` binary: channels, real-time settings, the loop on the real clock,
//! and exit codes. `main` only parses arguments, sets up logging and signals, and calls [`run`].

use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use detour_control::clock::MonotonicClock;
use detour_control::config::DaemonConfig;
use detour_control::control_loop::{ControlLoop, LoopEnd, LoopSettings};
use detour_interface::exit::ExitCode;
use detour_interface::ipc::Channel;
use detour_link::peer_retry::PeerRetry;
use detour_link::{AnnouncementError, IpcError, Link};
use detour_record::record::ResumedGoal;
use nalgebra::Point2;

use crate::goal_file::{GoalFile, GoalSaver};
use crate::ports::IpcPorts;
use crate::record_ring::RecordRing;
use crate::record_writer::RecordWriter;
use crate::recording_ports::{RecordingPorts, cycle_record};
use crate::runtime_watch::RuntimeWatch;
use crate::supervisor::{Heartbeat, Supervisor};

/// Why the daemon could not run.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error(transparent)]
    Realtime(#[from] detour_control::realtime::RealtimeError),
    #[error("cannot install the SIGINT/SIGTERM handler: {0}")]
    Signal(#[from] ctrlc::Error),
    #[error("{0}; the daemon stopped after a final zero command")]
    RuntimeDirLost(#[from] AnnouncementError),
}

impl RunError {
    pub fn exit_code(&self) -> ExitCode {
        match self {
            RunError::Ipc(e) => e.exit_code(),
            RunError::Signal(_) => ExitCode::Software,
            RunError::Realtime(_) => ExitCode::NoPermission,
            RunError::RuntimeDirLost(_) => ExitCode::RuntimeDirLost,
        }
    }
}

/// Runs the daemon on `namespace` until `shutdown` is set, the overrun policy stops it, or its
/// runtime directory disappears.
pub fn run(config: &DaemonConfig, namespace: &str, shutdown: &AtomicBool) -> Result<LoopEnd, RunError> {
    let controller = config.controller().expect("validated when the configuration was loaded");
    // iceoryx2 sets up connections to new peers inside `receive` and `send`: on the loop's
    // thread it waits for none. Goals come in on a thread of their own, and peers the loop's
    // ports could not connect are retried on another (both started here, before the loop takes
    // its real-time settings).
    let link = Link::attach_realtime(&config.ipc, namespace, "detourd")?;
    let (ports, goal_intake) = IpcPorts::open(&link, &config.ipc)?;
    let ring = config.record.enabled.then(|| Arc::new(RecordRing::new(RecordRing::CAPACITY)));
    let mut ports = RecordingPorts::new(ports, ring.clone());
    let peer_retry = PeerRetry::start(&config.ipc, namespace, link.failed_connections())?;
    let announcement = link.announcement(Channel::WheelCmd)?;
    std::thread::scope(|scope| {
        // Threads started from here on inherit the loop's real-time settings: start the
        // supervisor, the watcher, the goal saver and the record's writer first, so they never
        // compete with the loop at its priority or on its pinned CPU.
        let heartbeat = Arc::new(Heartbeat::default());
        let supervisor = Supervisor::start(Arc::clone(&heartbeat));
        let watch = RuntimeWatch::start(scope, announcement, shutdown);
        let goal_file = GoalFile::of(&link);
        let saved = goal_file.load();
        let mut goal_saver = GoalSaver::start(goal_file.clone(), saved);
        let resumed = saved.map(|(goal, timestamp_ns)| ResumedGoal::new(goal.x, goal.y, timestamp_ns));
        let recorder =
            ring.as_ref().map(|ring| RecordWriter::start(config, namespace, resumed, Arc::clone(ring)));
        let end = config.realtime.apply().map_err(RunError::from).map(|()| {
            let settings = LoopSettings::from_config(config);
            let goal = config.goal.map(|g| Point2::new(g.x, g.y));
            let mut control = ControlLoop::new(controller, settings, goal);
            if let Some((goal, timestamp_ns)) = saved {
                tracing::info!(x = goal.x, y = goal.y, path = %goal_file.path().display(), "resuming the goal set before the restart");
                control.resume_goal(goal, timestamp_ns);
            }
            tracing::info!(
                namespace,
                root = %link.runtime_dir().path().display(),
                rate_hz = config.control_loop.rate_hz,
                deadline_ms = settings.deadline_ns as f64 / 1e6,
                "detourd running"
            );
            control.run(&MonotonicClock, &mut ports, shutdown, |c| {
                heartbeat.beat(c);
                goal_saver.offer(c.stamped_goal());
                if let Some(ring) = &ring {
                    ring.offer(cycle_record(c));
                }
            })
        });
        if let Some(recorder) = recorder {
            recorder.stop();
        }
        goal_saver.stop();
        goal_intake.stop();
        peer_retry.stop();
        supervisor.stop();
        match watch.stop() {
            Some(lost) => Err(RunError::from(lost)),
            None => end,
        }
    })
}
