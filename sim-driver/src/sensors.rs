//! The simulated IR hardware: a ray per sensor from its Table 4.1 frame, the "true" sensor
//! response interpolated from Table 4.2 (so the daemon's fitted Eq. 4.15 has realistic error),
//! seeded Gaussian noise in raw counts, and 12-bit quantisation.

use detour_core::frames::{Pose, SENSOR_ANGLES_RAD, SENSOR_COUNT, SensorFrames};
use detour_core::ir_calibration::{CalibrationPoint, RAW_MAX, table_4_2};
use nalgebra::Vector2;
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, Normal};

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

    /// The distance beyond which every reading is the far-range value.
    pub fn max_range_m(&self) -> f64 {
        self.table[self.table.len() - 1].distance_m
    }
}

/// Rays cast across each sensor's beam; the reading is the nearest hit.
pub const BEAM_RAYS: usize = 7;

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
}

impl IrSensors {
    pub fn new(ring_radius_m: f64, beam_half_angle_rad: f64, noise_raw: f64, seed: u64) -> Self {
        Self {
            frames: SensorFrames::new(ring_radius_m),
            beam_half_angle_rad,
            response: IrResponse::default(),
            noise: (noise_raw > 0.0).then(|| Normal::new(0.0, noise_raw).expect("validated noise")),
            rng: StdRng::seed_from_u64(seed),
        }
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

    /// One reading of all six sensors: raw 12-bit counts.
    pub fn read(&mut self, world: &World, pose: &Pose) -> [u16; SENSOR_COUNT] {
        self.true_distances(world, pose).map(|d| {
            let noise = self.noise.map_or(0.0, |n| n.sample(&mut self.rng));
            (self.response.raw(d) + noise).round().clamp(0.0, f64::from(RAW_MAX)) as u16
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
        let world = World { obstacles: vec![Obstacle::Wall { x0: -1.0, y0: 0.25, x1: 1.0, y1: 0.25 }] };
        let sensors = IrSensors::new(0.1, 0.0, 0.0, 1);
        let d = sensors.true_distances(&world, &Pose::default());
        assert!((d[2] - 0.15).abs() < 1e-12, "{d:?}");
        assert_eq!(d[0], 0.8, "S_0 looks away from the wall");
    }

    #[test]
    fn a_wide_beam_sees_what_lies_beside_the_axis() {
        // A post 0.3 m ahead of S_2's origin, 0.05 m to the side of its axis (9.5°).
        let world = World { obstacles: vec![Obstacle::Circle { x: 0.05, y: 0.4, radius: 0.01 }] };
        let narrow = IrSensors::new(0.1, 0.0, 0.0, 1).true_distances(&world, &Pose::default());
        let wide = IrSensors::new(0.1, 12f64.to_radians(), 0.0, 1).true_distances(&world, &Pose::default());
        assert_eq!(narrow[2], 0.8);
        assert!(wide[2] < 0.31, "{wide:?}");
    }

    #[test]
    fn noise_is_seeded_and_readings_stay_12_bit() {
        let world = World { obstacles: vec![Obstacle::Circle { x: 0.2, y: 0.0, radius: 0.05 }] };
        let read = |seed| IrSensors::new(0.1, 0.0, 50.0, seed).read(&world, &Pose::default());
        assert_eq!(read(7), read(7));
        assert_ne!(read(7), read(8));
        let mut noisy = IrSensors::new(0.1, 0.0, 5000.0, 3);
        assert!(noisy.read(&world, &Pose::default()).iter().all(|&r| r <= RAW_MAX));
    }
}
