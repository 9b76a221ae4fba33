//! The simulator as a driver process: plays the robot in real time against a running
//! `detourd`, over the same iceoryx2 channels a real robot's driver uses.

use std::sync::atomic::{AtomicBool, Ordering};

use detour_control::config::DaemonConfig;
use detour_control::schedule::ReleaseSchedule;
use detour_core::frames::Pose;
use detour_interface::exit::ExitCode;
use detour_interface::ipc::Channel;
use detour_interface::messages::{DaemonStatus, Goal, IrSample, PoseSample, WheelCommand};
use detour_interface::mode::Mode;
use detour_link::{IpcError, Link, Notifier, Publisher, Subscriber};
use detour_rt::{monotonic_now_ns, sleep_until_ns};

use nalgebra::Point2;

use crate::driver::{ControlSide, ControllerReport, Readings, SimDriver};
use crate::record::{Recorder, Reported};
use crate::scenario::Scenario;
use crate::shadow::ShadowController;
use crate::simulation::{Report, Simulation};

/// While a command is due (the tick after an IR sample went out), the driver polls for it
/// this often, ns: it applies a command within this time of its arrival.
const COMMAND_POLL_NS: u64 = 20_000;

/// Every this many ticks the goal's publisher updates its connections, so that a daemon that
/// (re)started since receives the goal from the channel's history.
const GOAL_CONNECTIONS_EVERY: u64 = 100;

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
    /// Wakes the daemon's loop after each IR sample: it sleeps until then, no polling.
    ir_notifier: Notifier,
    pose: Publisher<PoseSample>,
    goal: Publisher<Goal>,
    /// Wakes the daemon's goal intake after each goal sent or re-offered.
    goal_notifier: Notifier,
    commands: Subscriber<WheelCommand>,
    status: Subscriber<DaemonStatus>,
    seq: [u64; 3],
}

