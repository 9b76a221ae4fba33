//! Remembered IR hit points in the base frame: what the beams saw, kept after they turned away.
//!
//! Beyond the handout, which reacts only to the six readings of the current cycle (and so drives
//! into anything between the beams, docs/robustness.md). A hit of sensor S_i at d_i is the point
//! δ_i of Eq. (4.6) mapped to the base frame by H_R^0 H_{S_i}^R (Eq. 4.9, 4.8), widened to an arc
//! across the beam (the nearest surface may be anywhere in the cone), stored in a fixed array:
//! no allocation, a bounded cost per cycle.
//!
//! Points are forgotten by age (the core has no clock: it counts cycles, and the period comes
//! from the configuration) and by distance travelled since they were seen (odometry drifts, so
//! an old point's position is no longer trusted). A reading also *clears* the points its beam
//! passes through: a far reading erases what lies inside the beam's cone short of it, so a noisy
//! reading or an earlier, smeared hit does not leave a phantom wall.
//!
//! ```
//! use detour_core::frames::{Pose, SensorFrames};
//! use detour_core::obstacle_memory::{ARC_POINTS, BeamModel, MemoryConfig, Neighbourhood, ObstacleMemory};
//! use detour_core::sensor_health::SensorSet;
//! let mut memory = ObstacleMemory::default();
//! // Readings of 3 to 40 cm, every 10 ms.
//! let beams = BeamModel::new(&SensorFrames::new(0.1), &MemoryConfig::default(), 0.03, 0.01);
//! // S_3 sees something 0.2 m away, the others see nothing.
//! let mut near = Neighbourhood::new(0.5);
//! memory.observe(&[0.4, 0.4, 0.4, 0.2, 0.4, 0.4], SensorSet::EMPTY, &Pose::default(), &beams, &mut near);
//! assert_eq!(memory.points().len(), ARC_POINTS);
//! assert_eq!(near.offsets().len(), ARC_POINTS, "all within 0.5 m of the robot");
//! ```

use arrayvec::ArrayVec;
use nalgebra::{Point2, Rotation2, Vector2};
use serde::{Deserialize, Serialize};

use crate::avoidance::Distances;
use crate::bearing_sectors::{SectorIndex, Window, items, sector, subtended_rad};
use crate::config::{ConfigError, require_positive_at_most};
use crate::frames::{Pose, SENSOR_ANGLES_RAD, SENSOR_COUNT, SensorFrames};
use crate::sensor_health::SensorSet;

/// How many points the memory holds. When full, a new hit replaces the oldest point.
pub const MEMORY_CAPACITY: usize = 256;
/// A reading says "something at d_i somewhere in the cone", not where: it is stored as this many
/// points spread across the beam's arc at d_i. Later readings whose cones pass through some of
/// them clear those, so the arc shrinks to where the surface really is.
pub const ARC_POINTS: usize = 3;
/// A reading clears only the points at least this far inside its cone, metres: a stored arc
/// point may sit a few millimetres from the surface it stands for, and that surface may lie just
/// outside the cone. Close to the robot, where the cone is narrower than twice this, nothing is
/// cleared (points there go by age and distance travelled).
pub const CLEAR_LATERAL_MARGIN_M: f64 = 0.01;
/// A point seen this recently is fresh, seconds: a reading of open space through the core of
/// its cone does not clear it (see [`ObstacleMemory::observe`]).
pub const FRESH_S: f64 = 0.1;
/// The core of a beam's cone: within this fraction of its half-angle of its axis. Beams are
/// 8° to 12° wide where the configuration says 10°: the core is inside the cone whatever it is.
pub const CORE_FRACTION: f64 = 0.5;
/// A reading this far beyond `max_hit_distance_m` reads open space, metres: far beyond the
/// noise of a surface at the stored range (a few centimetres at most there, Table 4.2).
pub const OPEN_BEYOND_M: f64 = 0.06;

/// `[avoidance.memory]`: what is stored, and for how long.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MemoryConfig {
    /// A point not seen again for this long is forgotten, seconds (default 5).
    pub max_age_s: f64,
    /// A point is forgotten once the robot has travelled this far since it was seen, metres
    /// (default 1.5): odometry drift makes an old point's position untrustworthy.
    pub max_travel_m: f64,
    /// Only readings below this distance are stored, metres (default 0.30). Far-range readings
    /// (0.40 m) carry IR noise of several centimetres; below 0.30 m it is under a millimetre.
    pub max_hit_distance_m: f64,
    /// A hit within this distance of a stored point refreshes it instead of adding one, metres
    /// (default 0.015).
    pub merge_radius_m: f64,
    /// Half-angle of each IR beam, degrees (default 10, as the simulator's sensors): a reading
    /// clears the stored points inside this cone that lie short of it.
    pub beam_half_angle_deg: f64,
    /// Points within this distance of a reading are not cleared by it, metres (default 0.02):
    /// the surface that produced the reading, seen again with pose noise.
    pub clear_tolerance_m: f64,
}

impl Default for MemoryConfig {
    fn default() -> Self {
        Self {
            max_age_s: 5.0,
            max_travel_m: 1.5,
            max_hit_distance_m: 0.30,
            merge_radius_m: 0.015,
            beam_half_angle_deg: 10.0,
            clear_tolerance_m: 0.02,
        }
    }
}

impl MemoryConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        require_positive_at_most("avoidance.memory.max_age_s", self.max_age_s, 3600.0)?;
        require_positive_at_most("avoidance.memory.max_travel_m", self.max_travel_m, 100.0)?;
        require_positive_at_most("avoidance.memory.max_hit_distance_m", self.max_hit_distance_m, 1.0)?;
        require_positive_at_most("avoidance.memory.merge_radius_m", self.merge_radius_m, 0.5)?;
        require_positive_at_most("avoidance.memory.clear_tolerance_m", self.clear_tolerance_m, 0.5)?;
        if !(0.0..45.0).contains(&self.beam_half_angle_deg) {
            return Err(ConfigError::new(
                "avoidance.memory.beam_half_angle_deg",
                format!("must be in [0, 45) degrees, got {}", self.beam_half_angle_deg),
            ));
        }
        Ok(())
    }
}

/// A relative margin far above the rounding of a few floating-point operations (about 1e-16
/// each) and far below any distance that matters: bounds that spare exact tests are widened by
/// it, so that they never spare a test that would pass.
const ROUNDING_MARGIN: f64 = 1e-9;
/// The absolute counterpart of [`ROUNDING_MARGIN`], metres, for bounds near zero.
const ROUNDING_SLACK_M: f64 = 1e-12;
/// The most hits a cycle stores: each beam's arc.
const HIT_CAPACITY: usize = SENSOR_COUNT * ARC_POINTS;

