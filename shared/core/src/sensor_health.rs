//! Which IR sensors read what cannot be true: the guarded strategy's check of its own eyes.
//!
//! Beyond the handout, which trusts all six readings. A sensor found faulty is ignored by the
//! obstacle memory (its readings neither add nor clear points), the robot leads with a working
//! sensor, and the fault is reported in the diagnostics (and so in `status`). It is trusted again
//! as soon as its readings allow: a stuck sensor's reading changes, a dead one reports a surface.
//!
//! - **Stuck**: the same reading of a surface (below `max_hit_distance_m`), bit for bit, for
//!   [`STUCK_AFTER_S`], while the robot turned through [`STUCK_TURN_RAD`] or travelled
//!   [`STUCK_TRAVEL_M`]. Readings come from a 12-bit converter, so a real surface can keep one
//!   raw value while the robot stands still, not while it turns or drives past. Open space can
//!   keep one raw value whatever the robot does (the far end of Table 4.2 is flat).
//! - **Dead**: a sensor that reads open space (at or beyond `max_hit_distance_m`) through a
//!   surface another sensor saw moments ago, in the core of its cone, on [`DEAD_AFTER`] cycles
//!   without reporting a surface itself in between. A dead sensor reads as open space does: the
//!   readings tell it only once a working sensor has seen what lies in the dead one's cone.
//!
//! What cannot be told: a sensor stuck beyond the stored range reads as open space; a
//! sensor stuck at the distance of a surface the robot circles about, the sensor pointing at its
//! centre, reads as that surface; a dead sensor facing only what no other sensor has seen reads
//! as open space. A run's first [`STUCK_AFTER_S`] trusts every sensor.

use std::f64::consts::FRAC_PI_3;
use std::fmt;

use crate::avoidance::Distances;
use crate::frames::{Pose, SENSOR_COUNT, wrap_angle};

/// A stuck reading must stay unchanged this long, seconds.
pub const STUCK_AFTER_S: f64 = 0.5;
/// … while the robot turns through this much, radians (the guarded strategy's sway turns it
/// through 60° every 0.6 s as it translates) …
pub const STUCK_TURN_RAD: f64 = FRAC_PI_3;
/// … or travels this far, metres.
pub const STUCK_TRAVEL_M: f64 = 0.15;
/// A sensor is dead after reading open space through a fresh surface on this many cycles.
pub const DEAD_AFTER: u32 = 5;

/// A set of sensors, one bit each (bit i: S_i).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SensorSet(u8);

impl SensorSet {
    pub const EMPTY: SensorSet = SensorSet(0);

    /// The set of the sensors whose bits `bits` holds (bits above S_5 dropped).
    pub fn from_bits(bits: u8) -> Self {
        Self(bits & ((1 << SENSOR_COUNT) - 1))
    }

    pub fn bits(self) -> u8 {
        self.0
    }

    pub fn contains(self, sensor: usize) -> bool {
        sensor < SENSOR_COUNT && self.0 & (1 << sensor) != 0
    }

    pub fn with(self, sensor: usize) -> Self {
        Self::from_bits(self.0 | 1 << sensor)
    }

    pub fn union(self, other: SensorSet) -> Self {
        Self(self.0 | other.0)
    }

    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// The sensors in the set, S_0 first.
    pub fn iter(self) -> impl Iterator<Item = usize> {
        (0..SENSOR_COUNT).filter(move |&i| self.contains(i))
    }
}

/// The sensors found faulty this cycle, by kind (a sensor is in one set at most).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SensorFaults {
    pub dead: SensorSet,
    pub stuck: SensorSet,
}

impl SensorFaults {
    /// Every faulty sensor: the ones whose readings are ignored.
    pub fn any(&self) -> SensorSet {
        self.dead.union(self.stuck)
    }
}

/// `S2 dead, S4 stuck`, or `all working`.
impl fmt::Display for SensorFaults {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.any().is_empty() {
            return f.write_str("all working");
        }
        let named = |set: SensorSet, kind: &'static str| set.iter().map(move |i| (i, kind));
        let mut faults: Vec<_> = named(self.dead, "dead").chain(named(self.stuck, "stuck")).collect();
        faults.sort_unstable();
        for (k, (i, kind)) in faults.into_iter().enumerate() {
            write!(f, "{}S{i} {kind}", if k > 0 { ", " } else { "" })?;
        }
        Ok(())
    }
}

