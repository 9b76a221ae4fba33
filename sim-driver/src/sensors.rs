//! The simulated IR hardware: a ray per sensor from its Table 4.1 frame, the "true" sensor
//! response interpolated from Table 4.2 (so the daemon's fitted Eq. 4.15 has realistic error),
//! seeded Gaussian noise in raw counts, and 12-bit quantisation; and the ways a sensor fails
//! ([`IrFault`]): dead, stuck, dropping out.
//!
//! The IPC contract has no per-sensor validity (`IrSample` carries six raw values and no flags,
//! docs/interface.md), so a missing reading is what the ADC gives with no return: the
//! far-range value, as a dead sensor reads.

use detour_core::frames::{Pose, SENSOR_ANGLES_RAD, SENSOR_COUNT, SensorFrames};
use detour_core::ir_calibration::{CalibrationPoint, RAW_MAX, table_4_2};
use nalgebra::Vector2;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::world::World;

/// The true response of the IR sensor: raw counts as a function of distance.
#[derive(Debug, Clone)]
pub struct IrResponse {
    /// Table 4.2 sorted by distance.
    table: Vec<CalibrationPoint>,
}

impl Default for IrResponse {
    fn default() -> Self {
        let mut table = table_4_2();
        table.sort_by(|a, b| a.distance_m.total_cmp(&b.distance_m));
        Self { table }
    }
}

impl IrResponse {
    /// Raw counts at `distance_m`: log-linear interpolation between the rows of Table 4.2 (the
    /// response is close to exponential), held at the first row below 3 cm and at the last row
    /// (the far-range value) beyond 40 cm.
    pub fn raw(&self, distance_m: f64) -> f64 {
        let (first, last) = (self.table[0], self.table[self.table.len() - 1]);
        if distance_m <= first.distance_m {
            return first.raw;
        }
        if distance_m >= last.distance_m {
            return last.raw;
        }
        let upper =
            self.table.iter().position(|p| p.distance_m >= distance_m).expect("inside the table span");
        let (a, b) = (self.table[upper - 1], self.table[upper]);
        let t = (distance_m - a.distance_m) / (b.distance_m - a.distance_m);
        (a.raw.ln() + t * (b.raw.ln() - a.raw.ln())).exp()
    }

    /// The far-range value: what a sensor reads with nothing in range, raw counts.
    pub fn far_raw(&self) -> f64 {
        self.table[self.table.len() - 1].raw
    }

    /// The distance beyond which every reading is the far-range value.
    pub fn max_range_m(&self) -> f64 {
        self.table[self.table.len() - 1].distance_m
    }
}

/// Rays cast across each sensor's beam; the reading is the nearest hit.
pub const BEAM_RAYS: usize = 7;

/// `[[sensors.faults]]`: one sensor's failure, from `from_s` on (default 0, the start).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum IrFault {
    /// The sensor sees nothing: it reads the far-range value (with the scenario's noise).
    Dead {
        sensor: usize,
        #[serde(default)]
        from_s: f64,
    },
    /// The sensor reads `raw` counts, exactly, whatever is in front of it.
    Stuck {
        sensor: usize,
        raw: u16,
        #[serde(default)]
        from_s: f64,
    },
    /// Bursts of missing readings: they start at random, `rate_hz` a second on average (a
    /// Poisson process), each lasting a time drawn uniformly from `burst_s`; a missing reading
    /// is the far-range value (with the scenario's noise).
    Dropout {
        sensor: usize,
        rate_hz: f64,
        burst_s: [f64; 2],
        #[serde(default)]
        from_s: f64,
    },
}

impl IrFault {
    /// The sensor that fails.
    pub fn sensor(&self) -> usize {
        match *self {
            IrFault::Dead { sensor, .. }
            | IrFault::Stuck { sensor, .. }
            | IrFault::Dropout { sensor, .. } => sensor,
        }
    }

    /// When it starts failing, s.
    pub fn from_s(&self) -> f64 {
        match *self {
            IrFault::Dead { from_s, .. }
            | IrFault::Stuck { from_s, .. }
            | IrFault::Dropout { from_s, .. } => from_s,
        }
    }