/// What the memory needs of the configuration, derived once (the controller holds it): the
/// beams as the memory sees them (their origins, the tangent of their half-angle, the arc's
/// rotations across a beam, and the bearing windows of
/// [`bearing_sectors`](crate::bearing_sectors)), the sensor's shortest range and the age limit
/// in cycles.
///
/// Seen from the robot's centre, a beam's cone lies within its half-angle of its axis (the
/// sensors sit on the ring and look outward along its radius, Table 4.1), and its hits are at
/// least the ring's radius away: a point within the merge radius of a hit is within the
/// half-angle plus the angle that radius subtends there. And a cone's points lie within its
/// length over cos(half-angle) of its origin, which is at most the ring's outer radius from the
/// centre: what no beam reaches is told by its distance alone.
#[derive(Debug, Clone, PartialEq)]
pub struct BeamModel {
    cfg: MemoryConfig,
    /// At or below this reading (`ir.min_distance_m`) the surface may be anywhere closer.
    shortest_reading_m: f64,
    /// `max_age_s` in cycles, rounded up.
    max_age_cycles: u64,
    /// [`FRESH_S`] in cycles, rounded up.
    fresh_cycles: u64,
    /// o_{S_i}, robot frame.
    origins: [Point2<f64>; SENSOR_COUNT],
    /// The largest |o_{S_i}|, metres.
    outer_ring_m: f64,
    tan_half: f64,
    /// tan([`CORE_FRACTION`] · half-angle).
    tan_core: f64,
    /// 1 / cos(half-angle): a cone of length l holds points up to l times this from its origin.
    secant_half: f64,
    /// The arc's spread across a beam, the same for every beam: one rotation per arc point.
    spread: [Rotation2<f64>; ARC_POINTS],
    /// The directions a beam's cone can reach.
    clearing_window: Window,
    /// The directions a point within the merge radius of a beam's hits can lie in.
    hit_window: Window,
    /// The merge radius, squared.
    merge_squared: f64,
    /// The merge radius widened by the rounding margins (`Hits::may_merge`).
    merge_reach_m: f64,
}

impl BeamModel {
    /// The model of the beams of `frames` for a memory of `cfg`, whose readings have the
    /// shortest range `shortest_reading_m` (`ir.min_distance_m`), observed every
    /// `cycle_period_s` seconds.
    pub fn new(
        frames: &SensorFrames,
        cfg: &MemoryConfig,
        shortest_reading_m: f64,
        cycle_period_s: f64,
    ) -> Self {
        let half = cfg.beam_half_angle_deg.to_radians();
        let origins = std::array::from_fn(|i| frames.origin(i));
        let radii = origins.map(|o: Point2<f64>| o.coords.norm());
        let ring = radii.iter().copied().fold(f64::INFINITY, f64::min);
        Self {
            cfg: *cfg,
            shortest_reading_m,
            max_age_cycles: (cfg.max_age_s / cycle_period_s).ceil() as u64,
            fresh_cycles: (FRESH_S / cycle_period_s).ceil() as u64,
            origins,
            outer_ring_m: radii.iter().copied().fold(0.0, f64::max),
            tan_half: half.tan(),
            tan_core: (CORE_FRACTION * half).tan(),
            secant_half: 1.0 / half.cos(),
            spread: std::array::from_fn(|k| {
                let across =
                    if ARC_POINTS > 1 { 2.0 * k as f64 / (ARC_POINTS - 1) as f64 - 1.0 } else { 0.0 };
                Rotation2::new(across * half)
            }),
            clearing_window: Window::new(half),
            hit_window: Window::new(
                half + subtended_rad(
                    cfg.merge_radius_m * (1.0 + ROUNDING_MARGIN),
                    ring * (1.0 - ROUNDING_MARGIN),
                ),
            ),
            merge_squared: cfg.merge_radius_m * cfg.merge_radius_m,
            merge_reach_m: cfg.merge_radius_m * (1.0 + ROUNDING_MARGIN) + ROUNDING_SLACK_M,
        }
    }

    /// Each beam's origin and unit axis in the base frame, seen from `pose`.
    fn beams_at(&self, pose: &Pose) -> [(Point2<f64>, Vector2<f64>); SENSOR_COUNT] {
        let iso = pose.isometry();
        std::array::from_fn(|i| {
            let angle = pose.theta + SENSOR_ANGLES_RAD[i];
            (iso * self.origins[i], Vector2::new(angle.cos(), angle.sin()))
        })
    }
}

/// One remembered hit.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RememberedPoint {
    /// Where the hit was, base frame, metres.
    pub position: Point2<f64>,
    /// The memory's cycle count when it was last seen.
    pub seen_cycle: u64,
    /// The memory's odometer when it was last seen, metres.
    pub seen_odometer_m: f64,
    /// The sensors whose hits last saw it (empty for a point [`insert`](ObstacleMemory::insert)ed
    /// by hand): only another sensor's reading can contradict it.
    pub seen_by: SensorSet,
}

/// The fixed-capacity store. Live points are `points[..len]`, in no particular order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObstacleMemory {
    points: [RememberedPoint; MEMORY_CAPACITY],
    len: usize,
    /// Cycles since the memory was created (a cold start resets it).
    cycle: u64,
    /// Distance travelled since the memory was created, metres.
    odometer_m: f64,
}

impl Default for ObstacleMemory {
    fn default() -> Self {
        Self { points: [RememberedPoint::default(); MEMORY_CAPACITY], len: 0, cycle: 0, odometer_m: 0.0 }
    }
}

impl ObstacleMemory {
    /// The remembered points (for the strategy, the safety layer and plots).
    pub fn points(&self) -> &[RememberedPoint] {
        &self.points[..self.len]
    }

    /// Whether nothing is remembered.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Cycles counted since the memory was created.
    pub fn cycle(&self) -> u64 {
        self.cycle
    }

    /// Distance travelled since the memory was created, metres.
    pub fn odometer_m(&self) -> f64 {
        self.odometer_m
    }

    /// Counts one cycle during which the robot travelled `travelled_m`.
    pub fn advance(&mut self, travelled_m: f64) {
        self.cycle += 1;
        if travelled_m.is_finite() && travelled_m > 0.0 {
            self.odometer_m += travelled_m;
        }
    }

    /// One cycle of `distances` seen from `pose`: forgets the points too old or seen too far
    /// back, clears the ones the beams pass through, refreshes those the hits fall on and adds
    /// the other hits; and lists in `near` the points it then holds within `near`'s radius of
    /// the robot's centre (in the same pass: the strategy and the safety layer need them every
    /// cycle). The readings of the sensors in `ignored` (found faulty) are left out.
    ///
    /// A point seen within [`FRESH_S`] is not cleared by a reading of open space whose cone's
    /// core passes through it: one sensor's "nothing there" does not erase what another saw
    /// moments ago (a dead sensor reads open space). Returns the sensors that read so.
    ///
    /// Forgetting, clearing, refreshing and listing are one sweep over the memory, each point
    /// decided by them in that order; a point beyond every beam's and hit's reach (and the
    /// neighbourhood's) is only asked whether it is forgotten.
    pub fn observe(
        &mut self,
        distances: &Distances,
        ignored: SensorSet,
        pose: &Pose,
        model: &BeamModel,
        near: &mut Neighbourhood,
    ) -> SensorSet {
        let beams = model.beams_at(pose);
        let mut hits = Hits::empty(model);
        hits.fill(model, &beams, distances, ignored);
        let mut clearing = ClearingBeams::empty();
        clearing.fill(model, &beams, distances, ignored);
        let sighting = Sighting::new(self, pose, model, &hits, &clearing, near.radius_squared);
        near.clear();
        let (merged, contradicting) = self.sweep(&sighting, near);
        self.add(&sighting, &merged, near);
        contradicting
    }