/// What the check remembers of one sensor.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct SensorTrack {
    /// The previous reading, metres (`None` before the first).
    last: Option<f64>,
    /// Cycles the reading has stayed as it is.
    unchanged_cycles: u64,
    /// Rotation and travel of the robot since the reading last changed, radians and metres.
    turned_rad: f64,
    travelled_m: f64,
    /// Cycles it read open space through a fresh surface since its last own surface, counted
    /// anew after [`STUCK_AFTER_S`] without one: a working sensor contradicts only now and then
    /// (the surface another saw has moved, or stood at the edge of a cone).
    contradictions: u32,
    /// Cycles since it last did.
    quiet_cycles: u64,
}

/// The check's state, kept from cycle to cycle (in the controller state).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SensorHealth {
    tracks: [SensorTrack; SENSOR_COUNT],
    /// The pose at the previous cycle.
    last_pose: Option<Pose>,
    faults: SensorFaults,
}

/// What the check needs of the configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HealthLimits {
    /// Readings below this claim a surface (`avoidance.memory.max_hit_distance_m`), metres.
    pub surface_below_m: f64,
    /// [`STUCK_AFTER_S`] in cycles of the loop, rounded up.
    pub stuck_after_cycles: u64,
}

impl HealthLimits {
    pub fn new(max_hit_distance_m: f64, cycle_period_s: f64) -> Self {
        Self {
            surface_below_m: max_hit_distance_m,
            stuck_after_cycles: (STUCK_AFTER_S / cycle_period_s).ceil() as u64,
        }
    }
}

impl SensorHealth {
    /// The faults as of the last cycle.
    pub fn faults(&self) -> SensorFaults {
        self.faults
    }

    /// Before the memory sees this cycle's `distances` from `pose`: which sensors are stuck
    /// (dead is decided by [`contradicted`](Self::contradicted), after), and which are dead no
    /// more because they report a surface.
    pub fn check_readings(
        &mut self,
        distances: &Distances,
        pose: &Pose,
        limits: &HealthLimits,
    ) -> SensorFaults {
        let (turned, travelled) = self.last_pose.map_or((0.0, 0.0), |last| {
            (wrap_angle(pose.theta - last.theta).abs(), (pose.position() - last.position()).norm())
        });
        self.last_pose = Some(*pose);
        let mut faults = SensorFaults { dead: self.faults.dead, stuck: SensorSet::EMPTY };
        for (i, (track, &d)) in self.tracks.iter_mut().zip(distances).enumerate() {
            if track.last.is_some_and(|last| last.to_bits() == d.to_bits()) {
                track.unchanged_cycles += 1;
                track.turned_rad += turned;
                track.travelled_m += travelled;
            } else {
                *track = SensorTrack {
                    last: Some(d),
                    contradictions: track.contradictions,
                    quiet_cycles: track.quiet_cycles,
                    ..Default::default()
                };
            }
            let surface = d < limits.surface_below_m;
            let moved = track.turned_rad >= STUCK_TURN_RAD || track.travelled_m >= STUCK_TRAVEL_M;
            if surface && moved && track.unchanged_cycles >= limits.stuck_after_cycles {
                faults.stuck = faults.stuck.with(i);
            } else if surface {
                track.contradictions = 0;
                faults.dead = SensorSet::from_bits(faults.dead.bits() & !(1 << i));
            }
        }
        faults.dead = SensorSet::from_bits(faults.dead.bits() & !faults.stuck.bits());
        self.faults = faults;
        faults
    }

