//! One simulated run: world, robot body, sensors and the referee that decides the outcome.
//! The [`SimDriver`](crate::driver::SimDriver) of both runners advances it.
//!
//! # Contacts
//! An obstacle that touches the body is a contact, classified once, at its first instant:
//! - a standing obstacle: always a collision (it cannot move into the robot); the run ends;
//! - a moving one: **at fault** when the robot's own true velocity toward it (along the unit
//!   vector from the body's centre to the obstacle's nearest point) exceeds
//!   [`AT_FAULT_SPEED_M_S`]: a collision, the run ends; otherwise the robot was **struck**: the
//!   contact is counted, the obstacle steps back along its route, waits and walks on
//!   ([`World::bump`]), and the run goes on. A contact never moves the robot.
//!
//! A contact lasts while they overlap; the next one after they parted is classified anew.
//!
//! # Odometry
//! The referee judges the goal on the pose the robot believes (its odometry, as published
//! without the pose noise) and contacts on the true pose; the report gives both final errors.

use detour_core::frames::{Pose, SENSOR_COUNT};
use detour_core::kinematics::{Kinematics, RobotGeometry, WheelSpeeds};
use detour_interface::exit::ExitCode;
use detour_interface::mode::Mode;
use nalgebra::Point2;
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, Normal};
use serde::Serialize;

use crate::physics::Drift;
use crate::physics::Robot;
use crate::record::{Reported, Row};
use crate::scenario::Scenario;
use crate::sensors::IrSensors;
use crate::world::World;

/// A moving obstacle's contact is the robot's fault above this speed of the robot toward it, m/s.
pub const AT_FAULT_SPEED_M_S: f64 = 0.02;

/// Demo 4.1's acceptance box: ±1 cm in x and in y.
pub const GOAL_BOX_M: f64 = 0.01;
/// The robot counts as settled after this long below the speed thresholds, seconds.
pub const SETTLE_S: f64 = 0.5;
const SETTLED_SPEED_M_S: f64 = 0.002;
const SETTLED_TURN_RAD_S: f64 = 0.02;

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Outcome {
    /// Settled inside the ±1 cm goal box.
    Reached,
    /// The body touched an obstacle.
    Collision,
    /// Neither within the scenario's timeout.
    Timeout,
}

impl Outcome {
    /// The outcome's name, as in the JSON reports.
    pub fn name(self) -> &'static str {
        match self {
            Outcome::Reached => "reached",
            Outcome::Collision => "collision",
            Outcome::Timeout => "timeout",
        }
    }

    /// The process exit code of `detour-sim run` for this outcome.
    pub fn exit_code(self) -> ExitCode {
        match self {
            Outcome::Reached => ExitCode::Ok,
            Outcome::Collision => ExitCode::Collision,
            Outcome::Timeout => ExitCode::Timeout,
        }
    }
}

/// The result of a run, printed as JSON by `--json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    pub scenario: String,
    pub outcome: Outcome,
    /// The final pose the robot believes (its odometry), which the goal is judged on.
    pub final_x: f64,
    pub final_y: f64,
    pub final_theta: f64,
    /// Euclidean distance from the believed final position to the goal, metres.
    pub final_error_m: f64,
    /// The true final position, and its distance to the goal, metres (the believed ones
    /// without odometry drift).
    pub true_final_x: f64,
    pub true_final_y: f64,
    pub true_final_error_m: f64,
    /// Simulated seconds until the outcome.
    pub time_s: f64,
    /// 1 when the run ended on a touch: a standing obstacle, or a moving one at fault.
    pub collisions: u32,
    /// Contacts with moving obstacles the robot drove into (the first ends the run).
    pub contacts_at_fault: u32,
    /// Contacts with moving obstacles that struck the robot.
    pub contacts_struck: u32,
    /// Every contact, in time order.
    pub contacts: Vec<Contact>,
    /// Closest approach of the robot body to any obstacle, metres (null without obstacles).
    pub min_clearance_m: Option<f64>,
    /// Length of the path the robot's centre travelled, metres.
    pub path_length_m: f64,
    /// For each time the command watchdog stopped the wheels: simulated milliseconds from the
    /// last command received to the stop.
    pub watchdog_stops_ms: Vec<f64>,
}

/// One contact of an obstacle with the body, at its first instant.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Contact {
    pub time_s: f64,
    /// Its index in the scenario's `[[obstacles]]`.
    pub obstacle: usize,
    /// Whether the obstacle moves.
    pub moving: bool,
    /// The robot's true velocity toward the obstacle's nearest point, m/s.
    pub toward_m_s: f64,
    /// A standing obstacle's contact, or a moving one's above [`AT_FAULT_SPEED_M_S`].
    pub at_fault: bool,
}