    /// The sweep of [`observe`](Self::observe) over every point: forgotten or cleared points
    /// leave, the others stay in their slots, listed in `near` and refreshed by the hits that
    /// fall on them. Returns which hits refreshed a point, and so are not added, and the
    /// sensors that read open space through a fresh point.
    fn sweep(
        &mut self,
        sighting: &Sighting<'_>,
        near: &mut Neighbourhood,
    ) -> ([bool; HIT_CAPACITY], SensorSet) {
        let mut merged = [false; HIT_CAPACITY];
        let mut contradicting = SensorSet::EMPTY;
        let (forgetting, centre, reach_squared) =
            (sighting.forgetting, sighting.centre, sighting.reach_squared);
        let mut i = 0;
        while i < self.len {
            let p = self.points[i];
            let forgotten = forgetting.forgets(&p);
            let offset = p.position - centre;
            if !forgotten && offset.norm_squared() > reach_squared {
                // Beyond every beam, hit and the neighbourhood: kept as it is.
                i += 1;
                continue;
            }
            let bearing = sector(&offset);
            let cleared = !forgotten && {
                let fresh = p.seen_cycle >= sighting.fresh_since;
                let verdict = sighting.clearing.verdict(&p, bearing, sighting.model, fresh);
                contradicting = contradicting.union(verdict.contradicting);
                verdict.cleared
            };
            if forgotten || cleared {
                self.len -= 1;
                self.points[i] = self.points[self.len];
                continue;
            }
            // A point kept stays in this slot for the rest of the cycle: the slots are listed in
            // ascending order.
            near.push(i, offset);
            self.merge(i, sighting.hits, sighting.hits.may_merge(&p.position, bearing), &mut merged);
            i += 1;
        }
        (merged, contradicting)
    }

    /// Refreshes the point in `slot` if one of the `candidates` hits not yet `merged` lies
    /// within the merge radius of it, and marks every such hit merged: the same surface seen
    /// again is one point, not a new one each cycle.
    fn merge(&mut self, slot: usize, hits: &Hits, candidates: u32, merged: &mut [bool; HIT_CAPACITY]) {
        let position = self.points[slot].position;
        for k in items(candidates) {
            if !merged[k] && (hits.points[k] - position).norm_squared() <= hits.merge_squared {
                // Refresh the stamps but keep the position: moving it to the new hit would let a
                // point walk along a surface as the robot passes it.
                merged[k] = true;
                let point = &self.points[slot];
                let before = if point.seen_cycle == self.cycle { point.seen_by } else { SensorSet::EMPTY };
                self.points[slot] = self.stamp(position, before.with(hits.sensors[k]));
            }
        }
    }

    /// Stores the hits no point took in (`merged`), each unless it lies within the merge radius
    /// of one stored before it this cycle: the arc points of a short reading coincide, and two
    /// beams may see the same spot. A full memory gives up its oldest points to them.
    fn add(&mut self, sighting: &Sighting<'_>, merged: &[bool; HIT_CAPACITY], near: &mut Neighbourhood) {
        let hits = sighting.hits;
        let first_new = self.len;
        let mut evictions = EvictionOrder::default();
        for (k, h) in hits.points().iter().enumerate().filter(|&(k, _)| !merged[k]) {
            let stored_this_cycle = &self.points[first_new.min(self.len)..self.len];
            if stored_this_cycle.iter().all(|p| (h - p.position).norm_squared() > hits.merge_squared) {
                let point = self.stamp(*h, SensorSet::EMPTY.with(hits.sensors[k]));
                if self.len < MEMORY_CAPACITY {
                    near.push(self.len, h - sighting.centre);
                    self.points[self.len] = point;
                    self.len += 1;
                } else {
                    let slot = evictions.next(self);
                    self.points[slot] = point;
                    near.replace(slot, h - sighting.centre);
                }
            }
        }
    }

    fn stamp(&self, position: Point2<f64>, seen_by: SensorSet) -> RememberedPoint {
        RememberedPoint { position, seen_cycle: self.cycle, seen_odometer_m: self.odometer_m, seen_by }
    }

    /// Adds a point; when full, it replaces the one seen longest ago.
    pub fn insert(&mut self, position: Point2<f64>) {
        let point = self.stamp(position, SensorSet::EMPTY);
        if self.len < MEMORY_CAPACITY {
            self.points[self.len] = point;
            self.len += 1;
        } else {
            let oldest = self.oldest();
            self.points[oldest] = point;
        }
    }

    /// The slot of the point seen longest ago (the first of several as old), in a full memory.
    fn oldest(&self) -> usize {
        (0..MEMORY_CAPACITY).min_by_key(|&i| self.points[i].seen_cycle).expect("the memory has capacity")
    }
}

/// One cycle's readings as the sweep over the memory uses them, derived once per cycle.
struct Sighting<'a> {
    model: &'a BeamModel,
    /// The robot's centre, base frame.
    centre: Point2<f64>,
    forgetting: Forgetting,
    hits: &'a Hits,
    clearing: &'a ClearingBeams,
    /// Beyond this squared distance from the centre a point concerns no beam, no hit and no
    /// neighbourhood: see [`untouched_beyond_m`].
    reach_squared: f64,
    /// A point seen in this cycle or after is fresh ([`FRESH_S`]).
    fresh_since: u64,
}

impl<'a> Sighting<'a> {
    fn new(
        memory: &ObstacleMemory,
        pose: &Pose,
        model: &'a BeamModel,
        hits: &'a Hits,
        clearing: &'a ClearingBeams,
        near_radius_squared: f64,
    ) -> Self {
        let centre = pose.position();
        let reach = untouched_beyond_m(model, hits, clearing, &centre);
        Self {
            model,
            centre,
            forgetting: Forgetting {
                seen_by: memory.cycle.saturating_sub(model.max_age_cycles),
                odometer_m: memory.odometer_m,
                max_travel_m: model.cfg.max_travel_m,
            },
            hits,
            clearing,
            reach_squared: (reach * reach).max(near_radius_squared),
            fresh_since: memory.cycle.saturating_sub(model.fresh_cycles),
        }
    }
}

/// What forgets a point: not seen for the age limit, or seen more than `max_travel_m` of
/// travel ago (odometry drifts, so an old point's position is no longer trusted).
#[derive(Clone, Copy)]
struct Forgetting {
    /// A point last seen before this cycle is too old: more than the age limit's cycles have
    /// passed since.
    seen_by: u64,
    /// The memory's odometer this cycle, metres.
    odometer_m: f64,
    max_travel_m: f64,
}

impl Forgetting {
    fn forgets(&self, p: &RememberedPoint) -> bool {
        p.seen_cycle < self.seen_by || self.odometer_m - p.seen_odometer_m > self.max_travel_m
    }
}

/// The distance from the robot's `centre` beyond which a point is in no clearing cone (a
/// cone's points lie within its length over cos(half-angle) of its origin, on the ring) and
/// farther than the merge radius from every hit: only its age and the distance travelled
/// concern it, and the sweep skips the exact tests. The margins, relative and growing with the
/// centre's coordinates, are far above the rounding of the positions and of the tests they
/// spare.
fn untouched_beyond_m(model: &BeamModel, hits: &Hits, clearing: &ClearingBeams, centre: &Point2<f64>) -> f64 {
    let farthest_hit = hits.points().iter().map(|h| (h - centre).norm_squared()).reduce(f64::max);
    let cone_reach = model.outer_ring_m + clearing.longest_m * model.secant_half;
    let hit_reach = farthest_hit.map_or(0.0, |r2| r2.sqrt() + model.cfg.merge_radius_m);
    let slack = ROUNDING_SLACK_M * (1.0 + centre.x.abs() + centre.y.abs());
    cone_reach.max(hit_reach) * (1.0 + ROUNDING_MARGIN) + slack
}

