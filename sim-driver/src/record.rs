//! The recorded path of a run, written as CSV, with what the controller was doing (strategy,
//! sub-mode, safety layer) and snapshots of the obstacle memory for plots and MCAP.

use std::io::Write;

use detour_core::frames::{Pose, SENSOR_COUNT};
use detour_core::kinematics::WheelSpeeds;
use detour_core::obstacle_memory::ObstacleMemory;
use detour_interface::messages::{DaemonStatus, side_name};
use detour_interface::mode::Mode;
use detour_viz::{ControllerView, MemoryPoint};
use nalgebra::Point2;

/// The memory is kept every this many seconds of a run (and its newest state always).
pub const MEMORY_SNAPSHOT_INTERVAL_S: f64 = 0.2;

/// One recorded instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    pub time_s: f64,
    /// Ground-truth pose.
    pub pose: Pose,
    /// The pose the robot believes: its odometry, which it publishes (before the pose noise).
    pub odometry: Pose,
    /// Contacts with moving obstacles so far: the robot's fault, and struck.
    pub contacts_at_fault: u32,
    pub contacts_struck: u32,
    /// Commanded wheel angular velocities, rad/s.
    pub wheels: WheelSpeeds,
    /// The controller's mode for that command.
    pub mode: Mode,
    /// d_0 … d_5 from the published raw readings, metres.
    pub distances: [f64; SENSOR_COUNT],
    /// The controller's active target: the goal, or the temporary goal while avoiding.
    pub target: Point2<f64>,
    /// Strategy, boundary side, memory size and safety layer: from the loop at that cycle
    /// (in-process runs) or from the daemon's newest status (live runs; none before the first).
    pub controller: Option<Reported>,
}

/// What the controller reported, and when.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reported {
    pub view: ControllerView,
    /// The daemon's loop health, reported with it (live runs).
    pub loop_stats: Option<LoopStats>,
    /// The run's time of the report, seconds: the row's own in-process (the loop's own cycle);
    /// in live runs when the daemon's newest status arrived (it publishes `[loop]
    /// status_rate_hz` of them a second, while the row's `mode` comes from every wheel command).
    pub at_s: f64,
}

impl Reported {
    /// A daemon's status that arrived at `at_s` (`None` for a strategy this version does not
    /// know).
    pub fn of_status(status: &DaemonStatus, at_s: f64) -> Option<Self> {
        let loop_stats = LoopStats {
            deadline_misses: status.deadline_misses,
            lateness_p99_ns: status.lateness.p99_ns,
            execution_p99_ns: status.execution.p99_ns,
        };
        Some(Self { view: ControllerView::from_status(status)?, loop_stats: Some(loop_stats), at_s })
    }
}

/// A summary of the daemon's loop health, from its status message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LoopStats {
    pub deadline_misses: u64,
    pub lateness_p99_ns: u64,
    pub execution_p99_ns: u64,
}

/// The remembered obstacle points at one instant.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MemorySnapshot {
    pub time_s: f64,
    pub points: Vec<MemoryPoint>,
}

impl MemorySnapshot {
    /// The points of `memory` with their ages, for a loop of period `cycle_period_s`.
    pub fn of(time_s: f64, memory: &ObstacleMemory, cycle_period_s: f64) -> Self {
        let points = memory
            .points()
            .iter()
            .map(|p| MemoryPoint {
                x: p.position.x,
                y: p.position.y,
                age_s: memory.cycle().saturating_sub(p.seen_cycle) as f64 * cycle_period_s,
            })
            .collect();
        Self { time_s, points }
    }
}

/// Rows of a run, in time order, and the obstacle memory every
/// [`MEMORY_SNAPSHOT_INTERVAL_S`].
#[derive(Debug, Clone, Default)]
pub struct Recorder {
    pub rows: Vec<Row>,
    /// Snapshots of the memory in time order (empty with the handout's strategy, which
    /// remembers nothing).
    pub memory: Vec<MemorySnapshot>,
    /// The memory at the last [`Recorder::push_memory`]: the end of the run.
    pub final_memory: MemorySnapshot,
    /// The age at which the memory forgets a point, seconds (`avoidance.memory.max_age_s`).
    pub memory_max_age_s: f64,
    /// The scenario indices of the moving obstacles.
    pub moving: Vec<usize>,
    /// Per row (when the scenario has moving obstacles): where each moving obstacle's
    /// reference point was, in the order of [`Self::moving`].
    pub moving_positions: Vec<Vec<Point2<f64>>>,
}

