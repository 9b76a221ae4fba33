//! Geometry of moving a disc among remembered points: how far the body can travel in a
//! direction, and the first free direction met while sweeping away from a boundary.
//!
//! Beyond the handout, whose temporary goal (Eq. 4.7–4.8) is a sum of free sensor directions:
//! a sum can point between two free beams at a blocked one, and it forgets the obstacle as soon
//! as the beams leave it. Here every candidate direction is checked against every remembered
//! point for the whole width of the body, the way Egerstedt's follow-wall behaviour (the
//! handout's reference \[1\]) keeps a boundary on one side.
//!
//! ```
//! use detour_core::boundary_following::{SWEEP_STEP_RAD, Side, Surroundings, SweepStep, free_distance};
//! use nalgebra::Vector2;
//! // A wall 0.2 m ahead, across the way.
//! let wall: Vec<_> = (-10..=10).map(|i| Vector2::new(0.2, 0.02 * i as f64)).collect();
//! assert!((free_distance(&wall, &Vector2::x(), 0.1, 1.0) - 0.1).abs() < 1e-3);
//! // Sweeping left from straight ahead, the first direction free for 0.15 m.
//! let step = SweepStep::new(SWEEP_STEP_RAD);
//! let angle = Surroundings::new(&wall)
//!     .first_free_direction(0.0, Side::Right, std::f64::consts::PI, 0.1, 0.15, &step)
//!     .unwrap();
//! assert!(angle > 0.5 && angle < 1.6, "{angle}");
//! ```

use std::cell::Cell;
use std::f64::consts::PI;

use nalgebra::{Rotation2, Vector2};

/// Which side of the robot the boundary is kept on.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Side {
    /// The boundary on the left: directions are swept clockwise, away from it.
    Left,
    /// The boundary on the right: directions are swept counter-clockwise.
    #[default]
    Right,
}

impl Side {
    /// +1 when sweeping counter-clockwise (boundary on the right), −1 otherwise.
    pub fn sweep_sign(self) -> f64 {
        match self {
            Side::Right => 1.0,
            Side::Left => -1.0,
        }
    }

    pub fn other(self) -> Side {
        match self {
            Side::Right => Side::Left,
            Side::Left => Side::Right,
        }
    }
}

/// Coarse step of the direction sweep, radians (15°); each step that finds a free direction is
/// refined by [`REFINEMENTS`] bisections, to under 2°.
pub const SWEEP_STEP_RAD: f64 = PI / 12.0;
/// Bisections of the step that crossed from blocked to free.
pub const REFINEMENTS: usize = 3;

/// A direction search's step, with its rotations either way computed once: a sine and cosine
/// cost ten times a rotation's products, and the searches turn by the same few steps every
/// cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SweepStep {
    angle_rad: f64,
    /// By +angle, for a boundary on the right, and by −angle.
    turns: [Rotation2<f64>; 2],
}

impl SweepStep {
    pub fn new(angle_rad: f64) -> Self {
        Self { angle_rad, turns: [Rotation2::new(angle_rad), Rotation2::new(-angle_rad)] }
    }

    /// The turn away from the boundary on `side`.
    fn turn(&self, side: Side) -> &Rotation2<f64> {
        match side {
            Side::Right => &self.turns[0],
            Side::Left => &self.turns[1],
        }
    }
}

/// How far a disc of radius `half_width_m` can move from the origin along the unit `direction`
/// before it touches one of `offsets` (points relative to its centre), capped at `horizon_m`.
/// Zero if it already overlaps a point ahead of it.
pub fn free_distance(
    offsets: &[Vector2<f64>],
    direction: &Vector2<f64>,
    half_width_m: f64,
    horizon_m: f64,
) -> f64 {
    let mut free = horizon_m;
    for q in offsets {
        let along = q.dot(direction);
        let lateral = q.perp(direction);
        let inside = half_width_m * half_width_m - lateral * lateral;
        if along > 0.0 && inside > 0.0 {
            free = free.min((along - inside.sqrt()).max(0.0));
        }
    }
    free
}

/// Whether a disc of radius `half_width_m` can move at all from the origin along the unit
/// `direction`: `free_distance(..) > 0`, told from `nearest` (the nearest of `offsets`) alone
/// whenever that point lies outside the disc, which it does unless the body already overlaps a
/// remembered point.
///
/// Only a point inside the disc can stop it at once (along ≤ √(w² − lateral²) means
/// along² + lateral² ≤ w²); the relative margin of 1e-9 is far above the rounding of the
/// squares, so the answer is the same as the pass's, bit for bit.
pub fn moves_at_all(
    offsets: &[Vector2<f64>],
    nearest: Option<Vector2<f64>>,
    direction: &Vector2<f64>,
    half_width_m: f64,
) -> bool {
    let outside = |q: Vector2<f64>| q.norm_squared() > half_width_m * half_width_m * (1.0 + 1e-9);
    nearest.is_none_or(outside) || free_distance(offsets, direction, half_width_m, f64::INFINITY) > 0.0
}

