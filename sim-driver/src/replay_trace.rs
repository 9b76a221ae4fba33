//! A replay's rows for its plot and MCAP (`detour-sim replay --plot/--mcap`), drawn by the
//! writers of `detour-sim run`: at each replayed cycle, the pose and IR the daemon had
//! received, the replayed command and its mode, the loop's target and obstacle memory. The
//! path is the recorded one (a what-if changes the commands and modes, not where the robot
//! went); the obstacles are not in a record, so the plot shows where the IR beams met
//! something instead.

use std::path::Path;

use detour_control::config::DaemonConfig;
use detour_control::control_loop::ControlLoop;
use detour_core::frames::{Pose, SENSOR_COUNT};
use detour_core::ir_calibration::IrCalibration;
use detour_core::kinematics::RobotGeometry;
use detour_interface::messages::{PoseSample, WheelCommand};
use detour_interface::mode::Mode;
use detour_record::record::Record;
use detour_viz::ControllerView;
use nalgebra::Point2;

use crate::map::RunMap;
use crate::mcap_export::{self, McapError};
use crate::plot::{PlotError, plot_map};
use crate::record::{MemorySnapshot, Recorder, Reported, Row};

/// Rows a second a trace keeps at most, as `detour-sim run` records them: every cycle of a
/// 100 Hz loop, every tenth of a 1 kHz one.
const ROWS_PER_S: f64 = 100.0;

/// The rows of the runs replayed so far, one after the other.
#[derive(Debug, Default)]
pub struct Trace {
    recorder: Recorder,
    pose: Option<PoseSample>,
    ir: Option<[u16; SENSOR_COUNT]>,
    calibration: IrCalibration,
    robot: RobotGeometry,
    period_s: f64,
    /// A row every this many cycles.
    every: u64,
    /// The cycles of the run so far.
    cycles: u64,
    /// The newest goal the loop held.
    goal: Option<Point2<f64>>,
    /// The runs so far end this long after the first row, s: the next run's rows follow them.
    carried_s: f64,
}

/// Where a trace is written.
#[derive(Debug, Clone, Copy, Default)]
pub struct TraceFiles<'a> {
    pub plot: Option<&'a Path>,
    pub mcap: Option<&'a Path>,
}

/// Why a trace could not be written.
#[derive(Debug, thiserror::Error)]
pub enum TraceError {
    #[error(transparent)]
    Plot(#[from] PlotError),
    #[error(transparent)]
    Mcap(#[from] McapError),
}

impl Trace {
    /// A run is replayed next, with `config`: its calibration, geometry and period.
    pub fn start_run(&mut self, config: &DaemonConfig) {
        self.carried_s = self.recorder.rows.last().map_or(0.0, |r| r.time_s + self.period_s);
        (self.pose, self.ir) = (None, None);
        self.calibration = config.ir;
        self.robot = config.robot;
        self.period_s = 1.0 / config.control_loop.rate_hz;
        self.every = (config.control_loop.rate_hz / ROWS_PER_S).ceil().max(1.0) as u64;
        self.cycles = 0;
        self.recorder.memory_max_age_s = config.avoidance.memory.max_age_s;
    }

    /// Remembers the newest pose and IR received.
    pub fn sample(&mut self, record: &Record) {
        match record {
            Record::Pose { sample, .. } => self.pose = Some(*sample),
            Record::Ir { sample, .. } => self.ir = Some(sample.raw),
            _ => {}
        }
    }

    /// The cycle replayed `time_s` after its run's first, which sent `replayed`: a row every
    /// `every` cycles once a pose was received.
    pub fn cycle(&mut self, time_s: f64, control: &mut ControlLoop, replayed: &WheelCommand) {
        self.goal = control.goal().or(self.goal);
        self.cycles += 1;
        let Some(p) = self.pose.filter(|_| (self.cycles - 1).is_multiple_of(self.every)) else { return };
        let time_s = self.carried_s + time_s;
        let pose = Pose::new(p.x, p.y, p.theta);
        let view = ControllerView::from_status(&control.status(replayed.timestamp_ns));
        let calibration = self.calibration;
        self.recorder.push(Row {
            time_s,
            pose,
            odometry: pose,
            contacts_at_fault: 0,
            contacts_struck: 0,
            wheels: replayed.wheel_rad_s,
            mode: Mode::from_wire(replayed.mode).unwrap_or(Mode::InvalidInput),
            distances: self.ir.map_or([f64::NAN; SENSOR_COUNT], |raw| {
                raw.map(|r| calibration.distance(r).unwrap_or(f64::NAN))
            }),
            target: control
                .last_step()
                .map_or(self.goal.unwrap_or(pose.position()), |s| s.diagnostics.target),
            controller: view.map(|view| Reported { view, loop_stats: None, at_s: time_s }),
        });
        self.recorder.push_memory(MemorySnapshot::of(time_s, &control.state().memory, self.period_s));
    }

    /// Writes the plot and the MCAP asked for, titled `title`.
    pub fn write(&self, title: String, files: TraceFiles<'_>) -> Result<(), TraceError> {
        let start = self.recorder.rows.first().map_or((0.0, 0.0), |r| (r.pose.x, r.pose.y));
        let map = RunMap {
            title,
            start,
            goal: self.goal.map(|g| (g.x, g.y)),
            obstacles: &[],
            rays_at_end: false,
            ir_hits_below_m: Some(self.calibration.max_distance_m),
        };
        if let Some(path) = files.plot {
            plot_map(path, &map, &self.recorder, &self.robot)?;
        }
        if let Some(path) = files.mcap {
            mcap_export::write_map(path, &map, &self.recorder, &self.robot)?;
        }
        Ok(())
    }
}
