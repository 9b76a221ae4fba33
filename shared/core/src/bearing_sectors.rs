//! Directions from the robot's centre sorted into 16 sectors of 22.5° by comparisons alone (no
//! `atan2`), so that the obstacle memory tests a point only against the beams whose sectors it
//! lies in, not against all six.
//!
//! A sector mask is a filter, never a decision: every window is widened by [`SLACK_RAD`], far
//! beyond the rounding of the comparisons, and a point that passes still gets the exact test.
//! So filtering changes no result, only how many points reach the exact test.
//!
//! ```
//! use detour_core::bearing_sectors::{Window, sector};
//! use nalgebra::Vector2;
//! assert_eq!(sector(&Vector2::new(1.0, 0.1)), 0);
//! assert_eq!(sector(&Vector2::new(-1.0, -0.1)), 8);
//! // A window of ±10° about +y covers the sectors either side of 90°.
//! let mask = Window::new(10f64.to_radians()).around(&Vector2::y());
//! assert!(mask.contains(3) && mask.contains(4) && !mask.contains(2) && !mask.contains(5));
//! ```

use std::f64::consts::{FRAC_PI_2, PI};

use nalgebra::{Rotation2, Vector2};

/// How many sectors the full turn is split into.
pub const SECTORS: usize = 16;
/// Every window is widened by this much each side, radians: the comparisons and rotations
/// round by about 1e-16 rad.
pub const SLACK_RAD: f64 = 1e-6;
/// tan(22.5°) = √2 − 1: the comparison that splits a 45° half-quadrant.
const TAN_SECTOR: f64 = std::f64::consts::SQRT_2 - 1.0;

/// The sector of the direction `q`: sector k covers bearings [k·22.5°, (k+1)·22.5°]
/// counter-clockwise from +x (on a boundary, either neighbour). The zero vector, which has no
/// bearing, is in sector 3.
pub fn sector(q: &Vector2<f64>) -> usize {
    // Quarter turns (exact: swaps and sign changes) bring q into the first quadrant as (u, v).
    // Branches, not selects: measured, the branch-free form was slower on the bench's layout.
    let (quadrant, u, v) = match (q.x >= 0.0, q.y >= 0.0) {
        (true, true) => (0, q.x, q.y),
        (false, true) => (1, q.y, -q.x),
        (false, false) => (2, -q.x, -q.y),
        (true, false) => (3, -q.y, q.x),
    };
    let within = if v < TAN_SECTOR * u {
        0
    } else if v < u {
        1
    } else if u > TAN_SECTOR * v {
        2
    } else {
        3
    };
    4 * quadrant + within
}

/// A set of sectors.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SectorMask(u16);

impl SectorMask {
    /// Every sector.
    pub const ALL: SectorMask = SectorMask(u16::MAX);

    pub fn contains(self, sector: usize) -> bool {
        self.0 & (1 << sector) != 0
    }
}

/// A window of directions within a half-width (plus [`SLACK_RAD`]) of an axis, to be turned
/// onto several axes: its two rotations are computed once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Window {
    /// `None` from a half-width of π/2 − [`SLACK_RAD`] on: every sector.
    edges: Option<(Rotation2<f64>, Rotation2<f64>)>,
}

impl Window {
    pub fn new(half_width_rad: f64) -> Self {
        let half = half_width_rad.max(0.0) + SLACK_RAD;
        Self { edges: (half < FRAC_PI_2).then(|| (Rotation2::new(-half), Rotation2::new(half))) }
    }

    /// The sectors within the window about the unit direction `axis`.
    pub fn around(&self, axis: &Vector2<f64>) -> SectorMask {
        let Some((clockwise, counter_clockwise)) = &self.edges else {
            return SectorMask::ALL;
        };
        let (first, last) = (sector(&(clockwise * axis)), sector(&(counter_clockwise * axis)));
        // Counter-clockwise from the first to the last: the window is under half a turn, so it
        // spans at most 9 sectors and the way round is never ambiguous.
        let mut mask = 0u16;
        let mut k = first;
        loop {
            mask |= 1 << k;
            if k == last {
                return SectorMask(mask);
            }
            k = (k + 1) % SECTORS;
        }
    }
}