impl Recorder {
    /// A recorder for a controller whose memory forgets points after `memory_max_age_s`.
    pub fn new(memory_max_age_s: f64) -> Self {
        Self { memory_max_age_s, ..Self::default() }
    }

    pub fn push(&mut self, row: Row) {
        self.rows.push(row);
    }

    /// The memory now: kept as the final memory, and as a snapshot when the last one is
    /// [`MEMORY_SNAPSHOT_INTERVAL_S`] old.
    pub fn push_memory(&mut self, snapshot: MemorySnapshot) {
        let due = self
            .memory
            .last()
            .is_none_or(|last| snapshot.time_s - last.time_s >= MEMORY_SNAPSHOT_INTERVAL_S - 1e-9);
        if due && !snapshot.points.is_empty() {
            self.memory.push(snapshot.clone());
        }
        self.final_memory = snapshot;
    }

    /// Where the moving obstacles were at row `i`'s time (empty without any).
    pub fn moving_at(&self, i: usize) -> &[Point2<f64>] {
        self.moving_positions.get(i).map_or(&[], Vec::as_slice)
    }

    /// The newest snapshot at or before `time_s` (nothing before the first).
    pub fn memory_at(&self, time_s: f64) -> &[MemoryPoint] {
        let i = self.memory.partition_point(|s| s.time_s <= time_s + 1e-9);
        i.checked_sub(1).map_or(&[], |i| &self.memory[i].points)
    }

