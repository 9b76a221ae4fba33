//! The simulator as a driver process: plays the robot in real time against a running
//! `detourd`, over the same iceoryx2 channels a real robot's driver uses.

use std::sync::atomic::{AtomicBool, Ordering};

use detour_control::config::DaemonConfig;
use detour_control::schedule::ReleaseSchedule;
use detour_core::cycle::Mode;
use detour_interface::exit::ExitCode;
use detour_interface::ipc::{IpcError, Link, Publisher, Subscriber};
use detour_interface::messages::{DaemonStatus, Goal, IrSample, PoseSample, WheelCommand};
use detour_rt::{monotonic_now_ns, sleep_until_ns};

use crate::record::{Recorder, Reported};
use crate::scenario::Scenario;
use crate::shadow::ShadowController;
use crate::simulation::{Report, Simulation};

/// While a command is due (the tick after an IR sample went out), the driver polls for it
/// this often, ns: it applies a command within this time of its arrival.
const COMMAND_POLL_NS: u64 = 20_000;

/// How long `run` waits for a daemon to start commanding before giving up, seconds.
pub const ATTACH_TIMEOUT_S: f64 = 10.0;

/// Why a live run could not complete.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error(
        "no detourd answered on namespace {namespace:?} within {ATTACH_TIMEOUT_S} s; start one with `detourd --namespace {namespace}`"
    )]
    NoDaemon { namespace: String },
    #[error("interrupted")]
    Interrupted,
    #[error("clock_nanosleep failed: {0}")]
    Clock(std::io::Error),
    #[error("invalid robot configuration: {0}")]
    Config(#[from] detour_core::config::ConfigError),
}

impl LiveError {
    /// The exit code `detour-sim` ends with when this error stops it.
    pub fn exit_code(&self) -> ExitCode {
        match self {
            LiveError::Ipc(e) => e.exit_code(),
            LiveError::NoDaemon { .. } => ExitCode::Unavailable,
            LiveError::Interrupted => ExitCode::Interrupted,
            LiveError::Clock(_) => ExitCode::Software,
            LiveError::Config(_) => ExitCode::Config,
        }
    }
}

/// The driver's ports, kept across runs so sequence numbers keep increasing.
pub struct DriverPorts {
    namespace: String,
    ir: Publisher<IrSample>,
    pose: Publisher<PoseSample>,
    goal: Publisher<Goal>,
    commands: Subscriber<WheelCommand>,
    status: Subscriber<DaemonStatus>,
    seq: [u64; 3],
}

impl DriverPorts {
    pub fn open(link: &Link) -> Result<Self, IpcError> {
        Ok(Self {
            namespace: link.namespace().to_owned(),
            ir: link.publisher()?,
            pose: link.publisher()?,
            goal: link.publisher()?,
            commands: link.subscriber()?,
            status: link.subscriber()?,
            seq: [0; 3],
        })
    }

    fn next_seq(&mut self, stream: usize) -> u64 {
        self.seq[stream] += 1;
        self.seq[stream]
    }

    fn send_ir(&mut self, raw: [u16; 6]) -> Result<(), IpcError> {
        let seq = self.next_seq(0);
        self.ir.send(IrSample { seq, timestamp_ns: monotonic_now_ns(), raw, reserved: 0 })
    }

    fn send_pose(&mut self, pose: detour_core::frames::Pose) -> Result<(), IpcError> {
        let seq = self.next_seq(1);
        self.pose.send(PoseSample {
            seq,
            timestamp_ns: monotonic_now_ns(),
            x: pose.x,
            y: pose.y,
            theta: pose.theta,
        })
    }

    fn send_goal(&mut self, x: f64, y: f64) -> Result<(), IpcError> {
        let seq = self.next_seq(2);
        self.goal.send(Goal { seq, timestamp_ns: monotonic_now_ns(), x, y })
    }
}