/// The index of a point that keeps the disc from moving `needed_m` along `direction`, looking
/// from point `first` on (and then at those before it); `None` if the way is free, i.e. if
/// `free_distance(..) >= needed_m`, found without the minimum over every point.
///
/// The direction search asks this a few dozen times a cycle, and the directions it tries one
/// after another are mostly blocked by the same point or by one stored near it (a surface's
/// points sit together in the memory): starting from the previous blocker, it answers at once
/// where a scan from the first point could pass a whole wall behind the robot before reaching
/// the post ahead. Where the scan starts decides which blocker is returned and what it costs,
/// never whether the way is free.
fn blocker(
    offsets: &[Vector2<f64>],
    direction: &Vector2<f64>,
    half_width_m: f64,
    needed_m: f64,
    first: usize,
) -> Option<usize> {
    let w2 = half_width_m * half_width_m;
    let blocks = |q: &Vector2<f64>| {
        let along = q.dot(direction);
        let lateral = q.perp(direction);
        let inside = w2 - lateral * lateral;
        // A distance that is not a number is never met: the point blocks.
        along > 0.0 && inside > 0.0 && ((along - inside.sqrt()).max(0.0) < needed_m || needed_m.is_nan())
    };
    let first = first.min(offsets.len());
    let (before, from) = offsets.split_at(first);
    from.iter().position(blocks).map(|i| first + i).or_else(|| before.iter().position(blocks))
}

fn unit(angle: f64) -> Vector2<f64> {
    Vector2::new(angle.cos(), angle.sin())
}

/// The remembered points a cycle's direction searches look among (offsets from the robot's
/// centre), and what the searches share: most of them start from the same direction (the
/// goal's), blocked by the same point, so each search starts from where the previous one found
/// its start blocked, with the unit vector it computed for it. Neither changes what a search
/// finds, only what it costs.
#[derive(Debug)]
pub struct Surroundings<'a> {
    offsets: &'a [Vector2<f64>],
    /// The index of the point that blocked the last search's start direction.
    start_blocker: Cell<usize>,
    /// The last search's start direction, radians, and its unit vector.
    start: Cell<Option<(f64, Vector2<f64>)>>,
}

impl<'a> Surroundings<'a> {
    pub fn new(offsets: &'a [Vector2<f64>]) -> Self {
        Self { offsets, start_blocker: Cell::new(0), start: Cell::new(None) }
    }

    /// Sweeps from `start_rad` away from the boundary on `side` (counter-clockwise for a
    /// boundary on the right) through at most `max_sweep_rad` in steps of `step`, and returns
    /// the first direction along which the body, widened to `half_width_m`, can travel
    /// `needed_m`. `None` if every direction swept is blocked. [`SWEEP_STEP_RAD`] (15°) suits a
    /// boundary; a way barely wider than the body is free over a few degrees only, which needs
    /// finer steps.
    pub fn first_free_direction(
        &self,
        start_rad: f64,
        side: Side,
        max_sweep_rad: f64,
        half_width_m: f64,
        needed_m: f64,
        step: &SweepStep,
    ) -> Option<f64> {
        let start = self.start_direction(start_rad);
        let Some(start_blocker) =
            blocker(self.offsets, &start, half_width_m, needed_m, self.start_blocker.get())
        else {
            return Some(start_rad);
        };
        self.start_blocker.set(start_blocker);
        let mut probe = Probe { offsets: self.offsets, half_width_m, needed_m, last_blocker: start_blocker };
        let (blocked, free) = probe.coarse_sweep(start, start_rad, side, max_sweep_rad, step)?;
        Some(start_rad + side.sweep_sign() * probe.refine(start_rad, side, blocked, free))
    }

    /// The unit vector of `start_rad`, computed once for the searches that share a start.
    fn start_direction(&self, start_rad: f64) -> Vector2<f64> {
        match self.start.get() {
            Some((rad, unit)) if rad.to_bits() == start_rad.to_bits() => unit,
            _ => {
                let start = unit(start_rad);
                self.start.set(Some((start_rad, start)));
                start
            }
        }
    }
}

/// One search's test of direction after direction for the body, widened to `half_width_m`,
/// travelling `needed_m`: each test starts from the point that blocked the last.
struct Probe<'a> {
    offsets: &'a [Vector2<f64>],
    half_width_m: f64,
    needed_m: f64,
    last_blocker: usize,
}