/// For each sector, which of up to 32 items (beams, hits) may concern a point in it.
#[derive(Debug, Clone, Copy, Default)]
pub struct SectorIndex([u32; SECTORS]);

impl SectorIndex {
    /// Marks the items of the bit set `items` (bit i for item i) in every sector of `mask`.
    pub fn add(&mut self, items: u32, mask: SectorMask) {
        for (k, marked) in self.0.iter_mut().enumerate() {
            if mask.contains(k) {
                *marked |= items;
            }
        }
    }

    /// The items marked in sector `sector`, as a bit set.
    pub fn items_in(&self, sector: usize) -> u32 {
        self.0[sector]
    }
}

/// The items of a bit set, lowest first.
pub fn items(mut set: u32) -> impl Iterator<Item = usize> {
    std::iter::from_fn(move || {
        (set != 0).then(|| {
            let item = set.trailing_zeros() as usize;
            set &= set - 1;
            item
        })
    })
}

/// The angle subtended at the centre by a disc of radius `radius_m` whose centre is at least
/// `distance_m` away, radians: a point within `radius_m` of a point in a window of half-width
/// w is within w + this of the window's axis. π when the disc may contain the centre.
pub fn subtended_rad(radius_m: f64, distance_m: f64) -> f64 {
    let ratio = radius_m.abs() / distance_m;
    if ratio < 1.0 { ratio.asin() } else { PI }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit(angle: f64) -> Vector2<f64> {
        Vector2::new(angle.cos(), angle.sin())
    }

    #[test]
    fn each_bearing_is_in_the_sector_that_covers_it() {
        for k in 0..3600 {
            let angle = (k as f64 + 0.5) * PI / 1800.0;
            let expected = (angle / (2.0 * PI / SECTORS as f64)) as usize;
            for scale in [1e-9, 1.0, 1e6] {
                assert_eq!(sector(&(unit(angle) * scale)), expected, "{angle} rad at scale {scale}");
            }
        }
    }

    #[test]
    fn a_window_holds_every_direction_within_its_half_width_and_little_more() {
        for k in 0..720 {
            let axis = unit(k as f64 * PI / 360.0 + 0.001);
            for half_width_deg in [0.0, 10.0, 18.6, 44.9, 89.0] {
                let half: f64 = f64::to_radians(half_width_deg);
                let mask = Window::new(half).around(&axis);
                for j in -100..=100 {
                    let offset = half * j as f64 / 100.0;
                    let q = Rotation2::new(offset) * axis;
                    assert!(mask.contains(sector(&q)), "axis {k}, ±{half_width_deg}°, offset {offset}");
                }
                let covered = (0..SECTORS).filter(|&s| mask.contains(s)).count() as f64;
                assert!(covered <= 2.0 + 2.0 * half / (2.0 * PI / SECTORS as f64), "{covered} sectors");
            }
        }
        assert_eq!(Window::new(FRAC_PI_2).around(&Vector2::x()), SectorMask::ALL);
    }

    #[test]
    fn an_index_gives_the_items_marked_in_a_sector_lowest_first() {
        let mut index = SectorIndex::default();
        let window = Window::new(0.1);
        index.add(0b101, window.around(&Vector2::x()));
        index.add(0b010, window.around(&Vector2::y()));
        assert_eq!(items(index.items_in(0)).collect::<Vec<_>>(), [0, 2]);
        assert_eq!(items(index.items_in(4)).collect::<Vec<_>>(), [1]);
        assert_eq!(index.items_in(8), 0);
    }

    #[test]
    fn a_disc_subtends_its_arcsine() {
        assert!((subtended_rad(0.05, 0.1) - 0.5f64.asin()).abs() < 1e-15);
        assert_eq!(subtended_rad(0.1, 0.1), PI);
    }
}