    /// After the memory's sweep: the sensors in `contradicting` read open space through a fresh
    /// surface this cycle; each that has done so on [`DEAD_AFTER`] cycles is dead.
    pub fn contradicted(&mut self, contradicting: SensorSet, limits: &HealthLimits) -> SensorFaults {
        for (i, track) in self.tracks.iter_mut().enumerate() {
            if !contradicting.contains(i) || self.faults.stuck.contains(i) {
                track.quiet_cycles = track.quiet_cycles.saturating_add(1);
                if track.quiet_cycles > limits.stuck_after_cycles {
                    track.contradictions = 0;
                }
                continue;
            }
            track.quiet_cycles = 0;
            track.contradictions = track.contradictions.saturating_add(1);
            if track.contradictions >= DEAD_AFTER {
                self.faults.dead = self.faults.dead.with(i);
            }
        }
        self.faults
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LIMITS: HealthLimits = HealthLimits { surface_below_m: 0.30, stuck_after_cycles: 50 };

    /// Runs `cycles` cycles reading `reading(k)` from the pose `pose(k)`; returns the faults.
    fn run(
        health: &mut SensorHealth,
        cycles: usize,
        reading: impl Fn(usize) -> Distances,
        pose: impl Fn(usize) -> Pose,
    ) -> SensorFaults {
        let mut faults = SensorFaults::default();
        for k in 0..cycles {
            faults = health.check_readings(&reading(k), &pose(k), &LIMITS);
        }
        faults
    }

    fn turning(k: usize) -> Pose {
        Pose::new(0.0, 0.0, 0.02 * k as f64)
    }

    #[test]
    fn a_surface_read_unchanged_while_the_robot_turns_is_stuck_and_trusted_again_once_it_changes() {
        let mut health = SensorHealth::default();
        let stuck = |_| [0.4, 0.4, 0.12, 0.4, 0.4, 0.4];
        assert_eq!(run(&mut health, 50, stuck, turning).stuck, SensorSet::EMPTY, "not yet 0.5 s");
        assert_eq!(run(&mut health, 2, stuck, turning).stuck, SensorSet::EMPTY.with(2));
        let changed = |_| [0.4, 0.4, 0.121, 0.4, 0.4, 0.4];
        assert_eq!(run(&mut health, 1, changed, turning).stuck, SensorSet::EMPTY);
    }

    #[test]
    fn an_unchanged_surface_is_not_stuck_while_the_robot_stands_still_or_reads_open_space() {
        let mut health = SensorHealth::default();
        let still = |_| Pose::new(0.3, 0.1, 1.0);
        assert_eq!(run(&mut health, 500, |_| [0.12; SENSOR_COUNT], still).any(), SensorSet::EMPTY);
        let open = |_| [0.40; SENSOR_COUNT];
        assert_eq!(run(&mut health, 500, open, turning).any(), SensorSet::EMPTY);
        let beyond_the_stored_range = |_| [0.3889; SENSOR_COUNT];
        assert_eq!(run(&mut health, 500, beyond_the_stored_range, turning).any(), SensorSet::EMPTY);
        let driving = |k: usize| Pose::new(0.003 * k as f64, 0.0, 0.0);
        assert_eq!(run(&mut health, 60, |_| [0.12; SENSOR_COUNT], driving).stuck.bits(), 0b11_1111);
    }

    #[test]
    fn open_space_through_fresh_surfaces_makes_a_sensor_dead_until_it_reports_a_surface() {
        let mut health = SensorHealth::default();
        let open = [0.40; SENSOR_COUNT];
        for k in 1..=DEAD_AFTER {
            health.check_readings(&open, &turning(k as usize), &LIMITS);
            let faults = health.contradicted(SensorSet::EMPTY.with(4), &LIMITS);
            assert_eq!(faults.dead.contains(4), k == DEAD_AFTER, "cycle {k}");
        }
        let mut sees = open;
        sees[4] = 0.2;
        assert_eq!(health.check_readings(&sees, &turning(9), &LIMITS).dead, SensorSet::EMPTY);
        assert_eq!(
            health.contradicted(SensorSet::EMPTY.with(4), &LIMITS).dead,
            SensorSet::EMPTY,
            "counted anew"
        );
    }

    #[test]
    fn contradictions_now_and_then_do_not_make_a_sensor_dead() {
        let mut health = SensorHealth::default();
        // DEAD_AFTER − 1 contradictions, then just over STUCK_AFTER_S of none, again and again.
        let period = DEAD_AFTER as u64 - 1 + LIMITS.stuck_after_cycles + 1;
        for k in 0..10 * period {
            health.check_readings(&[0.40; SENSOR_COUNT], &turning(k as usize), &LIMITS);
            let now = k % period < DEAD_AFTER as u64 - 1;
            let contradicting = if now { SensorSet::EMPTY.with(1) } else { SensorSet::EMPTY };
            assert_eq!(health.contradicted(contradicting, &LIMITS).dead, SensorSet::EMPTY, "cycle {k}");
        }
    }

    #[test]
    fn faults_are_named_sensor_by_sensor() {
        let faults = SensorFaults { dead: SensorSet::from_bits(0b10_0100), stuck: SensorSet::EMPTY.with(3) };
        assert_eq!(faults.to_string(), "S2 dead, S3 stuck, S5 dead");
        assert_eq!(SensorFaults::default().to_string(), "all working");
    }

    #[test]
    fn a_set_holds_only_the_six_sensors() {
        assert_eq!(SensorSet::from_bits(0xff).bits(), 0b11_1111);
        assert!(!SensorSet::from_bits(0xff).contains(6));
        assert!(SensorSet::EMPTY.with(5).contains(5));
    }
}