/// Plays `scenario` in real time until its outcome, with the robot, IR calibration and
/// controller of `config` (the daemon's: the recorder's obstacle memory is the one its core
/// computes from the samples sent, see [`crate::shadow`]).
///
/// First the start pose, the readings and the goal are published with the robot held still,
/// until the daemon's commands show it has them; then physics runs at the scenario's rate,
/// IR and pose are published at theirs, and the wheels follow the newest command from the
/// moment it arrives (the physics step is split there), or stop when none arrived for
/// `physics.command_timeout_ms`.
pub fn run_live(
    ports: &mut DriverPorts,
    scenario: &Scenario,
    config: &DaemonConfig,
    mut recorder: Option<&mut Recorder>,
    shutdown: &AtomicBool,
) -> Result<Report, LiveError> {
    let mut sim = Simulation::new(scenario, config.robot)?;
    let ir = &config.ir;
    let physics_hz = scenario.physics.rate_hz;
    let every = |rate_hz: f64| ((physics_hz / rate_hz).round() as u64).max(1);
    let (ir_every, pose_every, record_every) =
        (every(scenario.sensors.ir_rate_hz), every(scenario.sensors.pose_rate_hz), every(100.0));
    let dt = 1.0 / physics_hz;
    let period_ns = (1e9 / physics_hz).round() as u64;
    let command_timeout_s = scenario.physics.command_timeout_ms / 1e3;
    let goal = sim.goal();
    let mut shadow = ShadowController::new(config, goal)?;
    ports.send_goal(goal.x, goal.y)?;

    let mut schedule = ReleaseSchedule::new(monotonic_now_ns(), period_ns);
    let attach_deadline = monotonic_now_ns() + (ATTACH_TIMEOUT_S * 1e9) as u64;
    let (mut attached, mut commanded, mut mode) = (false, [0.0; 3], Mode::Waiting);
    let (mut last_command_s, mut last_command_seq, mut watchdog_tripped) = (0.0, 0, false);
    let mut watchdog_stops_ms = Vec::new();
    // The daemon's newest status, and the simulated time it arrived.
    let mut status: Option<(DaemonStatus, f64)> = None;
    let mut measured = sim.measured_pose();
    // Physics already integrated into the current tick (a command that arrived mid-tick).
    let mut partial_s = 0.0;
    let mut mid_tick_outcome = None;
    for tick in 0u64.. {
        if shutdown.load(Ordering::Relaxed) {
            return Err(LiveError::Interrupted);
        }
        let release = schedule.release_ns();
        // After publishing IR the answer is due within microseconds: poll for it until the
        // tick, and apply it from the moment it arrives. Otherwise one sleep to the tick.
        let poll = tick > 0 && (tick - 1).is_multiple_of(ir_every);
        loop {
            let now = monotonic_now_ns();
            if let Some(c) = ports.commands.latest()?
                && c.seq != last_command_seq
            {
                if attached && mid_tick_outcome.is_none() {
                    // The tick began one period before this release: the old command ran
                    // until now, the new one runs from now.
                    let into_tick = (now.min(release) + period_ns).saturating_sub(release) as f64 / 1e9;
                    if into_tick > partial_s {
                        mid_tick_outcome = sim.advance(&commanded, into_tick - partial_s);
                        partial_s = into_tick;
                    }
                }
                last_command_seq = c.seq;
                last_command_s = sim.time_s();
                mode = Mode::from_wire(c.mode).unwrap_or(Mode::InvalidInput);
                commanded =
                    if c.wheel_rad_s.iter().all(|w| w.is_finite()) { c.wheel_rad_s } else { [0.0; 3] };
                // Our own samples reached the daemon, and it has our goal: start the clock.
                attached |= c.ir_seq > 0 && c.pose_seq > 0 && mode != Mode::Waiting;
            }
            if now >= release {
                break;
            }
            let wake = if poll { (now + COMMAND_POLL_NS).min(release) } else { release };
            sleep_until_ns(wake).map_err(LiveError::Clock)?;
        }
        let now = monotonic_now_ns();
        if !attached {
            if now > attach_deadline {
                return Err(LiveError::NoDaemon { namespace: ports.namespace.clone() });
            }
            if tick.is_multiple_of(ir_every) {
                let raw = sim.read_ir();
                ports.send_ir(raw)?;
                ports.send_pose(sim.measured_pose())?;
                ports.goal.update_connections();
            }
            schedule.advance(monotonic_now_ns());
            continue;
        }
        // The watchdog runs on the simulator's clock, the time the simulated robot lives in.
        let silence_s = sim.time_s() - last_command_s;
        if silence_s >= command_timeout_s - dt / 2.0 {
            commanded = [0.0; 3];
            if !watchdog_tripped {
                tracing::warn!(
                    timeout_ms = scenario.physics.command_timeout_ms,
                    "no fresh wheel command: wheels stopped"
                );
                watchdog_stops_ms.push(silence_s * 1e3);
                watchdog_tripped = true;
            }
        } else if watchdog_tripped {
            tracing::info!("wheel commands are back");
            watchdog_tripped = false;
        }
        let outcome = match mid_tick_outcome.take() {
            Some(outcome) => Some(outcome),
            None => sim.advance(&commanded, (dt - partial_s).max(0.0)),
        };
        partial_s = 0.0;
        let raw = tick.is_multiple_of(ir_every).then(|| sim.read_ir());
        if let Some(raw) = raw {
            ports.send_ir(raw)?;
        }
        if tick.is_multiple_of(pose_every) {
            measured = sim.measured_pose();
            ports.send_pose(measured)?;
        }
        if let Some(raw) = raw {
            shadow.observe(&raw, &measured);
        }
        if tick.is_multiple_of(100) {
            ports.goal.update_connections();
        }
        if let Some(s) = ports.status.latest()? {
            status = Some((s, sim.time_s()));
        }
        if let Some(r) = recorder.as_deref_mut().filter(|_| tick.is_multiple_of(record_every)) {
            let target = status.map_or(goal, |(s, _)| nalgebra::Point2::new(s.target_x, s.target_y));
            let controller = status.and_then(|(s, at_s)| Reported::of_status(&s, at_s));
            r.push(sim.row(&commanded, mode, target, controller, ir));
            r.push_memory(shadow.memory(sim.time_s()));
        }
        if let Some(outcome) = outcome {
            return Ok(Report { watchdog_stops_ms, ..sim.report(outcome) });
        }
        schedule.advance(monotonic_now_ns());
    }
    unreachable!("the timeout ends every run")
}