    /// The kind's name, as in the file.
    pub fn kind(&self) -> &'static str {
        match self {
            IrFault::Dead { .. } => "dead",
            IrFault::Stuck { .. } => "stuck",
            IrFault::Dropout { .. } => "dropout",
        }
    }

    /// The first key (below this `[[sensors.faults]]` entry) whose value makes no sense, and why.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        if self.sensor() >= SENSOR_COUNT {
            return Err(("sensor", format!("must be 0 to {}, got {}", SENSOR_COUNT - 1, self.sensor())));
        }
        if !(self.from_s() >= 0.0 && self.from_s().is_finite()) {
            return Err(("from_s", format!("must be zero or positive, got {}", self.from_s())));
        }
        match *self {
            IrFault::Stuck { raw, .. } if raw > RAW_MAX => {
                Err(("raw", format!("must be at most {RAW_MAX} (12 bits), got {raw}")))
            }
            IrFault::Dropout { rate_hz, .. } if !(rate_hz > 0.0 && rate_hz.is_finite()) => {
                Err(("rate_hz", format!("must be positive, got {rate_hz}")))
            }
            IrFault::Dropout { burst_s: [lo, hi], .. } if !(lo > 0.0 && lo <= hi && hi.is_finite()) => {
                Err(("burst_s", format!("must be [low, high] with 0 < low <= high, got [{lo}, {hi}]")))
            }
            _ => Ok(()),
        }
    }
}

/// The six IR sensors of one robot, with their own noise source.
///
/// Each sensor sees a cone, not a line: an IR emitter's spot and the detector's field of view
/// have a width, and a sensor reports the nearest surface inside it. The cone is sampled by
/// [`BEAM_RAYS`] rays spread evenly over ±`beam_half_angle_rad` around the sensor's x axis;
/// a half-angle of 0 is a single ray.
#[derive(Debug, Clone)]
pub struct IrSensors {
    frames: SensorFrames,
    beam_half_angle_rad: f64,
    response: IrResponse,
    noise: Option<Normal<f64>>,
    rng: StdRng,
    faults: Vec<IrFault>,
    /// Draws the dropout bursts (its own stream: faults leave the noise as it was).
    fault_rng: StdRng,
    /// Per fault: the end of its current dropout burst, s.
    burst_until_s: Vec<f64>,
    /// When the previous reading was taken, s.
    last_read_s: Option<f64>,
}

impl IrSensors {
    pub fn new(ring_radius_m: f64, beam_half_angle_rad: f64, noise_raw: f64, seed: u64) -> Self {
        Self {
            frames: SensorFrames::new(ring_radius_m),
            beam_half_angle_rad,
            response: IrResponse::default(),
            noise: (noise_raw > 0.0).then(|| Normal::new(0.0, noise_raw).expect("validated noise")),
            rng: StdRng::seed_from_u64(seed),
            faults: Vec::new(),
            fault_rng: StdRng::seed_from_u64(seed ^ 0xfa17_5eed),
            burst_until_s: Vec::new(),
            last_read_s: None,
        }
    }

    /// The same sensors failing as `faults` say (validated).
    pub fn with_faults(mut self, faults: &[IrFault]) -> Self {
        self.burst_until_s = vec![f64::NEG_INFINITY; faults.len()];
        self.faults = faults.to_vec();
        self
    }

    /// True distance along each sensor's ray to the nearest obstacle, capped at twice the
    /// sensor's range (beyond that nothing changes the reading).
    pub fn true_distances(&self, world: &World, pose: &Pose) -> [f64; SENSOR_COUNT] {
        let cap = 2.0 * self.response.max_range_m();
        std::array::from_fn(|i| {
            let origin = pose.isometry() * nalgebra::Point2::from(self.frames.origin(i).coords);
            let axis = pose.theta + SENSOR_ANGLES_RAD[i];
            (0..BEAM_RAYS)
                .map(|k| {
                    let spread =
                        if BEAM_RAYS > 1 { 2.0 * k as f64 / (BEAM_RAYS - 1) as f64 - 1.0 } else { 0.0 };
                    let angle = axis + spread * self.beam_half_angle_rad;
                    world.ray_cast(&origin, &Vector2::new(angle.cos(), angle.sin()), cap).unwrap_or(cap)
                })
                .fold(cap, f64::min)
        })
    }