impl DriverPorts {
    pub fn open(link: &Link) -> Result<Self, IpcError> {
        Ok(Self {
            namespace: link.namespace().to_owned(),
            ir: link.publisher()?,
            ir_notifier: link.channel_notifier(Channel::Ir)?,
            pose: link.publisher()?,
            goal: link.publisher()?,
            goal_notifier: link.channel_notifier(Channel::Goal)?,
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
        self.ir.send(IrSample { seq, timestamp_ns: monotonic_now_ns(), raw, reserved: 0 })?;
        self.ir_notifier.notify();
        Ok(())
    }

    fn send_pose(&mut self, pose: Pose) -> Result<(), IpcError> {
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
        self.goal.send(Goal { seq, timestamp_ns: monotonic_now_ns(), x, y })?;
        self.goal_notifier.notify();
        Ok(())
    }

    /// Connects subscribers that appeared since (a restarted daemon), handing them the goal
    /// from the channel's history, and wakes the daemon's goal intake for it.
    fn offer_goal(&self) {
        self.goal.update_connections();
        self.goal_notifier.notify();
    }
}

/// Plays `scenario` in real time until its outcome, with the robot, IR calibration and
/// controller of `config` (the daemon's: the recorder's obstacle memory is the one its core
/// computes from the samples sent, see [`crate::shadow`]).
///
/// First the start pose, the readings and the goal are published with the robot held still,
/// until the daemon's commands show it has them; then the [`SimDriver`] ticks at the
/// scenario's physics rate, and the wheels follow the newest command from the moment it
/// arrives (the physics step is split there), or stop when none arrived for
/// `physics.command_timeout_ms`.
pub fn run_live(
    ports: &mut DriverPorts,
    scenario: &Scenario,
    config: &DaemonConfig,
    recorder: Option<&mut Recorder>,
    shutdown: &AtomicBool,
) -> Result<Report, LiveError> {
    let mut sim = Simulation::new(scenario, config.robot)?;
    let goal = sim.goal();
    let measured = sim.measured_pose();
    let mut driver = SimDriver::new(sim, config.ir, recorder);
    let shadow = ShadowController::new(config, goal)?;
    ports.send_goal(goal.x, goal.y)?;
    let period_ns = (1e9 / scenario.physics.rate_hz).round() as u64;
    let mut side = Live {
        ports,
        shadow,
        schedule: ReleaseSchedule::new(monotonic_now_ns(), period_ns),
        period_ns,
        shutdown,
        goal,
        measured,
        last_command_seq: 0,
        status: None,
    };
    side.attach(&mut driver)?;
    driver.run(&mut side)
}

/// `detourd` over iceoryx2, on the real clock: one physics tick a period.
struct Live<'p, 's> {
    ports: &'p mut DriverPorts,
    shadow: ShadowController,
    schedule: ReleaseSchedule,
    period_ns: u64,
    shutdown: &'s AtomicBool,
    goal: Point2<f64>,
    /// The newest pose published.
    measured: Pose,
    last_command_seq: u64,
    /// The daemon's newest status, and the simulated time it arrived.
    status: Option<(DaemonStatus, f64)>,
}

impl Live<'_, '_> {
    /// Publishes the start's readings with the robot held still until the daemon's commands
    /// show that our samples reached it and it has our goal.
    fn attach(&mut self, driver: &mut SimDriver) -> Result<(), LiveError> {
        let deadline = monotonic_now_ns() + (ATTACH_TIMEOUT_S * 1e9) as u64;
        let ir_every = driver.schedule().ir_every;
        for tick in 0u64.. {
            let mut attached = false;
            self.wait_for_release(false, &mut |command, _| {
                driver.apply(command, None);
                attached |= command.ir_seq > 0 && command.pose_seq > 0 && driver.mode() != Mode::Waiting;
            })?;
            if attached {
                return Ok(());
            }
            if monotonic_now_ns() > deadline {
                return Err(LiveError::NoDaemon { namespace: self.ports.namespace.clone() });
            }
            if tick.is_multiple_of(ir_every) {
                let raw = driver.sim().read_ir();
                self.ports.send_ir(raw)?;
                self.ports.send_pose(driver.sim().measured_pose())?;
                self.ports.offer_goal();
            }
            self.schedule.advance(monotonic_now_ns());
        }
        unreachable!("the attach deadline ends the wait")
    }

    /// Waits for the tick's release, handing each new command to `apply` with how far into the
    /// tick it arrived. With `poll` (an answer to IR just sent is due within microseconds) it
    /// polls every [`COMMAND_POLL_NS`], otherwise it sleeps once to the release.
    fn wait_for_release(
        &mut self,
        poll: bool,
        apply: &mut dyn FnMut(&WheelCommand, f64),
    ) -> Result<(), LiveError> {
        if self.shutdown.load(Ordering::Relaxed) {
            return Err(LiveError::Interrupted);
        }
        let release = self.schedule.release_ns();
        loop {
            let now = monotonic_now_ns();
            if let Some(c) = self.ports.commands.latest()?
                && c.seq != self.last_command_seq
            {
                self.last_command_seq = c.seq;
                // The tick began one period before this release: the old command ran until
                // now, the new one runs from now.
                let into_tick_ns = (now.min(release) + self.period_ns).saturating_sub(release);
                apply(&c, into_tick_ns as f64 / 1e9);
            }
            if now >= release {
                return Ok(());
            }
            let wake = if poll { (now + COMMAND_POLL_NS).min(release) } else { release };
            sleep_until_ns(wake).map_err(LiveError::Clock)?;
        }
    }
}

impl ControlSide for Live<'_, '_> {
    type Error = LiveError;

    fn publish(&mut self, readings: &Readings) -> Result<(), LiveError> {
        if let Some(raw) = readings.ir {
            self.ports.send_ir(raw)?;
        }
        if let Some(pose) = readings.pose {
            self.measured = pose;
            self.ports.send_pose(pose)?;
        }
        if let Some(raw) = readings.ir {
            self.shadow.observe(&raw, &self.measured);
        }
        if readings.tick.is_multiple_of(GOAL_CONNECTIONS_EVERY) {
            self.ports.offer_goal();
        }
        if let Some(s) = self.ports.status.latest()? {
            self.status = Some((s, readings.time_s));
        }
        Ok(())
    }

    fn answers(
        &mut self,
        readings: &Readings,
        apply: &mut dyn FnMut(&WheelCommand, f64),
    ) -> Result<(), LiveError> {
        self.wait_for_release(readings.ir.is_some(), apply)?;
        self.schedule.advance(monotonic_now_ns());
        Ok(())
    }

    fn report(&mut self, _readings: &Readings, time_s: f64) -> ControllerReport {
        let target = self.status.map_or(self.goal, |(s, _)| Point2::new(s.target_x, s.target_y));
        ControllerReport {
            target,
            reported: self.status.and_then(|(s, at_s)| Reported::of_status(&s, at_s)),
            memory: self.shadow.memory(time_s),
        }
    }
}