impl Probe<'_> {
    fn is_free(&mut self, direction: &Vector2<f64>) -> bool {
        match blocker(self.offsets, direction, self.half_width_m, self.needed_m, self.last_blocker) {
            Some(index) => {
                self.last_blocker = index;
                false
            }
            None => true,
        }
    }

    /// The coarse sweep from the blocked `start` (at `start_rad`) away from the boundary on
    /// `side`: the last blocked and the first free sweep angle, `None` if every step through
    /// `max_sweep_rad` is blocked.
    ///
    /// The coarse directions are the start turned by one step after another: a few
    /// floating-point products each, where a sine and cosine of each angle cost ten times as
    /// much (the search tries up to 64 directions a cycle when surrounded). The last, clamped to
    /// the sweep's end, is taken at its angle.
    fn coarse_sweep(
        &mut self,
        start: Vector2<f64>,
        start_rad: f64,
        side: Side,
        max_sweep_rad: f64,
        step: &SweepStep,
    ) -> Option<(f64, f64)> {
        let steps = (max_sweep_rad / step.angle_rad).ceil() as usize;
        let turn = step.turn(side);
        let mut turned = start;
        let mut blocked = 0.0;
        for k in 1..=steps {
            turned = turn * turned;
            let sweep = k as f64 * step.angle_rad;
            let (sweep, direction) = if sweep < max_sweep_rad {
                (sweep, turned)
            } else {
                (max_sweep_rad, unit(start_rad + side.sweep_sign() * max_sweep_rad))
            };
            if self.is_free(&direction) {
                return Some((blocked, sweep));
            }
            blocked = sweep;
        }
        None
    }

    /// The coarse step from `blocked` to `free` (sweep angles from `start_rad` toward `side`),
    /// bisected [`REFINEMENTS`] times: the free sweep angle nearest the blocked one found.
    fn refine(&mut self, start_rad: f64, side: Side, mut blocked: f64, mut free: f64) -> f64 {
        for _ in 0..REFINEMENTS {
            let mid = 0.5 * (blocked + free);
            if self.is_free(&unit(start_rad + side.sweep_sign() * mid)) {
                free = mid;
            } else {
                blocked = mid;
            }
        }
        free
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    /// One search among `offsets`, in steps of [`SWEEP_STEP_RAD`].
    fn search(
        offsets: &[Vector2<f64>],
        start: f64,
        side: Side,
        sweep: f64,
        w: f64,
        needed: f64,
    ) -> Option<f64> {
        Surroundings::new(offsets).first_free_direction(
            start,
            side,
            sweep,
            w,
            needed,
            &SweepStep::new(SWEEP_STEP_RAD),
        )
    }

    fn wall_ahead(distance: f64) -> Vec<Vector2<f64>> {
        (-20..=20).map(|i| Vector2::new(distance, 0.01 * i as f64)).collect()
    }

    #[test]
    fn free_distance_is_where_the_disc_first_touches_a_point() {
        // One point straight ahead at 0.3 m, one beside the path at 5 cm: √(0.1² − 0.05²) back.
        assert!((free_distance(&[Vector2::new(0.3, 0.0)], &Vector2::x(), 0.1, 1.0) - 0.2).abs() < 1e-12);
        let beside = free_distance(&[Vector2::new(0.3, 0.05)], &Vector2::x(), 0.1, 1.0);
        assert!((beside - (0.3 - 0.0075f64.sqrt())).abs() < 1e-12);
        // Behind, or wider than the body: free up to the horizon.
        assert_eq!(
            free_distance(&[Vector2::new(-0.3, 0.0), Vector2::new(0.3, 0.11)], &Vector2::x(), 0.1, 1.0),
            1.0
        );
    }

    #[test]
    fn a_disc_moves_at_all_exactly_when_its_free_distance_is_positive() {
        // Points on rings just inside, on and just outside a disc of 0.11 m (within the margin,
        // where the pass decides, and just beyond it, where the nearest point does), and farther
        // out; each ring alone, so that its points are the nearest.
        let rings =
            [0.0, 0.05, 0.11 * (1.0 - 1e-12), 0.11, 0.11 * (1.0 + 1e-12), 0.11 * (1.0 + 1e-8), 0.111, 0.2];
        for radius in rings {
            let ring: Vec<_> = (0..48).map(|i| unit(i as f64 * PI / 24.0 + 0.01) * radius).collect();
            let nearest = ring.iter().copied().min_by(|a, b| a.norm_squared().total_cmp(&b.norm_squared()));
            for k in 0..720 {
                let direction = unit(k as f64 * PI / 360.0);
                let moves = free_distance(&ring, &direction, 0.11, 0.12) > 0.0;
                assert_eq!(
                    moves_at_all(&ring, nearest, &direction, 0.11),
                    moves,
                    "ring {radius}, direction {k}"
                );
            }
        }
        assert!(moves_at_all(&[], None, &Vector2::x(), 0.11));
    }

    #[test]
    fn a_blocker_is_found_from_any_start_exactly_where_free_distance_falls_short() {
        let points: Vec<_> =
            wall_ahead(0.18).into_iter().chain([Vector2::new(-0.05, 0.12), Vector2::new(0.0, 0.0)]).collect();
        for k in 0..720 {
            let direction = unit(k as f64 * PI / 360.0);
            for needed in [0.0, 0.02, 0.05, 0.1, 0.3] {
                let free = free_distance(&points, &direction, 0.11, needed) >= needed;
                for first in [0, 7, points.len() - 1, points.len() + 3] {
                    let found = blocker(&points, &direction, 0.11, needed, first);
                    assert_eq!(found.is_none(), free, "direction {k}/720 π, needed {needed}, from {first}");
                    if let Some(i) = found {
                        assert!(free_distance(&points[i..=i], &direction, 0.11, needed) < needed);
                    }
                }
            }
        }
    }

    #[test]
    fn an_open_start_direction_is_taken_as_it_is() {
        assert_eq!(search(&wall_ahead(0.5), 0.0, Side::Right, PI, 0.1, 0.2), Some(0.0));
    }

    #[test]
    fn the_sweep_turns_away_from_the_boundary_side() {
        let wall = wall_ahead(0.15);
        let left = search(&wall, 0.0, Side::Right, PI, 0.1, 0.2).unwrap();
        let right = search(&wall, 0.0, Side::Left, PI, 0.1, 0.2).unwrap();
        assert!(left > 0.0 && left <= FRAC_PI_2 + 1e-9, "{left}");
        assert!((left + right).abs() < 1e-9, "a symmetric wall gives mirrored answers: {left} {right}");
    }

    #[test]
    fn searches_sharing_their_surroundings_find_what_each_would_find_alone() {
        // Random clutter and walls with gaps, each searched twenty times in a row from the same
        // or other starts (which the shared start vector must tell apart), either side, at other
        // widths, lengths and steps: what the shared start blocker and start vector change is
        // the cost alone.
        let mut next = crate::test_random::uniform(0x9e37_79b9_7f4a_7c15_u64);
        let steps = [SweepStep::new(SWEEP_STEP_RAD), SweepStep::new(PI / 72.0)];
        let (mut free, mut blocked) = (0, 0);
        for layout in 0..60 {
            let count = 20 + (next() * 120.0) as usize;
            let points: Vec<_> = (0..count)
                .map(|i| {
                    if layout % 2 == 0 {
                        unit(next() * 2.0 * PI) * (0.11 + 0.3 * next())
                    } else {
                        let gap = if i % 10 < 2 { 0.5 } else { 0.0 };
                        Vector2::new(
                            0.15 + 0.1 * (layout % 3) as f64,
                            -0.6 + 1.2 * i as f64 / count as f64 + gap,
                        )
                    }
                })
                .collect();
            let shared = Surroundings::new(&points);
            for k in 0..20 {
                let start = match k % 4 {
                    0 | 1 => 0.7,
                    2 => [0.0, -0.0][k / 4 % 2],
                    _ => next() * 2.0 * PI - PI,
                };
                let side = if next() < 0.5 { Side::Right } else { Side::Left };
                let (sweep, w, needed) = (0.3 + 6.0 * next(), 0.1 + 0.05 * next(), 0.02 + 0.4 * next());
                let step = &steps[k % 2];
                let alone =
                    Surroundings::new(&points).first_free_direction(start, side, sweep, w, needed, step);
                let found = shared.first_free_direction(start, side, sweep, w, needed, step);
                assert_eq!(found.map(f64::to_bits), alone.map(f64::to_bits), "layout {layout}, search {k}");
                if found.is_some() { free += 1 } else { blocked += 1 }
            }
        }
        assert!(free > 100 && blocked > 100, "{free} found, {blocked} not");
    }

    #[test]
    fn surrounded_no_direction_is_free() {
        let ring: Vec<_> = (0..36).map(|i| unit(i as f64 * PI / 18.0) * 0.12).collect();
        assert_eq!(search(&ring, 0.0, Side::Right, 2.0 * PI, 0.1, 0.05), None);
    }
}