/// The world of one run and everything measured in it.
pub struct Simulation {
    scenario: Scenario,
    world: World,
    robot: Robot,
    sensors: IrSensors,
    body_radius_m: f64,
    pose_noise: Option<(Normal<f64>, Normal<f64>)>,
    rng: StdRng,
    time_s: f64,
    settled_for_s: f64,
    min_clearance_m: f64,
    path_length_m: f64,
    collisions: u32,
    contacts: Vec<Contact>,
    /// Per obstacle: whether it overlaps the body now.
    in_contact: Vec<bool>,
    last_ir: [u16; SENSOR_COUNT],
}

impl Simulation {
    pub fn new(
        scenario: &Scenario,
        geometry: RobotGeometry,
    ) -> Result<Self, detour_core::config::ConfigError> {
        let kinematics = Kinematics::new(geometry)?;
        let start = Pose::new(scenario.start.x, scenario.start.y, scenario.start.theta);
        let s = &scenario.sensors;
        let noise = |sd: f64| Normal::new(0.0, sd).expect("validated noise");
        let world = scenario.world();
        let p = &scenario.physics;
        let drift =
            Drift { wheel_scale: p.wheel_scale, wheel_slip: p.wheel_slip, seed: s.seed ^ 0xd21f_7000 };
        let mut simulation = Self {
            scenario: scenario.clone(),
            robot: Robot::new(kinematics, p.motor_time_constant_s, start)
                .with_wheel_accel_limit(p.max_wheel_accel_rad_s2)
                .with_drift(drift),
            sensors: IrSensors::new(
                geometry.sensor_ring_radius_m,
                s.beam_half_angle_deg.to_radians(),
                s.noise_raw,
                s.seed,
            )
            .with_faults(&s.faults),
            body_radius_m: geometry.body_radius_m,
            pose_noise: (s.pose_noise_m > 0.0 || s.pose_noise_rad > 0.0)
                .then(|| (noise(s.pose_noise_m), noise(s.pose_noise_rad))),
            rng: StdRng::seed_from_u64(s.seed.wrapping_add(0x5eed)),
            time_s: 0.0,
            settled_for_s: 0.0,
            min_clearance_m: world.clearance(&start.position(), geometry.body_radius_m),
            path_length_m: 0.0,
            collisions: 0,
            contacts: Vec::new(),
            in_contact: vec![false; world.len()],
            last_ir: [0; SENSOR_COUNT],
            world,
        };
        simulation.last_ir = simulation.sensors.read(&simulation.world, &start, 0.0);
        Ok(simulation)
    }

    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// The true pose.
    pub fn pose(&self) -> Pose {
        self.robot.pose
    }

    /// The pose the robot believes: its odometry.
    pub fn odometry(&self) -> Pose {
        self.robot.odometry
    }

    /// The world as it is now.
    pub fn world(&self) -> &World {
        &self.world
    }

    pub fn goal(&self) -> Point2<f64> {
        Point2::new(self.scenario.goal.x, self.scenario.goal.y)
    }

    /// Integrates one physics step under `commanded` and returns the outcome once decided.
    pub fn advance(&mut self, commanded: &WheelSpeeds, dt: f64) -> Option<Outcome> {
        let before = self.robot.pose.position();
        self.robot.advance(commanded, dt);
        let centre = self.robot.pose.position();
        self.path_length_m += (centre - before).norm();
        self.time_s += dt;
        self.world.advance(self.time_s, dt, &centre, self.body_radius_m);
        let mut clearance = f64::INFINITY;
        let mut collided = false;
        for i in 0..self.world.len() {
            let gap = self.world.shape(i).distance(&centre) - self.body_radius_m;
            clearance = clearance.min(gap);
            let touching = gap < 0.0;
            if touching && !self.in_contact[i] {
                collided |= self.contact(i, &centre).at_fault;
            }
            self.in_contact[i] = touching;
        }
        self.min_clearance_m = self.min_clearance_m.min(clearance);
        if collided {
            self.collisions += 1;
            return Some(Outcome::Collision);
        }
        let (speed, turn) = self.robot.speed();
        let offset = self.robot.odometry.position() - self.goal();
        let in_box = offset.x.abs() <= GOAL_BOX_M && offset.y.abs() <= GOAL_BOX_M;
        let still = speed < SETTLED_SPEED_M_S && turn < SETTLED_TURN_RAD_S;
        self.settled_for_s = if in_box && still { self.settled_for_s + dt } else { 0.0 };
        if self.settled_for_s >= SETTLE_S {
            return Some(Outcome::Reached);
        }
        (self.time_s >= self.scenario.timeout_s).then_some(Outcome::Timeout)
    }

