//! The recorded path of a run, written as CSV.

use std::io::Write;

use detour_core::cycle::Mode;
use detour_core::frames::{Pose, SENSOR_COUNT};
use detour_core::kinematics::WheelSpeeds;
use nalgebra::Point2;

/// One recorded instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    pub time_s: f64,
    /// Ground-truth pose.
    pub pose: Pose,
    /// Commanded wheel angular velocities, rad/s.
    pub wheels: WheelSpeeds,
    /// The controller's mode for that command.
    pub mode: Mode,
    /// d_0 … d_5 from the published raw readings, metres.
    pub distances: [f64; SENSOR_COUNT],
    /// The controller's active target: the goal, or the temporary goal while avoiding.
    pub target: Point2<f64>,
    /// The daemon's loop statistics at that instant (live runs).
    pub loop_stats: Option<LoopStats>,
}

/// A summary of the daemon's loop health, from its status message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LoopStats {
    pub deadline_misses: u64,
    pub lateness_p99_ns: u64,
    pub execution_p99_ns: u64,
}

/// Rows of a run, in time order.
#[derive(Debug, Clone, Default)]
pub struct Recorder {
    pub rows: Vec<Row>,
}

impl Recorder {
    pub fn push(&mut self, row: Row) {
        self.rows.push(row);
    }

    /// CSV with a header: `time_s,x,y,theta,wheel0..2,mode,d0..d5`.
    pub fn write_csv(&self, mut out: impl Write) -> std::io::Result<()> {
        writeln!(
            out,
            "time_s,x_m,y_m,theta_rad,wheel0_rad_s,wheel1_rad_s,wheel2_rad_s,mode,d0_m,d1_m,d2_m,d3_m,d4_m,d5_m"
        )?;
        for r in &self.rows {
            let [w0, w1, w2] = r.wheels;
            let d = r.distances;
            writeln!(
                out,
                "{:.4},{:.6},{:.6},{:.6},{w0:.4},{w1:.4},{w2:.4},{},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4}",
                r.time_s,
                r.pose.x,
                r.pose.y,
                r.pose.theta,
                r.mode.name(),
                d[0],
                d[1],
                d[2],
                d[3],
                d[4],
                d[5]
            )?;
        }
        Ok(())
    }
}