/// A cycle's hits, packed at the front (most cycles have none or a few): each reading below
/// `max_hit_distance_m` as its arc of [`ARC_POINTS`] across the beam.
struct Hits {
    points: [Point2<f64>; HIT_CAPACITY],
    /// The sensor of each.
    sensors: [usize; HIT_CAPACITY],
    count: usize,
    /// A point is compared only with the hits of the beams whose windows (see [`BeamModel`])
    /// hold its bearing sector.
    sectors: SectorIndex,
    /// The hits' bounding box, lower and upper corners.
    low: Point2<f64>,
    high: Point2<f64>,
    merge_squared: f64,
    merge_reach_m: f64,
}

impl Hits {
    /// None yet: [`fill`](Self::fill) stores them in place (built and then moved, the array
    /// would be copied every cycle).
    fn empty(model: &BeamModel) -> Self {
        Self {
            points: [Point2::origin(); HIT_CAPACITY],
            sensors: [0; HIT_CAPACITY],
            count: 0,
            sectors: SectorIndex::default(),
            low: Point2::new(f64::INFINITY, f64::INFINITY),
            high: Point2::new(f64::NEG_INFINITY, f64::NEG_INFINITY),
            merge_squared: model.merge_squared,
            merge_reach_m: model.merge_reach_m,
        }
    }

    /// Stores the hits of `beams` reading `distances`, but those of the `ignored` sensors, in an
    /// empty set.
    fn fill(
        &mut self,
        model: &BeamModel,
        beams: &[(Point2<f64>, Vector2<f64>); SENSOR_COUNT],
        distances: &Distances,
        ignored: SensorSet,
    ) {
        let hits = self;
        for (i, &(origin, axis)) in beams.iter().enumerate() {
            if distances[i] < model.cfg.max_hit_distance_m && !ignored.contains(i) {
                // At or below the sensor's shortest range the surface may be anywhere closer:
                // it is stored on the sensor ring itself.
                let d = if distances[i] <= model.shortest_reading_m { 0.0 } else { distances[i] };
                let first = hits.count;
                for rotation in &model.spread {
                    hits.points[hits.count] = origin + (rotation * axis) * d;
                    hits.sensors[hits.count] = i;
                    hits.count += 1;
                }
                let beam_hits = (first..hits.count).fold(0, |set, k| set | 1 << k);
                hits.sectors.add(beam_hits, model.hit_window.around(&axis));
            }
        }
        for k in 0..hits.count {
            (hits.low, hits.high) = (hits.low.inf(&hits.points[k]), hits.high.sup(&hits.points[k]));
        }
    }

    fn points(&self) -> &[Point2<f64>] {
        &self.points[..self.count]
    }

    /// The hits that may lie within the merge radius of `p`, in bearing sector `bearing`: those
    /// of the beams whose windows hold the sector, none if `p` is farther than the merge radius
    /// (and a margin far above rounding) outside the hits' bounding box. Such a point is farther
    /// than that from every hit in the same floating-point differences the merge test takes
    /// (rounding is monotone): the filter spares tests, it decides nothing.
    fn may_merge(&self, p: &Point2<f64>, bearing: usize) -> u32 {
        let candidates = self.sectors.items_in(bearing);
        if candidates == 0 || self.outside_reach(p) { 0 } else { candidates }
    }

    /// Whether `p` is farther than the merge reach outside the hits' bounding box.
    fn outside_reach(&self, p: &Point2<f64>) -> bool {
        let reach = self.merge_reach_m;
        self.low.x - p.x > reach
            || p.x - self.high.x > reach
            || self.low.y - p.y > reach
            || p.y - self.high.y > reach
    }
}

/// The beams of a cycle that clear points: a beam clears points up to `end` along it, and only
/// those whose lateral offset is at most along·tan(half) − [`CLEAR_LATERAL_MARGIN_M`]. A beam
/// whose end·tan(half) is below the margin clears nothing (a short reading) and is left out.
struct ClearingBeams {
    /// Each clearing beam, packed at the front.
    beams: [ClearingBeam; SENSOR_COUNT],
    /// A point is tested only against the beams whose windows hold its bearing sector.
    sectors: SectorIndex,
    /// The longest end, metres (0 with none).
    longest_m: f64,
}

impl ClearingBeams {
    /// None yet: [`fill`](Self::fill) stores them in place, as the hits are.
    fn empty() -> Self {
        let none = ClearingBeam {
            origin: Point2::origin(),
            axis: Vector2::zeros(),
            end: 0.0,
            sensor: 0,
            open: false,
        };
        Self { beams: [none; SENSOR_COUNT], sectors: SectorIndex::default(), longest_m: 0.0 }
    }

    /// Stores those of `beams` reading `distances` that clear anything, but the `ignored`
    /// sensors', in an empty set.
    fn fill(
        &mut self,
        model: &BeamModel,
        beams: &[(Point2<f64>, Vector2<f64>); SENSOR_COUNT],
        distances: &Distances,
        ignored: SensorSet,
    ) {
        let clearing = self;
        let mut count = 0;
        for (sensor, (&(origin, axis), &d)) in beams.iter().zip(distances).enumerate() {
            let end = d - model.cfg.clear_tolerance_m;
            if end * model.tan_half >= CLEAR_LATERAL_MARGIN_M && !ignored.contains(sensor) {
                let open = d >= model.cfg.max_hit_distance_m + OPEN_BEYOND_M;
                clearing.beams[count] = ClearingBeam { origin, axis, end, sensor, open };
                clearing.sectors.add(1 << count, model.clearing_window.around(&axis));
                count += 1;
                clearing.longest_m = clearing.longest_m.max(end);
            }
        }
    }

    /// Whether a beam clears `p`, in bearing sector `bearing`: a reading that passes through a
    /// stored point says nothing is there any more (a noisy reading, or an earlier smeared hit),
    /// and a phantom wall would block the way. A `fresh` point is kept by the beams reading open
    /// space through it in their core, which contradict it, unless another beam clears it.
    fn verdict(&self, p: &RememberedPoint, bearing: usize, model: &BeamModel, fresh: bool) -> Verdict {
        let mut verdict = Verdict { cleared: false, contradicting: SensorSet::EMPTY };
        for beam in items(self.sectors.items_in(bearing)).map(|j| &self.beams[j]) {
            let w = p.position - beam.origin;
            let along = w.dot(&beam.axis);
            let lateral = w.perp(&beam.axis).abs();
            if along > 0.0 && along < beam.end && lateral <= along * model.tan_half - CLEAR_LATERAL_MARGIN_M {
                let core_open = beam.open && lateral <= along * model.tan_core;
                if core_open && !p.seen_by.is_empty() && !p.seen_by.contains(beam.sensor) {
                    verdict.contradicting = verdict.contradicting.with(beam.sensor);
                }
                verdict.cleared |= !(fresh && core_open);
            }
        }
        verdict
    }
}

/// One beam of [`ClearingBeams`].
#[derive(Clone, Copy)]
struct ClearingBeam {
    origin: Point2<f64>,
    /// Its unit axis.
    axis: Vector2<f64>,
    /// How far along it points are cleared, metres.
    end: f64,
    sensor: usize,
    /// It reads open space ([`OPEN_BEYOND_M`] beyond `max_hit_distance_m`).
    open: bool,
}