    /// The first instant of obstacle `i` touching the body at `centre`: classified, recorded,
    /// and a struck walker told to step back.
    fn contact(&mut self, i: usize, centre: &Point2<f64>) -> Contact {
        let moving = self.world.is_moving(i);
        let toward_m_s = self.robot.velocity().dot(&self.world.shape(i).direction_from(centre));
        let at_fault = !moving || toward_m_s > AT_FAULT_SPEED_M_S;
        let contact = Contact { time_s: self.time_s, obstacle: i, moving, toward_m_s, at_fault };
        if moving && !at_fault {
            self.world.bump(i);
        }
        self.contacts.push(contact);
        contact
    }

    /// Contacts with moving obstacles so far: (at fault, struck).
    pub fn contact_counts(&self) -> (u32, u32) {
        let moving = self.contacts.iter().filter(|c| c.moving);
        let at_fault = moving.clone().filter(|c| c.at_fault).count() as u32;
        (at_fault, moving.count() as u32 - at_fault)
    }

    /// Samples the six IR sensors (and keeps the reading for [`Self::row`]).
    pub fn read_ir(&mut self) -> [u16; SENSOR_COUNT] {
        self.last_ir = self.sensors.read(&self.world, &self.robot.pose, self.time_s);
        self.last_ir
    }

    /// The pose as the driver reports it: the odometry plus the scenario's pose noise.
    pub fn measured_pose(&mut self) -> Pose {
        let p = self.robot.odometry;
        match &self.pose_noise {
            Some((xy, th)) => Pose::new(
                p.x + xy.sample(&mut self.rng),
                p.y + xy.sample(&mut self.rng),
                p.theta + th.sample(&mut self.rng),
            ),
            None => p,
        }
    }

    /// A recording row for the current instant: what the controller did (`commanded`, `mode`,
    /// `target`, `controller`) and what the world looked like.
    pub fn row(
        &self,
        commanded: &WheelSpeeds,
        mode: Mode,
        target: Point2<f64>,
        controller: Option<Reported>,
        ir: &detour_core::ir_calibration::IrCalibration,
    ) -> Row {
        let (contacts_at_fault, contacts_struck) = self.contact_counts();
        Row {
            time_s: self.time_s,
            pose: self.robot.pose,
            odometry: self.robot.odometry,
            contacts_at_fault,
            contacts_struck,
            wheels: *commanded,
            mode,
            distances: self.last_ir.map(|raw| ir.distance(raw).unwrap_or(f64::NAN)),
            target,
            controller,
        }
    }

