//! Which goals from the network reach a robot: pure decisions, so they are tested without a
//! network. A goal is forwarded only when the robot's `allow_goals` is set, its bytes are a
//! `detour::Goal::v1`, its coordinates are finite and within `max_goal_distance_m`; anything
//! else is refused, counted and logged, never forwarded. Before any of that, [`GoalRate`]
//! admits at most `max_goals_per_second` goals a second, so a flood costs the robot nothing.

use detour_interface::messages::Goal;
use detour_interface::remote::{WireError, decode};
use detour_interface::validation::{Rejection, check_goal};

/// Why a goal from the network was not forwarded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Refusal {
    #[error(
        "goals from the network are not allowed for robot {robot:?}: set `allow_goals = true` in its [[robot]] section of the bridge's config to allow them"
    )]
    NotAllowed { robot: String },
    #[error("not a goal: {0}")]
    Malformed(#[from] WireError),
    #[error("invalid goal: {0}")]
    Invalid(Rejection),
    #[error("goal ({x}, {y}) is {distance:.1} m from the origin, beyond max_goal_distance_m = {limit} m")]
    TooFar { x: f64, y: f64, distance: f64, limit: f64 },
    #[error(
        "robot {robot:?} takes at most {per_second} goals a second from the network (max_goals_per_second): send it again later"
    )]
    RateLimited { robot: String, per_second: f64 },
}

/// At most one goal every `1 / per_second` seconds for one robot. Pure: the caller passes
/// the time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GoalRate {
    interval_ns: u64,
    /// When the next goal may pass.
    next_ns: u64,
}

impl GoalRate {
    /// `per_second` is validated by the configuration (0.01 to 100).
    pub fn new(per_second: f64) -> Self {
        Self { interval_ns: (1e9 / per_second).round() as u64, next_ns: 0 }
    }

    /// Goals a second.
    pub fn per_second(&self) -> f64 {
        1e9 / self.interval_ns as f64
    }

    /// Whether a goal may pass at `now_ns`; if it may, the next waits an interval.
    pub fn admit(&mut self, now_ns: u64) -> bool {
        if now_ns < self.next_ns {
            return false;
        }
        self.next_ns = now_ns.saturating_add(self.interval_ns);
        true
    }
}

/// The gate of one robot.
#[derive(Debug, Clone, PartialEq)]
pub struct GoalGate {
    pub robot: String,
    pub allowed: bool,
    pub max_distance_m: f64,
}

impl GoalGate {
    /// The goal to forward, or why not. The sender's `seq` and `timestamp_ns` come from another
    /// host's clock, so the result carries this host's: `now_ns` for both, which increases from
    /// one goal to the next as the daemon's sequence check requires (as `detourctl goal` does).
    pub fn admit(&self, bytes: &[u8], tag: Option<&str>, now_ns: u64) -> Result<Goal, Refusal> {
        if !self.allowed {
            return Err(Refusal::NotAllowed { robot: self.robot.clone() });
        }
        let goal = decode::<Goal>(bytes, tag)?;
        check_goal(&goal).map_err(Refusal::Invalid)?;
        let distance = goal.x.hypot(goal.y);
        if distance > self.max_distance_m {
            return Err(Refusal::TooFar { x: goal.x, y: goal.y, distance, limit: self.max_distance_m });
        }
        Ok(Goal { seq: now_ns, timestamp_ns: now_ns, ..goal })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use detour_interface::remote::encode;

    fn gate(allowed: bool) -> GoalGate {
        GoalGate { robot: "alpha".into(), allowed, max_distance_m: 20.0 }
    }

    fn bytes(x: f64, y: f64) -> Vec<u8> {
        encode(&Goal { seq: 9, timestamp_ns: 1, x, y }).to_vec()
    }

    #[test]
    fn the_rate_passes_one_goal_an_interval_however_many_come() {
        let mut rate = GoalRate::new(4.0); // one every 250 ms
        let passed = (0..10_000u64).filter(|i| rate.admit(i * 100_000)).count(); // 1 s, every 0.1 ms
        assert_eq!(passed, 4);
        assert!(rate.admit(1_000_000_000), "the next interval is open");
    }

    #[test]
    fn a_goal_is_refused_when_the_robot_does_not_allow_goals() {
        let refusal = gate(false).admit(&bytes(0.5, 0.5), None, 100).unwrap_err();
        assert_eq!(refusal, Refusal::NotAllowed { robot: "alpha".into() });
        assert!(refusal.to_string().contains("allow_goals = true"));
    }

    #[test]
    fn an_allowed_goal_is_forwarded_with_this_hosts_sequence_and_time() {
        let goal = gate(true).admit(&bytes(0.5, -0.2), Some("detour::Goal::v1"), 100).unwrap();
        assert_eq!(goal, Goal { seq: 100, timestamp_ns: 100, x: 0.5, y: -0.2 });
    }

    #[test]
    fn non_finite_far_or_malformed_goals_are_refused_even_when_allowed() {
        assert_eq!(
            gate(true).admit(&bytes(f64::NAN, 0.0), None, 1),
            Err(Refusal::Invalid(Rejection::NonFinite))
        );
        assert!(matches!(gate(true).admit(&bytes(100.0, 0.0), None, 1), Err(Refusal::TooFar { .. })));
        assert!(matches!(
            gate(true).admit(&bytes(1e6, 0.0), None, 1),
            Err(Refusal::Invalid(Rejection::OutOfRange { .. }))
        ));
        assert!(matches!(gate(true).admit(&[0; 5], None, 1), Err(Refusal::Malformed(_))));
        assert!(matches!(
            gate(true).admit(&bytes(0.1, 0.1), Some("detour::PoseSample::v1"), 1),
            Err(Refusal::Malformed(WireError::Encoding { .. }))
        ));
    }
}