/// What the clearing beams make of one point.
struct Verdict {
    cleared: bool,
    /// The sensors reading open space through it, fresh, in their core (none when cleared).
    contradicting: SensorSet,
}
/// The slots a full memory gives up for a cycle's new hits, oldest first: what
/// [`ObstacleMemory::insert`] would pick hit after hit, from one pass over the memory instead of
/// one per hit.
///
/// Each replaced point is stamped with the current cycle, so the next oldest is the next in this
/// order as long as it was seen before the current cycle; should it have been seen in this
/// cycle, a replaced point could tie with it, and the order falls back to `insert`'s own search
/// for the rest of the cycle.
#[derive(Default)]
struct EvictionOrder {
    /// (seen cycle, slot) of the oldest points, ascending; empty until first needed.
    slots: [(u64, usize); HIT_CAPACITY],
    taken: usize,
    filled: bool,
}

impl EvictionOrder {
    /// The slot the next new hit replaces.
    fn next(&mut self, memory: &ObstacleMemory) -> usize {
        if !self.filled {
            self.fill(memory);
        }
        // Once a slot fails the test it fails it for the rest of the cycle (neither it nor the
        // cycle changes): the fall-back lasts, as it must.
        match self.slots.get(self.taken) {
            Some(&(seen, slot)) if seen < memory.cycle => {
                self.taken += 1;
                slot
            }
            _ => memory.oldest(),
        }
    }

    /// The oldest points by (seen cycle, slot): a slot goes after those seen as long ago.
    fn fill(&mut self, memory: &ObstacleMemory) {
        let mut len = 0;
        for (slot, p) in memory.points.iter().enumerate() {
            let key = (p.seen_cycle, slot);
            if len == self.slots.len() && key >= self.slots[len - 1] {
                continue;
            }
            let at = self.slots[..len].partition_point(|k| *k < key);
            let end = len.min(self.slots.len() - 1);
            self.slots.copy_within(at..end, at + 1);
            self.slots[at] = key;
            len = (len + 1).min(self.slots.len());
        }
        self.filled = true;
    }
}

/// The remembered points near the robot, as offsets from its centre, in the memory's order:
/// listed by [`ObstacleMemory::observe`] as it passes over the points, then used by the strategy
/// and the safety layer.
///
/// The nearest point (the first in the memory's order of those as near) is kept up to date as
/// points are listed, so the strategy's several questions about it (which side it is on, how
/// close, which way is away) cost nothing more.
#[derive(Debug, Clone)]
pub struct Neighbourhood {
    radius_squared: f64,
    /// Fixed capacity without initialisation: filling it is the whole cost.
    offsets: ArrayVec<Vector2<f64>, MEMORY_CAPACITY>,
    /// The memory slot of each offset, ascending: a full memory's new hits replace points in
    /// place, and their offsets must take the same place here.
    slots: ArrayVec<u16, MEMORY_CAPACITY>,
    /// Index of the nearest offset and its squared distance (infinite while there is none).
    nearest: (usize, f64),
}

const _: () = assert!(MEMORY_CAPACITY <= u16::MAX as usize, "a slot must fit in a u16");

/// No nearest point.
const NONE_NEAR: (usize, f64) = (0, f64::INFINITY);

impl Neighbourhood {
    /// An empty neighbourhood of radius `radius_m`.
    pub fn new(radius_m: f64) -> Self {
        Self {
            radius_squared: radius_m * radius_m,
            offsets: ArrayVec::new(),
            slots: ArrayVec::new(),
            nearest: NONE_NEAR,
        }
    }

    pub fn offsets(&self) -> &[Vector2<f64>] {
        &self.offsets
    }

    /// The offset of the nearest point, if any.
    pub fn nearest(&self) -> Option<Vector2<f64>> {
        (!self.offsets.is_empty()).then(|| self.offsets[self.nearest.0])
    }

    /// The distance from the centre to the nearest point, if any, metres.
    pub fn nearest_distance_m(&self) -> Option<f64> {
        (!self.offsets.is_empty()).then(|| self.nearest.1.sqrt())
    }

    /// Empties the list, to be filled again.
    fn clear(&mut self) {
        self.offsets.clear();
        self.slots.clear();
        self.nearest = NONE_NEAR;
    }

    /// Lists the point in `slot`, at `offset` from the centre, if it is within the radius:
    /// `slot` comes after every slot listed so far.
    fn push(&mut self, slot: usize, offset: Vector2<f64>) {
        let r2 = offset.norm_squared();
        if r2 <= self.radius_squared {
            if r2 < self.nearest.1 {
                self.nearest = (self.offsets.len(), r2);
            }
            self.offsets.push(offset);
            self.slots.push(slot as u16);
        }
    }

    /// The point in `slot` was replaced by one at `offset`: its entry is updated, dropped or
    /// added, in slot order, and the nearest point found again only if it was the one replaced
    /// and the new one is farther.
    fn replace(&mut self, slot: usize, offset: Vector2<f64>) {
        let r2 = offset.norm_squared();
        let within = r2 <= self.radius_squared;
        let at = self.slots.partition_point(|&s| usize::from(s) < slot);
        let listed = self.slots.get(at).is_some_and(|&s| usize::from(s) == slot);
        let (mut index, best) = self.nearest;
        let mut lost = false;
        match (listed, within) {
            (false, false) => return,
            (true, true) => {
                self.offsets[at] = offset;
                lost = index == at && r2 > best;
            }
            (true, false) => {
                self.offsets.remove(at);
                self.slots.remove(at);
                lost = index == at;
                index -= usize::from(index > at);
            }
            (false, true) => {
                self.offsets.insert(at, offset);
                self.slots.insert(at, slot as u16);
                index += usize::from(index >= at && best.is_finite());
            }
        }
        self.nearest = if lost {
            self.find_nearest()
        } else if within && (r2 < best || (r2 == best && at < index)) {
            (at, r2)
        } else {
            (index, best)
        };
    }