    /// One reading of all six sensors at `time_s`: raw 12-bit counts, each failed sensor's as
    /// its fault says.
    pub fn read(&mut self, world: &World, pose: &Pose, time_s: f64) -> [u16; SENSOR_COUNT] {
        let mut raw = self.true_distances(world, pose).map(|d| self.response.raw(d));
        let noise: [f64; SENSOR_COUNT] =
            std::array::from_fn(|_| self.noise.map_or(0.0, |n| n.sample(&mut self.rng)));
        let since_s = self.last_read_s.map_or(0.0, |last| time_s - last);
        self.last_read_s = Some(time_s);
        let mut stuck = [None; SENSOR_COUNT];
        for (k, fault) in self.faults.iter().enumerate() {
            if time_s < fault.from_s() {
                continue;
            }
            let i = fault.sensor();
            match *fault {
                IrFault::Dead { .. } => raw[i] = self.response.far_raw(),
                IrFault::Stuck { raw: value, .. } => stuck[i] = Some(value),
                IrFault::Dropout { rate_hz, burst_s: [lo, hi], .. } => {
                    let starts = self.fault_rng.random::<f64>() < 1.0 - (-rate_hz * since_s).exp();
                    if time_s >= self.burst_until_s[k] && starts {
                        let length = if hi > lo { self.fault_rng.random_range(lo..=hi) } else { lo };
                        self.burst_until_s[k] = time_s + length;
                    }
                    if time_s < self.burst_until_s[k] {
                        raw[i] = self.response.far_raw();
                    }
                }
            }
        }
        std::array::from_fn(|i| {
            stuck[i].unwrap_or_else(|| (raw[i] + noise[i]).round().clamp(0.0, f64::from(RAW_MAX)) as u16)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::Obstacle;

    #[test]
    fn response_reproduces_table_4_2_at_its_rows_and_holds_beyond() {
        let r = IrResponse::default();
        assert!((r.raw(0.10) - 1084.0).abs() < 1e-9);
        assert!((r.raw(0.40) - 76.0).abs() < 1e-9);
        assert_eq!(r.raw(1.5), 76.0);
        assert_eq!(r.raw(0.01), 3106.0);
        // Between 0.10 m (1084) and 0.15 m (662), geometric interpolation: √(1084·662) at 0.125.
        assert!((r.raw(0.125) - (1084.0f64 * 662.0).sqrt()).abs() < 1e-9);
    }

    #[test]
    fn a_sensor_sees_an_obstacle_on_its_axis() {
        // S_2 looks along +y_R from (0, R); a wall at y = 0.25 is 0.15 m from the sensor.
        let world = World::fixed(vec![Obstacle::Wall { x0: -1.0, y0: 0.25, x1: 1.0, y1: 0.25 }]);
        let sensors = IrSensors::new(0.1, 0.0, 0.0, 1);
        let d = sensors.true_distances(&world, &Pose::default());
        assert!((d[2] - 0.15).abs() < 1e-12, "{d:?}");
        assert_eq!(d[0], 0.8, "S_0 looks away from the wall");
    }

    #[test]
    fn a_wide_beam_sees_what_lies_beside_the_axis() {
        // A post 0.3 m ahead of S_2's origin, 0.05 m to the side of its axis (9.5°).
        let world = World::fixed(vec![Obstacle::Circle { x: 0.05, y: 0.4, radius: 0.01 }]);
        let narrow = IrSensors::new(0.1, 0.0, 0.0, 1).true_distances(&world, &Pose::default());
        let wide = IrSensors::new(0.1, 12f64.to_radians(), 0.0, 1).true_distances(&world, &Pose::default());
        assert_eq!(narrow[2], 0.8);
        assert!(wide[2] < 0.31, "{wide:?}");
    }

    #[test]
    fn noise_is_seeded_and_readings_stay_12_bit() {
        let world = World::fixed(vec![Obstacle::Circle { x: 0.2, y: 0.0, radius: 0.05 }]);
        let read = |seed| IrSensors::new(0.1, 0.0, 50.0, seed).read(&world, &Pose::default(), 0.0);
        assert_eq!(read(7), read(7));
        assert_ne!(read(7), read(8));
        let mut noisy = IrSensors::new(0.1, 0.0, 5000.0, 3);
        assert!(noisy.read(&world, &Pose::default(), 0.0).iter().all(|&r| r <= RAW_MAX));
    }

    /// Readings of a sensor ring 0.15 m from a wall on every side, 100 a second for `seconds`.
    fn readings(faults: &[IrFault], noise_raw: f64, seconds: f64) -> Vec<[u16; SENSOR_COUNT]> {
        let box_around = Obstacle::Box { x: 0.0, y: 0.0, width: 0.5, height: 0.5, angle: 0.0 };
        let walls: Vec<Obstacle> = box_around
            .corners()
            .iter()
            .zip(box_around.corners().iter().cycle().skip(1))
            .map(|(a, b)| Obstacle::Wall { x0: a.x, y0: a.y, x1: b.x, y1: b.y })
            .collect();
        let world = World::fixed(walls);
        let mut sensors = IrSensors::new(0.1, 0.0, noise_raw, 3).with_faults(faults);
        (0..(seconds * 100.0) as usize)
            .map(|k| sensors.read(&world, &Pose::default(), k as f64 * 0.01))
            .collect()
    }

    #[test]
    fn a_dead_sensor_reads_the_far_value_and_a_stuck_one_its_constant_from_their_start() {
        let faults =
            [IrFault::Dead { sensor: 1, from_s: 0.5 }, IrFault::Stuck { sensor: 4, raw: 1234, from_s: 0.0 }];
        let healthy = readings(&[], 0.0, 1.0);
        let failing = readings(&faults, 0.0, 1.0);
        let far = IrResponse::default().far_raw() as u16;
        assert!(healthy[0][1] > 200, "the wall is in range: {:?}", healthy[0]);
        for (k, (h, f)) in healthy.iter().zip(&failing).enumerate() {
            assert_eq!(f[1], if k < 50 { h[1] } else { far }, "reading {k}");
            assert_eq!(f[4], 1234);
            for i in [0, 2, 3, 5] {
                assert_eq!(f[i], h[i], "the other sensors read as before");
            }
        }
        // With noise: a stuck sensor stays exact, the others keep their very noise sequence.
        let (healthy, failing) = (readings(&[], 20.0, 1.0), readings(&faults, 20.0, 1.0));
        assert!(failing.iter().all(|r| r[4] == 1234));
        assert!(healthy.iter().zip(&failing).all(|(h, f)| h[0] == f[0] && h[5] == f[5]));
        assert!(
            failing[60..].iter().all(|r| (i32::from(r[1]) - i32::from(far)).abs() < 120),
            "dead reads noisy far"
        );
    }

    #[test]
    fn a_dropping_sensor_loses_bursts_of_readings_at_its_rate() {
        // One burst a second on average, each 0.1 s long: about a tenth of the readings lost.
        let dropout = IrFault::Dropout { sensor: 2, rate_hz: 1.0, burst_s: [0.1, 0.1], from_s: 0.0 };
        let healthy = readings(&[], 0.0, 1.0)[0][2];
        let far = IrResponse::default().far_raw() as u16;
        let failing = readings(std::slice::from_ref(&dropout), 0.0, 200.0);
        assert!(failing.iter().all(|r| r[2] == healthy || r[2] == far));
        let lost: Vec<bool> = failing.iter().map(|r| r[2] == far).collect();
        let fraction = lost.iter().filter(|l| **l).count() as f64 / lost.len() as f64;
        assert!((0.06..0.13).contains(&fraction), "{fraction}");
        // In bursts: every run of lost readings lasts 0.1 s (10 readings) or, back to back, more.
        let mut runs = Vec::new();
        let mut length = 0;
        for l in lost.iter().chain([&false]) {
            if *l {
                length += 1;
            } else if length > 0 {
                runs.push(length);
                length = 0;
            }
        }
        assert!(runs.len() > 100 && runs.iter().all(|&n| n >= 10), "{runs:?}");
        assert_eq!(
            readings(std::slice::from_ref(&dropout), 0.0, 20.0),
            readings(&[dropout], 0.0, 20.0),
            "seeded"
        );
    }

    #[test]
    fn a_dark_obstacle_reads_as_one_farther_away() {
        use crate::world::WorldObstacle;
        let post = Obstacle::Circle { x: 0.0, y: 0.35, radius: 0.1 };
        let read = |reflectivity| {
            let world = World::new(&[WorldObstacle { reflectivity, ..post.into() }]);
            IrSensors::new(0.1, 0.0, 0.0, 1).true_distances(&world, &Pose::default())[2]
        };
        // S_2 at (0, 0.1) looking along +y: the surface is 0.15 m away.
        assert!((read(1.0) - 0.15).abs() < 1e-12);
        assert!((read(0.25) - 0.30).abs() < 1e-12, "a quarter of the light: twice the distance");
        assert_eq!(read(0.01), 0.8, "a surface dark enough is not seen at all");
    }
}