    pub fn report(&self, outcome: Outcome) -> Report {
        let (p, truth) = (self.robot.odometry, self.robot.pose);
        let (contacts_at_fault, contacts_struck) = self.contact_counts();
        Report {
            scenario: self.scenario.name.clone(),
            outcome,
            final_x: p.x,
            final_y: p.y,
            final_theta: p.theta,
            final_error_m: (p.position() - self.goal()).norm(),
            true_final_x: truth.x,
            true_final_y: truth.y,
            true_final_error_m: (truth.position() - self.goal()).norm(),
            time_s: self.time_s,
            collisions: self.collisions,
            contacts_at_fault,
            contacts_struck,
            contacts: self.contacts.clone(),
            min_clearance_m: self.min_clearance_m.is_finite().then_some(self.min_clearance_m),
            path_length_m: self.path_length_m,
            watchdog_stops_ms: Vec::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::{Motion, Obstacle, WorldObstacle};
    use nalgebra::Vector3;

    /// A run from the origin toward a far goal with `obstacle` alone in the world.
    fn simulation(obstacle: WorldObstacle) -> (Simulation, Kinematics) {
        let text =
            "name = 'contact'\ntimeout_s = 30.0\n[start]\nx = 0.0\ny = 0.0\n[goal]\nx = 5.0\ny = 5.0\n";
        let mut scenario = Scenario::parse(text, "test").unwrap();
        scenario.obstacles = vec![obstacle];
        let geometry = RobotGeometry::default();
        (Simulation::new(&scenario, geometry).unwrap(), Kinematics::new(geometry).unwrap())
    }

    /// A disc of radius 0.08 at (x, 0) walking to (to_x, 0) at `speed` after `delay_s`.
    fn walker(x: f64, to_x: f64, speed_m_s: f64, start_delay_s: f64) -> WorldObstacle {
        WorldObstacle {
            shape: Obstacle::Circle { x, y: 0.0, radius: 0.08 },
            reflectivity: 1.0,
            motion: Some(Motion {
                waypoints: vec![[to_x, 0.0]],
                speed_m_s,
                start_delay_s,
                ..Motion::walking()
            }),
        }
    }

    /// Advances under the body velocity `vx` (m/s along x) for at most `seconds`.
    fn drive(sim: &mut Simulation, k: &Kinematics, vx: f64, seconds: f64) -> Option<Outcome> {
        let command = k.inverse(&Vector3::new(vx, 0.0, 0.0), 0.0);
        (0..(seconds * 1000.0) as usize).find_map(|_| sim.advance(&command, 0.001))
    }

    #[test]
    fn driving_into_a_person_who_stands_still_is_a_contact_at_fault_and_ends_the_run() {
        // The person stands at x = 0.5 for a minute: the robot drives into it at 0.1 m/s.
        let (mut sim, k) = simulation(walker(0.5, -0.5, 0.2, 60.0));
        assert_eq!(drive(&mut sim, &k, 0.1, 10.0), Some(Outcome::Collision));
        let report = sim.report(Outcome::Collision);
        assert_eq!((report.collisions, report.contacts_at_fault, report.contacts_struck), (1, 1, 0));
        let [contact] = report.contacts[..] else { panic!("{report:?}") };
        assert!(contact.moving && contact.at_fault && (contact.toward_m_s - 0.1).abs() < 1e-3, "{contact:?}");
    }

    #[test]
    fn a_person_walking_into_a_robot_that_stands_or_moves_away_strikes_it_and_the_run_goes_on() {
        // Standing still: the person walks into it from x = 0.6 at 0.2 m/s.
        let (mut sim, k) = simulation(walker(0.6, -0.6, 0.2, 0.0));
        assert_eq!(drive(&mut sim, &k, 0.0, 4.0), None, "struck, not a collision");
        let report = sim.report(Outcome::Timeout);
        assert_eq!(
            (report.collisions, report.contacts_at_fault, report.contacts_struck),
            (0, 0, 1),
            "{report:?}"
        );
        let first = report.contacts[0];
        assert!(!first.at_fault && first.toward_m_s.abs() < 1e-9, "{first:?}");
        // It touched when its centre was 0.18 m from the robot's: 0.42 m walked at 0.2 m/s.
        let reach = 0.6 - (RobotGeometry::default().body_radius_m + 0.08);
        assert!((first.time_s - reach / 0.2).abs() < 0.002, "{first:?}");
        // It stepped back 5 cm clear (a quarter second) and waits there ...
        let clear = sim.world().clearance(&Point2::origin(), RobotGeometry::default().body_radius_m);
        assert!((clear - 0.05).abs() < 0.001, "{clear}");
        assert!(report.min_clearance_m.unwrap() > -0.001, "the overlap is one step's: {report:?}");
        // ... for 2 s, then walks on into the robot again: a second struck contact.
        assert_eq!(drive(&mut sim, &k, 0.0, 2.0), None);
        let report = sim.report(Outcome::Timeout);
        assert_eq!(report.contacts_struck, 2, "{report:?}");
        let second = report.contacts[1];
        assert!(second.time_s - first.time_s > 2.25, "it waited: {first:?} {second:?}");

        // Moving away, slower than the person catching up from behind: struck too.
        let (mut sim, k) = simulation(walker(-0.4, 2.0, 0.2, 0.0));
        assert_eq!(drive(&mut sim, &k, 0.05, 6.0), None);
        let report = sim.report(Outcome::Timeout);
        assert!(report.contacts_struck >= 1 && report.contacts_at_fault == 0, "{report:?}");
        assert!((report.contacts[0].toward_m_s + 0.05).abs() < 1e-3, "{:?}", report.contacts[0]);
    }

    #[test]
    fn any_touch_of_a_standing_obstacle_is_a_collision_however_slow() {
        let post = Obstacle::Circle { x: 0.2, y: 0.0, radius: 0.05 }.into();
        let (mut sim, k) = simulation(post);
        assert_eq!(drive(&mut sim, &k, 0.01, 30.0), Some(Outcome::Collision));
        let report = sim.report(Outcome::Collision);
        assert_eq!((report.collisions, report.contacts_at_fault, report.contacts_struck), (1, 0, 0));
        assert!(report.contacts[0].at_fault && !report.contacts[0].moving);
    }

    #[test]
    fn with_drifting_wheels_the_goal_is_judged_on_the_odometry_and_the_truth_reported_beside_it() {
        let (mut sim, k) = simulation(Obstacle::Circle { x: 3.0, y: 3.0, radius: 0.05 }.into());
        sim.robot =
            sim.robot.clone().with_drift(Drift { wheel_scale: [1.03; 3], wheel_slip: [0.0; 3], seed: 1 });
        drive(&mut sim, &k, 0.1, 5.0);
        let report = sim.report(Outcome::Timeout);
        let (believed, truth) = (sim.odometry(), sim.pose());
        assert!((truth.x - 1.03 * believed.x).abs() < 1e-9, "{believed:?} {truth:?}");
        assert_eq!((report.final_x, report.true_final_x), (believed.x, truth.x));
        assert!(report.true_final_error_m < report.final_error_m);
        assert_eq!(sim.measured_pose(), believed, "the robot publishes what it believes");
    }
}