    /// The first of the nearest offsets, by a pass over them all.
    fn find_nearest(&self) -> (usize, f64) {
        self.offsets
            .iter()
            .map(|q| q.norm_squared())
            .enumerate()
            .fold(NONE_NEAR, |nearest, (i, r2)| if r2 < nearest.1 { (i, r2) } else { nearest })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    const FAR: f64 = 0.4;

    /// The points of `memory` within `radius_m` of `centre`, by a pass of their own.
    fn around(memory: &ObstacleMemory, centre: &Point2<f64>, radius_m: f64) -> Neighbourhood {
        let mut near = Neighbourhood::new(radius_m);
        for (slot, p) in memory.points().iter().enumerate() {
            near.push(slot, p.position - centre);
        }
        near
    }

    fn seen(memory: &mut ObstacleMemory, distances: Distances, pose: &Pose) {
        let beams = BeamModel::new(&SensorFrames::new(0.1), &MemoryConfig::default(), 0.03, 0.01);
        memory.observe(&distances, SensorSet::EMPTY, pose, &beams, &mut Neighbourhood::new(0.5));
    }

    #[test]
    fn a_hit_is_stored_where_eq_4_6_and_4_9_put_it_in_the_base_frame() {
        let mut memory = ObstacleMemory::default();
        // S_2 looks along +y_R from (0, R); the robot at (1, 1) faces +y_0, so S_2 looks along −x_0.
        let pose = Pose::new(1.0, 1.0, std::f64::consts::FRAC_PI_2);
        seen(&mut memory, [FAR, FAR, 0.2, FAR, FAR, FAR], &pose);
        assert_eq!(memory.points().len(), ARC_POINTS);
        let on_axis = Point2::new(1.0 - 0.3, 1.0);
        assert!(memory.points().iter().any(|p| (p.position - on_axis).norm() < 1e-12));
        // The arc spans the beam: ±10° seen from the sensor at (1 − R, 1), 0.2 m away.
        let spread = 0.2 * 10f64.to_radians().sin();
        for p in memory.points() {
            assert!(((p.position - Point2::new(0.9, 1.0)).norm() - 0.2).abs() < 1e-12);
            assert!((p.position.y - 1.0).abs() <= spread + 1e-12);
        }
    }

    #[test]
    fn a_reading_at_the_shortest_range_is_stored_on_the_sensor_ring() {
        let mut memory = ObstacleMemory::default();
        seen(&mut memory, [FAR, FAR, 0.03, FAR, FAR, FAR], &Pose::default());
        assert_eq!(memory.points().len(), 1, "the arc collapses onto the sensor's origin");
        assert!((memory.points()[0].position - Point2::new(0.0, 0.1)).norm() < 1e-12);
    }

    #[test]
    fn far_readings_are_not_stored() {
        let mut memory = ObstacleMemory::default();
        seen(&mut memory, [0.35; 6], &Pose::default());
        assert!(memory.is_empty());
    }

    #[test]
    fn the_same_surface_seen_again_is_refreshed_not_duplicated() {
        let mut memory = ObstacleMemory::default();
        for _ in 0..100 {
            memory.advance(0.0);
            seen(&mut memory, [FAR, FAR, FAR, 0.2, FAR, FAR], &Pose::default());
        }
        assert_eq!(memory.points().len(), ARC_POINTS);
        assert!(memory.points().iter().all(|p| p.seen_cycle == 100));
    }

    #[test]
    fn points_are_forgotten_by_age_and_by_distance_travelled() {
        let cfg = MemoryConfig::default();
        let mut memory = ObstacleMemory::default();
        memory.insert(Point2::new(5.0, 5.0));
        for _ in 0..500 {
            memory.advance(0.0);
        }
        seen(&mut memory, [FAR; 6], &Pose::default());
        assert_eq!(memory.points().len(), 1, "5 s at 100 Hz is not yet too old");
        memory.advance(0.0);
        seen(&mut memory, [FAR; 6], &Pose::default());
        assert!(memory.is_empty(), "older than max_age_s");

        memory.insert(Point2::new(5.0, 5.0));
        memory.advance(cfg.max_travel_m + 0.01);
        seen(&mut memory, [FAR; 6], &Pose::default());
        assert!(memory.is_empty(), "travelled more than max_travel_m since seen");
    }

    /// Advances `memory` until the points it holds are no longer fresh.
    fn age_past_fresh(memory: &mut ObstacleMemory) {
        for _ in 0..=(FRESH_S / 0.01).ceil() as usize {
            memory.advance(0.0);
        }
    }

    #[test]
    fn a_fresh_point_in_the_core_of_another_sensors_open_reading_is_kept_and_the_sensor_named() {
        let model = BeamModel::new(&SensorFrames::new(0.1), &MemoryConfig::default(), 0.03, 0.01);
        let observe = |memory: &mut ObstacleMemory, distances: Distances, ignored: SensorSet, theta: f64| {
            let pose = Pose::new(0.0, 0.0, theta);
            memory.observe(&distances, ignored, &pose, &model, &mut Neighbourhood::new(0.5))
        };
        // S_3 sees a surface 0.15 m ahead; turned 30°, S_4 looks along the very same line.
        let seen = |memory: &mut ObstacleMemory| {
            observe(memory, [FAR, FAR, FAR, 0.15, FAR, FAR], SensorSet::EMPTY, 0.0);
            memory.points().len()
        };
        let turned = std::f64::consts::FRAC_PI_6;
        let mut memory = ObstacleMemory::default();
        let stored = seen(&mut memory);
        assert_eq!(observe(&mut memory, [FAR; 6], SensorSet::EMPTY, turned), SensorSet::EMPTY.with(4));
        assert_eq!(memory.points().len(), stored, "seen moments ago by S_3: kept");
        assert_eq!(
            observe(&mut memory, [FAR; 6], SensorSet::EMPTY.with(4), turned),
            SensorSet::EMPTY,
            "ignored"
        );
        // S_3 itself reading open space through it contradicts no other sensor.
        assert_eq!(observe(&mut memory, [FAR; 6], SensorSet::EMPTY, 0.0), SensorSet::EMPTY);
        // Once it is no longer fresh, S_4 clears it (and still names itself).
        let mut memory = ObstacleMemory::default();
        let stored = seen(&mut memory);
        age_past_fresh(&mut memory);
        assert_eq!(observe(&mut memory, [FAR; 6], SensorSet::EMPTY, turned), SensorSet::EMPTY.with(4));
        assert!(memory.points().len() < stored, "cleared");
        // A reading of a surface beyond it sees through it, fresh or not: cleared.
        let mut memory = ObstacleMemory::default();
        let stored = seen(&mut memory);
        assert_eq!(
            observe(&mut memory, [FAR, FAR, FAR, FAR, 0.25, FAR], SensorSet::EMPTY, turned),
            SensorSet::EMPTY
        );
        assert!(memory.points().len() < stored + ARC_POINTS, "the centre point cleared");
        // An ignored sensor's hit is not stored.
        let mut memory = ObstacleMemory::default();
        observe(&mut memory, [FAR, FAR, FAR, 0.2, FAR, FAR], SensorSet::EMPTY.with(3), 0.0);
        assert!(memory.is_empty());
    }

    #[test]
    fn a_far_reading_clears_the_points_its_beam_passes_through() {
        let mut memory = ObstacleMemory::default();
        // A phantom 0.15 m ahead of S_3, and a point beside the beam's cone.
        let axis = Vector2::new(SENSOR_ANGLES_RAD[3].cos(), SENSOR_ANGLES_RAD[3].sin());
        let origin = SensorFrames::new(0.1).origin(3);
        memory.insert(origin + axis * 0.15);
        memory.insert(origin + axis * 0.15 + Vector2::new(-axis.y, axis.x) * 0.05);
        age_past_fresh(&mut memory);
        seen(&mut memory, [FAR; 6], &Pose::default());
        assert_eq!(memory.points().len(), 1, "only the point inside the cone is cleared");
        // A reading that ends at the point does not clear it.
        let mut memory = ObstacleMemory::default();
        memory.insert(origin + axis * 0.15);
        seen(&mut memory, [FAR, FAR, FAR, 0.155, FAR, FAR], &Pose::default());
        let kept = origin + axis * 0.15;
        assert!(memory.points().iter().any(|p| (p.position - kept).norm() < 1e-12), "refreshed where it was");
        assert_eq!(memory.points().len(), ARC_POINTS);
    }

    /// A memory of `count` points around `centre` (as `observe_lists_the_neighbourhood…` needs
    /// them), stamped from `oldest` to `now`, left at cycle `now`.
    fn random_memory(
        next: &mut impl FnMut() -> f64,
        count: usize,
        centre: Point2<f64>,
        radius: f64,
        (oldest, now): (f64, u64),
    ) -> ObstacleMemory {
        let mut memory = ObstacleMemory::default();
        for k in 0..count {
            memory.cycle = (oldest + next() * (now as f64 + 1.0 - oldest)) as u64;
            let offset = match k % 4 {
                // Mirror images at the same squared distance, to the bit.
                0 | 1 => {
                    Vector2::new(if k % 4 == 0 { 0.1875 } else { -0.1875 }, 0.125 + (k / 4 % 8) as f64 / 64.0)
                }
                2 => Vector2::new(radius, 0.0),
                _ => {
                    let (r, a) = (0.23 + 0.5 * next(), 6.3 * next());
                    Vector2::new(a.cos(), a.sin()) * r
                }
            };
            memory.insert(centre + offset);
        }
        memory.cycle = now;
        memory
    }

    /// What a neighbourhood of `memory` within `radius` of `centre` must list: its offsets in the
    /// memory's order, and the first of the nearest.
    fn expected_neighbourhood(
        memory: &ObstacleMemory,
        centre: &Point2<f64>,
        radius: f64,
    ) -> (Vec<Vector2<f64>>, Option<Vector2<f64>>) {
        let listed: Vec<_> = memory
            .points()
            .iter()
            .map(|p| p.position - centre)
            .filter(|q| q.norm_squared() <= radius * radius)
            .collect();
        let nearest =
            listed.iter().copied().reduce(|a, b| if b.norm_squared() < a.norm_squared() { b } else { a });
        (listed, nearest)
    }

    #[test]
    fn observe_lists_the_neighbourhood_of_the_memory_it_leaves() {
        // Memories from empty to full, and full but for a few slots (so that it fills in the
        // middle of a cycle's hits), of points stale and fresh, some stamped this very cycle,
        // some on the radius, and nearest of all pairs of mirror images at the same squared
        // distance to the bit (the centre and their offsets are binary fractions): ties, decided
        // by the order the swap-removals leave. Readings clear points, refresh them and add hits;
        // at a full memory, readings too short to clear anything make every hit replace a point
        // in place, the hits at 0.25 m beyond the radius and the others within it. A third of the
        // runs list a neighbourhood wider than any beam reaches. What observe lists must be the
        // memory it leaves, in order, within the radius, and the first of the nearest.
        let (frames, cfg) = (SensorFrames::new(0.1), MemoryConfig::default());
        let model = BeamModel::new(&frames, &cfg, 0.03, 0.01);
        let mut next = crate::test_random::uniform(0x2545_f491_4f6c_dd1d_u64);
        let mut replacing = 0;
        for run in 0..400 {
            let radius = if run % 3 == 2 { 0.6 } else { 0.3 };
            let mut at_64th = || (next() * 64.0).floor() / 64.0 - 0.5;
            let centre = Point2::new(at_64th(), at_64th());
            let pose = Pose::new(centre.x, centre.y, 6.3 * next());
            let count = match run % 4 {
                0 => MEMORY_CAPACITY,
                1 => MEMORY_CAPACITY - (next() * 18.0) as usize,
                _ => (next() * MEMORY_CAPACITY as f64) as usize,
            };
            // With the age limit of 500 cycles, stamps before 200 are stale.
            let oldest = if run % 2 == 0 { 300.0 } else { 0.0 };
            let mut memory = random_memory(&mut next, count, centre, radius, (oldest, 700));
            let short = run % 8 == 0;
            let distances = std::array::from_fn(|_| {
                if short { 0.04 } else { [0.04, 0.12, 0.25, FAR][(next() * 4.0) as usize] }
            });
            let before: Vec<_> = memory.points().iter().map(|p| p.position).collect();
            let mut near = Neighbourhood::new(radius);
            memory.observe(&distances, SensorSet::EMPTY, &pose, &model, &mut near);
            if short {
                assert_eq!(memory.points().len(), MEMORY_CAPACITY);
                replacing += usize::from(memory.points().iter().any(|p| !before.contains(&p.position)));
            }
            let (listed, nearest) = expected_neighbourhood(&memory, &pose.position(), radius);
            assert_eq!(near.offsets(), listed, "run {run}");
            assert_eq!(near.nearest(), nearest, "run {run}");
            assert_eq!(near.nearest_distance_m(), nearest.map(|q| q.norm_squared().sqrt()), "run {run}");
        }
        assert_eq!(replacing, 50, "every short-reading run at a full memory replaced points");
    }

    #[test]
    fn a_replaced_point_leaves_the_nearest_exactly_as_a_new_pass_would() {
        let listed = || {
            let mut near = Neighbourhood::new(1.0);
            near.push(3, Vector2::new(0.2, 0.0));
            near.push(5, Vector2::new(0.5, 0.0));
            near
        };
        let replaced = |slot: usize, offset: Vector2<f64>| {
            let mut near = listed();
            near.replace(slot, offset);
            (near.nearest(), near.nearest_distance_m())
        };
        let d = |x: f64, y: f64| (Some(Vector2::new(x, y)), Some(Vector2::new(x, y).norm_squared().sqrt()));
        assert_eq!(replaced(1, Vector2::new(0.0, -0.2)), d(0.0, -0.2), "as near, and slot 1 comes before 3");
        assert_eq!(replaced(5, Vector2::new(0.0, 0.2)), d(0.2, 0.0), "as near, but slot 5 comes after 3");
        assert_eq!(replaced(7, Vector2::new(0.0, 0.1)), d(0.0, 0.1), "nearer");
        assert_eq!(replaced(3, Vector2::new(0.9, 0.0)), d(0.5, 0.0), "the nearest moved away: found again");
        assert_eq!(replaced(3, Vector2::new(2.0, 0.0)), d(0.5, 0.0), "the nearest left the radius");
        assert_eq!(replaced(5, Vector2::new(2.0, 0.0)), d(0.2, 0.0), "another left the radius");
        let mut near = listed();
        near.replace(3, Vector2::new(2.0, 0.0));
        near.replace(5, Vector2::new(2.0, 0.0));
        assert_eq!((near.nearest(), near.nearest_distance_m()), (None, None), "none left");
        let mut near = Neighbourhood::new(1.0);
        near.push(2, Vector2::new(0.5, 0.0));
        near.push(4, Vector2::new(0.2, 0.0));
        near.replace(2, Vector2::new(2.0, 0.0));
        assert_eq!(near.nearest(), Some(Vector2::new(0.2, 0.0)), "one before the nearest left");
    }

    #[test]
    fn the_neighbourhood_holds_only_the_points_within_its_radius_relative_to_the_centre() {
        let mut memory = ObstacleMemory::default();
        memory.insert(Point2::new(1.2, 1.0));
        memory.insert(Point2::new(2.0, 1.0));
        let near = around(&memory, &Point2::new(1.0, 1.0), 0.5);
        assert_eq!(near.offsets().len(), 1);
        assert!((near.offsets()[0] - Vector2::new(0.2, 0.0)).norm() < 1e-12);
        assert_eq!(near.nearest(), Some(near.offsets()[0]));
        memory.insert(Point2::new(0.9, 1.1));
        let near = around(&memory, &Point2::new(1.0, 1.0), 0.5);
        assert!((near.nearest().unwrap() - Vector2::new(-0.1, 0.1)).norm() < 1e-12, "the nearest of two");
        assert_eq!(around(&ObstacleMemory::default(), &Point2::origin(), 0.5).nearest(), None);
    }

    #[test]
    fn a_full_memory_gives_up_slots_to_new_hits_in_the_order_insert_would() {
        // Stamps with many ties, some from the current cycle, so that the order falls back.
        for current in [40, 1] {
            let mut memory = ObstacleMemory::default();
            for i in 0..MEMORY_CAPACITY {
                memory.cycle = (i as u64 * 7919) % 41;
                memory.insert(Point2::new(i as f64, 0.0));
            }
            memory.cycle = current;
            let (mut by_insert, mut evictions) = (memory, EvictionOrder::default());
            for k in 0..2 * SENSOR_COUNT * ARC_POINTS {
                let hit = Point2::new(-1.0, k as f64);
                let slot = evictions.next(&memory);
                memory.points[slot] = memory.stamp(hit, SensorSet::EMPTY);
                by_insert.insert(hit);
                assert_eq!(memory.points, by_insert.points, "hit {k} at cycle {current}");
            }
        }
    }

    /// Each beam's origin and unit axis in the base frame, seen from `pose`, computed on their
    /// own.
    fn beams_seen_from(frames: &SensorFrames, pose: &Pose) -> Vec<(Point2<f64>, Vector2<f64>)> {
        (0..SENSOR_COUNT)
            .map(|i| {
                let angle = pose.theta + SENSOR_ANGLES_RAD[i];
                (pose.isometry() * frames.origin(i), Vector2::new(angle.cos(), angle.sin()))
            })
            .collect()
    }

    /// Whether a beam's exact test clears `p`, the beams reading `distances`.
    fn exactly_cleared(beams: &[(Point2<f64>, Vector2<f64>)], distances: Distances, p: &Point2<f64>) -> bool {
        let cfg = MemoryConfig::default();
        let tan_half = cfg.beam_half_angle_deg.to_radians().tan();
        beams.iter().zip(distances).any(|((origin, axis), d)| {
            let end = d - cfg.clear_tolerance_m;
            let w = p - origin;
            let along = w.dot(axis);
            end * tan_half >= CLEAR_LATERAL_MARGIN_M
                && along > 0.0
                && along < end
                && w.perp(axis).abs() <= along * tan_half - CLEAR_LATERAL_MARGIN_M
        })
    }

    /// The arcs of hits the beams reading `distances` store, computed on their own.
    fn arc_hits(beams: &[(Point2<f64>, Vector2<f64>)], distances: Distances) -> Vec<Point2<f64>> {
        let cfg = MemoryConfig::default();
        let half = cfg.beam_half_angle_deg.to_radians();
        beams
            .iter()
            .zip(distances)
            .filter(|(_, d)| *d < cfg.max_hit_distance_m)
            .flat_map(|(&(origin, axis), d)| {
                let d = if d <= 0.03 { 0.0 } else { d };
                (0..ARC_POINTS).map(move |k| {
                    let across = 2.0 * k as f64 / (ARC_POINTS - 1) as f64 - 1.0;
                    origin + (Rotation2::new(across * half) * axis) * d
                })
            })
            .collect()
    }

    /// The points that lie farthest from `centre` for what they are, just inside: each cone's
    /// far corners, and each hit's merge disc's far edge.
    fn farthest_decided(
        beams: &[(Point2<f64>, Vector2<f64>)],
        distances: Distances,
        hits: &[Point2<f64>],
        centre: &Point2<f64>,
    ) -> Vec<Point2<f64>> {
        let cfg = MemoryConfig::default();
        let tan_half = cfg.beam_half_angle_deg.to_radians().tan();
        let far_corners = beams.iter().zip(distances).flat_map(|(&(origin, axis), d)| {
            let along = (d - cfg.clear_tolerance_m) * (1.0 - 1e-6);
            let lateral = along * tan_half - CLEAR_LATERAL_MARGIN_M * (1.0 + 1e-6);
            [-1.0, 1.0].map(|side| origin + axis * along + Vector2::new(-axis.y, axis.x) * (side * lateral))
        });
        let merge_edges =
            hits.iter().map(|h| h + (h - centre).normalize() * (cfg.merge_radius_m * (1.0 - 1e-6)));
        far_corners.chain(merge_edges).collect()
    }

    #[test]
    fn the_filters_spare_no_point_a_beam_clears_or_a_hit_refreshes() {
        // Points on a fine polar grid around a robot, out beyond every beam's reach, at headings
        // that put the sectors' edges at ever other places across the beams (0.1 rad does not
        // divide 22.5°), against readings that clear (far), hit (near) or both; and the points
        // that lie farthest from the robot's centre for what they are: each cone's far corners,
        // and each hit's merge disc's far edge. Each point is alone in its memory, so its fate
        // is decided by the beams and hits alone: cleared exactly when a beam's exact test
        // clears it, refreshed exactly when a hit lies within the merge radius.
        let (frames, cfg) = (SensorFrames::new(0.1), MemoryConfig::default());
        let model = BeamModel::new(&frames, &cfg, 0.03, 0.01);
        let centre = Point2::new(0.3, -0.2);
        let grid: Vec<Point2<f64>> = (0..45)
            .flat_map(|r| (0..240).map(move |a| (0.09 + 0.011 * r as f64, a as f64 * PI / 120.0 + 0.3)))
            .map(|(r, a)| centre + Vector2::new(a.cos(), a.sin()) * r)
            .collect();
        let readings = [[FAR; 6], [0.2, FAR, 0.05, FAR, 0.25, 0.12], [0.03; 6], [0.29; 6], [0.2999; 6]];
        for (heading, distances) in (0..16).flat_map(|k| readings.map(|d| (k as f64 * 0.1, d))) {
            let pose = Pose::new(centre.x, centre.y, heading);
            let beams = beams_seen_from(&frames, &pose);
            let hits = arc_hits(&beams, distances);
            let hit = |p: &Point2<f64>| {
                hits.iter().any(|h| (h - p).norm_squared() <= cfg.merge_radius_m * cfg.merge_radius_m)
            };
            let targeted = farthest_decided(&beams, distances, &hits, &centre);
            let (mut gone, mut refreshed) = (0, 0);
            for p in grid.iter().chain(&targeted) {
                let mut memory = ObstacleMemory::default();
                memory.insert(*p);
                age_past_fresh(&mut memory);
                // No neighbourhood to list: the beams' and hits' reach alone decide what is tested.
                memory.observe(&distances, SensorSet::EMPTY, &pose, &model, &mut Neighbourhood::new(0.0));
                let kept = memory.points().iter().find(|q| q.position == *p);
                let cleared = exactly_cleared(&beams, distances, p);
                assert_eq!(kept.is_none(), cleared, "{p} at heading {heading} with {distances:?}");
                if let Some(kept) = kept {
                    let fresh = kept.seen_cycle == memory.cycle();
                    assert_eq!(fresh, hit(p), "{p} at heading {heading} with {distances:?}");
                    refreshed += usize::from(fresh);
                }
                gone += usize::from(kept.is_none());
            }
            // Each reading set decides some points each way.
            assert!(gone > 0 || distances.iter().all(|d| *d < 0.1), "{distances:?}");
            assert!(refreshed > 0 || distances.iter().all(|d| *d >= cfg.max_hit_distance_m), "{distances:?}");
        }
    }

    #[test]
    fn a_full_memory_replaces_its_oldest_point() {
        let mut memory = ObstacleMemory::default();
        for i in 0..MEMORY_CAPACITY {
            memory.insert(Point2::new(i as f64, 10.0));
            memory.advance(0.0);
        }
        memory.insert(Point2::new(-1.0, -1.0));
        assert_eq!(memory.points().len(), MEMORY_CAPACITY);
        assert!(memory.points().iter().all(|p| p.position != Point2::new(0.0, 10.0)));
        assert!(memory.points().iter().any(|p| p.position == Point2::new(-1.0, -1.0)));
    }
}