    /// CSV with a header: `time_s,x,y,theta` (the true pose), `wheel0..2,mode,d0..d5`, the
    /// odometry `odom_x_m,odom_y_m,odom_theta_rad`, the contacts so far
    /// `contacts_at_fault,contacts_struck`, for each moving obstacle `obstacle<i>_x_m,
    /// obstacle<i>_y_m` (i its index in the scenario), then what the controller reported:
    /// `strategy,follow_side,remembered_points,clearance_m,speed_scale,vx_m_s,vy_m_s`, the sensors
    /// found faulty `dead_sensors,stuck_sensors` (bit i for S_i) and, last,
    /// `reported_age_s`, how long before the row it did (empty before a live run's first
    /// status; `clearance_m` empty with no point near).
    pub fn write_csv(&self, mut out: impl Write) -> std::io::Result<()> {
        write!(
            out,
            "time_s,x_m,y_m,theta_rad,wheel0_rad_s,wheel1_rad_s,wheel2_rad_s,mode,d0_m,d1_m,d2_m,d3_m,d4_m,d5_m,\
             odom_x_m,odom_y_m,odom_theta_rad,contacts_at_fault,contacts_struck,"
        )?;
        for i in &self.moving {
            write!(out, "obstacle{i}_x_m,obstacle{i}_y_m,")?;
        }
        writeln!(
            out,
            "strategy,follow_side,remembered_points,clearance_m,speed_scale,vx_m_s,vy_m_s,dead_sensors,stuck_sensors,reported_age_s"
        )?;
        for (k, r) in self.rows.iter().enumerate() {
            let [w0, w1, w2] = r.wheels;
            let d = r.distances;
            write!(
                out,
                "{:.4},{:.6},{:.6},{:.6},{w0:.4},{w1:.4},{w2:.4},{},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},",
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
            let o = r.odometry;
            write!(
                out,
                "{:.6},{:.6},{:.6},{},{},",
                o.x, o.y, o.theta, r.contacts_at_fault, r.contacts_struck
            )?;
            for p in self.moving_at(k) {
                write!(out, "{:.4},{:.4},", p.x, p.y)?;
            }
            match &r.controller {
                Some(Reported { view: c, at_s, .. }) => writeln!(
                    out,
                    "{},{},{},{},{:.3},{:.4},{:.4},{},{},{:.4}",
                    c.strategy.name(),
                    side_name(c.follow_side),
                    c.remembered_points,
                    c.clearance_m.map_or(String::new(), |m| format!("{m:.4}")),
                    c.speed_scale,
                    c.vx_m_s,
                    c.vy_m_s,
                    c.sensor_faults.dead.bits(),
                    c.sensor_faults.stuck.bits(),
                    r.time_s - at_s
                )?,
                None => writeln!(out, ",,,,,,,,,")?,
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use detour_core::avoidance::Strategy;
    use detour_core::boundary_following::Side;
    use detour_core::sensor_health::{SensorFaults, SensorSet};

    fn row(controller: Option<Reported>) -> Row {
        Row {
            time_s: 1.0,
            pose: Pose::default(),
            odometry: Pose::new(0.01, 0.0, 0.0),
            contacts_at_fault: 0,
            contacts_struck: 2,
            wheels: [0.0; 3],
            mode: Mode::FollowBoundary,
            distances: [0.4; SENSOR_COUNT],
            target: Point2::origin(),
            controller,
        }
    }

    #[test]
    fn the_csv_names_the_strategy_its_sub_mode_and_the_safety_layer() {
        let view = ControllerView {
            strategy: Strategy::Guarded,
            mode: Mode::FollowBoundary,
            follow_side: Some(Side::Left),
            remembered_points: 42,
            clearance_m: Some(0.031),
            speed_scale: 0.5,
            vx_m_s: 0.1,
            vy_m_s: -0.05,
            omega_rad_s: 0.0,
            sensor_faults: SensorFaults { dead: SensorSet::EMPTY.with(4), stuck: SensorSet::EMPTY },
        };
        let mut recorder = Recorder { moving: vec![3], ..Recorder::default() };
        recorder.push(row(Some(Reported { view, loop_stats: None, at_s: 0.94 })));
        recorder.moving_positions.push(vec![Point2::new(0.5, -0.25)]);
        recorder.push(row(None));
        recorder.moving_positions.push(vec![Point2::new(0.5, -0.2)]);
        let mut csv = Vec::new();
        recorder.write_csv(&mut csv).unwrap();
        let csv = String::from_utf8(csv).unwrap();
        let lines: Vec<&str> = csv.lines().collect();
        let header: Vec<&str> = lines[0].split(',').collect();
        let value = |line: &str, key: &str| {
            let i = header.iter().position(|h| *h == key).unwrap();
            line.split(',').nth(i).unwrap().to_owned()
        };
        assert_eq!(value(lines[1], "mode"), "follow-boundary");
        assert_eq!(value(lines[1], "strategy"), "guarded");
        assert_eq!(value(lines[1], "follow_side"), "left");
        assert_eq!(value(lines[1], "remembered_points"), "42");
        assert_eq!(value(lines[1], "clearance_m"), "0.0310");
        assert_eq!(value(lines[1], "vy_m_s"), "-0.0500");
        assert_eq!(value(lines[1], "reported_age_s"), "0.0600");
        assert_eq!(
            (value(lines[1], "dead_sensors"), value(lines[1], "stuck_sensors")),
            ("16".into(), "0".into())
        );
        assert!(lines.iter().all(|l| l.split(',').count() == header.len()), "{csv}");
        assert_eq!(value(lines[2], "strategy"), "");
        assert_eq!(value(lines[1], "odom_x_m"), "0.010000");
        assert_eq!(value(lines[1], "contacts_struck"), "2");
        assert_eq!(value(lines[2], "obstacle3_y_m"), "-0.2000");
    }

    #[test]
    fn memory_snapshots_are_kept_at_their_interval_and_the_newest_is_the_final_memory() {
        let point = |age_s| MemoryPoint { x: 0.0, y: 0.0, age_s };
        let mut recorder = Recorder::new(5.0);
        for k in 0..=10 {
            let time_s = k as f64 * 0.05;
            recorder.push_memory(MemorySnapshot { time_s, points: vec![point(time_s)] });
        }
        let times: Vec<f64> = recorder.memory.iter().map(|s| s.time_s).collect();
        assert_eq!(times.len(), 3, "{times:?}");
        assert_eq!(recorder.final_memory.time_s, 0.5);
        assert!(recorder.memory_at(-1.0).is_empty());
        assert_eq!(recorder.memory_at(0.3)[0].age_s, times[1]);
    }
}
