//! The recorded path as an SVG: obstacles, start, goal with its ±1 cm box, the path coloured
//! by the controller's mode (the guarded strategy's sub-modes each in their own colour), the
//! robot's body (disc and heading) every second and at the end, the obstacle points the
//! strategy remembers at the end, faded by age, and, after a collision, the six IR rays as they
//! were at that instant. A moving obstacle is drawn as its track, its outline where it was at
//! each body snapshot (faint) and where it was at the end (solid). The legend sits in a panel
//! beside the map, never on the data.

use std::path::{Path, PathBuf};

use detour_core::frames::{SENSOR_COUNT, SensorFrames};
use detour_core::kinematics::RobotGeometry;
use detour_interface::mode::Mode;
use detour_viz::memory_opacity;
use plotters::coord::Shift;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

use crate::map::RunMap;
use crate::record::{Recorder, Row};
use crate::scenario::Scenario;
use crate::simulation::{GOAL_BOX_M, Report};
use crate::world::{Obstacle, WorldObstacle};

/// Colour of the path in each mode.
fn mode_colour(mode: Mode) -> RGBColor {
    match mode {
        Mode::GoToGoal => RGBColor(31, 119, 180),
        Mode::Avoid => RGBColor(214, 39, 40),
        Mode::Escape => RGBColor(148, 103, 189),
        Mode::GoalReached => RGBColor(44, 160, 44),
        Mode::FollowBoundary => RGBColor(255, 127, 14),
        Mode::Scan => RGBColor(23, 190, 207),
        Mode::Arrive => RGBColor(140, 86, 75),
        _ => RGBColor(127, 127, 127),
    }
}

const OBSTACLE_COLOUR: RGBColor = RGBColor(90, 90, 90);
/// Obstacles are translucent so that the grid shows through them.
const OBSTACLE_OPACITY: f64 = 0.6;
const START_COLOUR: RGBColor = BLACK;
const START_DOT_PX: u32 = 5;
const GOAL_COLOUR: RGBColor = RGBColor(44, 160, 44);
const BODY_COLOUR: RGBColor = RGBColor(60, 60, 60);
const RAY_COLOUR: RGBColor = RGBColor(188, 189, 34);
const MEMORY_COLOUR: RGBColor = RGBColor(204, 25, 153);
const MOVING_COLOUR: RGBColor = RGBColor(0, 115, 115);
/// [`MEMORY_COLOUR`] at the opacity of a point about to be forgotten, over white.
const MEMORY_FAINT_COLOUR: RGBColor = RGBColor(240, 186, 224);
const MEMORY_DOT_PX: u32 = 2;
/// The dot at a heading line's or a ray's end.
const END_DOT_PX: u32 = 3;
/// Why a plot could not be drawn.
#[derive(Debug, thiserror::Error)]
#[error("cannot draw {path}: {message}; check that its directory exists and is writable")]
pub struct PlotError {
    pub path: PathBuf,
    /// The drawing back end's own words.
    pub message: String,
}

impl PlotError {
    fn drawing(path: &Path) -> impl FnOnce(Box<dyn std::error::Error>) -> Self {
        let path = path.to_path_buf();
        move |e| Self { path, message: e.to_string() }
    }
}

/// The body is drawn every this many seconds along the path.
const BODY_INTERVAL_S: f64 = 1.0;

/// Draws the run into an SVG file at `path`.
pub fn plot_run(
    path: &Path,
    scenario: &Scenario,
    recorder: &Recorder,
    report: &Report,
    robot: &RobotGeometry,
) -> Result<(), PlotError> {
    plot_map(path, &RunMap::of_run(scenario, recorder, report), recorder, robot)
}

/// Draws the rows of `recorder` on `map` into an SVG file at `path`.
pub fn plot_map(
    path: &Path,
    map: &RunMap<'_>,
    recorder: &Recorder,
    robot: &RobotGeometry,
) -> Result<(), PlotError> {
    draw(path, map, recorder, robot).map_err(PlotError::drawing(path))
}

fn draw(
    path: &Path,
    map: &RunMap<'_>,
    recorder: &Recorder,
    robot: &RobotGeometry,
) -> Result<(), Box<dyn std::error::Error>> {
    let rows = &recorder.rows;
    let collision_rays = match rows.last() {
        Some(last) if map.rays_at_end => rays(last, robot.sensor_ring_radius_m),
        _ => Vec::new(),
    };
    let hits =
        map.ir_hits_below_m.map_or_else(Vec::new, |below| ir_hits(rows, robot.sensor_ring_radius_m, below));
    let (x_range, y_range) = bounds(map, recorder, &collision_rays, &hits, robot.body_radius_m);
    let root = SVGBackend::new(path, (1100, 800)).into_drawing_area();
    root.fill(&WHITE)?;
    let (area, legend_panel) = root.split_horizontally(800);
    let mut chart = ChartBuilder::on(&area)
        .caption(&map.title, ("sans-serif", 20))
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(x_range, y_range)?;
    chart.configure_mesh().x_desc("x (m)").y_desc("y (m)").light_line_style(WHITE.mix(0.0)).draw()?;
    // Layers from the bottom up; each adds its legend entries.
    let mut legend = Vec::new();
    let standing: Vec<Obstacle> =
        map.obstacles.iter().filter(|o| o.motion.is_none()).map(|o| o.shape).collect();
    draw_obstacles(&mut chart, &standing, &mut legend)?;
    draw_moving(&mut chart, map.obstacles, recorder, &mut legend)?;
    draw_ir_hits(&mut chart, &hits, &mut legend)?;
    draw_path(&mut chart, rows, &mut legend)?;
    draw_memory(&mut chart, recorder, &mut legend)?;
    draw_bodies(&mut chart, rows, robot.body_radius_m, &mut legend)?;
    if !collision_rays.is_empty() {
        draw_rays(&mut chart, &collision_rays)?;
        legend.push(("IR rays at the collision".into(), Swatch::Line(RAY_COLOUR)));
    }
    draw_start_and_goal(&mut chart, map, &mut legend)?;
    draw_legend(&legend_panel, &legend)?;
    root.present()?;
    Ok(())
}

type Legend = Vec<(String, Swatch)>;
type Drawn = Result<(), Box<dyn std::error::Error>>;

/// Walls in the colour of the other obstacles, so that one legend entry stands for all.
fn draw_obstacles(chart: &mut Chart, obstacles: &[Obstacle], legend: &mut Legend) -> Drawn {
    let obstacle_colour = OBSTACLE_COLOUR.mix(OBSTACLE_OPACITY);
    for o in obstacles {
        draw_shape(chart, o, obstacle_colour, true)?;
    }
    if !obstacles.is_empty() {
        legend.push(("obstacle".into(), Swatch::Area(obstacle_colour)));
    }
    Ok(())
}

/// One obstacle's shape in `colour`, filled or as an outline.
fn draw_shape(chart: &mut Chart, o: &Obstacle, colour: RGBAColor, filled: bool) -> Drawn {
    let outline: Vec<(f64, f64)> = match *o {
        Obstacle::Circle { x, y, radius } => (0..=64)
            .map(|i| {
                let a = i as f64 / 64.0 * std::f64::consts::TAU;
                (x + radius * a.cos(), y + radius * a.sin())
            })
            .collect(),
        Obstacle::Box { .. } => o.corners().iter().chain(o.corners().first()).map(|p| (p.x, p.y)).collect(),
        Obstacle::Wall { x0, y0, x1, y1 } => {
            chart.draw_series(LineSeries::new([(x0, y0), (x1, y1)], colour.stroke_width(3)))?;
            return Ok(());
        }
    };
    if filled {
        chart.draw_series(std::iter::once(Polygon::new(outline, ShapeStyle::from(&colour).filled())))?;
    } else {
        chart.draw_series(std::iter::once(PathElement::new(outline, colour.stroke_width(1))))?;
    }
    Ok(())
}

/// Each moving obstacle: its track (where its reference point went), its outline at each body
/// snapshot, faint, and where it was at the end, solid.
fn draw_moving(
    chart: &mut Chart,
    obstacles: &[WorldObstacle],
    recorder: &Recorder,
    legend: &mut Legend,
) -> Drawn {
    if recorder.moving.is_empty() || recorder.rows.is_empty() {
        return Ok(());
    }
    let snapshots = body_snapshots(&recorder.rows);
    let last = recorder.rows.len() - 1;
    for (k, &index) in recorder.moving.iter().enumerate() {
        let spec = &obstacles[index];
        let at = |row: usize| {
            let now = recorder.moving_at(row).get(k).copied().unwrap_or_else(|| spec.shape.reference());
            spec.shape.translated(now - spec.shape.reference())
        };
        let track: Vec<(f64, f64)> =
            (0..=last).filter_map(|i| recorder.moving_at(i).get(k)).map(|p| (p.x, p.y)).collect();
        chart
            .draw_series(std::iter::once(PathElement::new(track, MOVING_COLOUR.mix(0.8).stroke_width(1))))?;
        for &row in &snapshots {
            draw_shape(chart, &at(row), MOVING_COLOUR.mix(0.45), false)?;
        }
        draw_shape(chart, &at(last), MOVING_COLOUR.mix(0.75), true)?;
    }
    legend.push(("moving obstacle: at the end, its track".into(), Swatch::Area(MOVING_COLOUR.mix(0.75))));
    legend.push(("(outline: where it was at each body)".into(), Swatch::Line(MOVING_COLOUR)));
    Ok(())
}

/// The rows at which the body is drawn: one every BODY_INTERVAL_S from the start.
fn body_snapshots(rows: &[Row]) -> Vec<usize> {
    let mut next_body_s = 0.0;
    let mut snapshots = Vec::new();
    for (i, row) in rows.iter().enumerate() {
        if row.time_s >= next_body_s {
            snapshots.push(i);
            next_body_s += BODY_INTERVAL_S;
        }
    }
    snapshots
}

/// The path, one segment per pair of rows, coloured by the mode of the earlier row.
fn draw_path(chart: &mut Chart, rows: &[Row], legend: &mut Legend) -> Drawn {
    for mode in Mode::ALL {
        let segments: Vec<_> = rows
            .windows(2)
            .filter(|w| w[0].mode == mode)
            .map(|w| {
                PathElement::new(
                    vec![(w[0].pose.x, w[0].pose.y), (w[1].pose.x, w[1].pose.y)],
                    mode_colour(mode).stroke_width(2),
                )
            })
            .collect();
        if segments.is_empty() {
            continue;
        }
        chart.draw_series(segments)?;
        legend.push((format!("path: {}", mode.name()), Swatch::Line(mode_colour(mode))));
    }
    Ok(())
}

/// What the strategy remembers at the end: the newest points solid, the oldest faint.
fn draw_memory(chart: &mut Chart, recorder: &Recorder, legend: &mut Legend) -> Drawn {
    let memory = &recorder.final_memory.points;
    if memory.is_empty() {
        return Ok(());
    }
    chart.draw_series(memory.iter().map(|p| {
        let opacity = memory_opacity(p.age_s, recorder.memory_max_age_s);
        Circle::new((p.x, p.y), MEMORY_DOT_PX, MEMORY_COLOUR.mix(opacity).filled())
    }))?;
    let remembered = format!("{} points remembered at the end", memory.len());
    legend.push((remembered, Swatch::Dot(MEMORY_COLOUR, MEMORY_DOT_PX)));
    let faint = Swatch::Dot(MEMORY_FAINT_COLOUR, MEMORY_DOT_PX);
    legend.push(("(faint: about to be forgotten)".into(), faint));
    Ok(())
}

/// The body every BODY_INTERVAL_S, faint, and at the end, solid: a disc and its heading, above
/// the path.
fn draw_bodies(chart: &mut Chart, rows: &[Row], radius: f64, legend: &mut Legend) -> Drawn {
    for i in body_snapshots(rows) {
        draw_body(chart, &rows[i], radius, BODY_COLOUR.mix(0.25))?;
    }
    if let Some(last) = rows.last() {
        draw_body(chart, last, radius, BODY_COLOUR.mix(0.9))?;
        legend.push((format!("body, every {BODY_INTERVAL_S} s and at the end"), Swatch::Line(BODY_COLOUR)));
    }
    Ok(())
}

/// The start as a dot, the goal (when there is one) as a cross in its ±1 cm box.
fn draw_start_and_goal(chart: &mut Chart, map: &RunMap<'_>, legend: &mut Legend) -> Drawn {
    chart.draw_series(std::iter::once(Circle::new(map.start, START_DOT_PX, START_COLOUR.filled())))?;
    legend.push(("start".into(), Swatch::Dot(START_COLOUR, START_DOT_PX)));
    let Some((gx, gy)) = map.goal else { return Ok(()) };
    chart.draw_series(std::iter::once(Cross::new((gx, gy), 6, GOAL_COLOUR.stroke_width(2))))?;
    let b = GOAL_BOX_M;
    chart.draw_series(std::iter::once(Rectangle::new(
        [(gx - b, gy - b), (gx + b, gy + b)],
        GOAL_COLOUR.stroke_width(1),
    )))?;
    legend.push(("goal, ±1 cm box".into(), Swatch::Cross(GOAL_COLOUR)));
    Ok(())
}

type Chart<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The robot's body at `row`: its outline in `colour` and its heading, a line from the centre
/// along x_R ending in a dot on the rim. The heading is solid whatever `colour`, and thin: it
/// mostly lies on the path ahead, which must still show beside it.
fn draw_body(
    chart: &mut Chart,
    row: &Row,
    radius: f64,
    colour: RGBAColor,
) -> Result<(), Box<dyn std::error::Error>> {
    let (x, y, theta) = (row.pose.x, row.pose.y, row.pose.theta);
    let outline: Vec<_> = (0..=48)
        .map(|i| {
            let a = i as f64 / 48.0 * std::f64::consts::TAU;
            (x + radius * a.cos(), y + radius * a.sin())
        })
        .collect();
    chart.draw_series(std::iter::once(PathElement::new(outline, colour.stroke_width(1))))?;
    let nose = (x + radius * theta.cos(), y + radius * theta.sin());
    let heading = BODY_COLOUR.mix(0.9);
    chart.draw_series(std::iter::once(PathElement::new(vec![(x, y), nose], heading.stroke_width(1))))?;
    chart.draw_series(std::iter::once(Circle::new(nose, END_DOT_PX, heading.filled())))?;
    Ok(())
}

/// An IR ray on the map: from its sensor's origin to the point it read.
type Ray = ((f64, f64), (f64, f64));

/// The IR rays at `row`: from each sensor's origin along its axis, as far as it read; a sensor
/// that read nothing has none.
fn rays(row: &Row, ring_radius_m: f64) -> Vec<Ray> {
    let frames = SensorFrames::new(ring_radius_m);
    let to_base = row.pose.isometry();
    (0..SENSOR_COUNT)
        .filter(|&i| row.distances[i].is_finite())
        .map(|i| {
            let from = to_base * frames.origin(i);
            let to = to_base * frames.measurement_point(i, row.distances[i]);
            ((from.x, from.y), (to.x, to.y))
        })
        .collect()
}

/// Each ray as a line ending in a dot.
fn draw_rays(chart: &mut Chart, rays: &[Ray]) -> Result<(), Box<dyn std::error::Error>> {
    for &(from, to) in rays {
        chart.draw_series(std::iter::once(PathElement::new(vec![from, to], RAY_COLOUR.stroke_width(2))))?;
        chart.draw_series(std::iter::once(Circle::new(to, END_DOT_PX, RAY_COLOUR.filled())))?;
    }
    Ok(())
}

/// The rows between two of which IR hits are drawn: 10 a second at the recording's 100 Hz,
/// enough to outline what the beams met without hiding the path.
const IR_HIT_EVERY_ROWS: usize = 10;

/// Where the beams met something nearer than `below_m`, every [`IR_HIT_EVERY_ROWS`] rows.
fn ir_hits(rows: &[Row], ring_radius_m: f64, below_m: f64) -> Vec<(f64, f64)> {
    let frames = &SensorFrames::new(ring_radius_m);
    rows.iter()
        .step_by(IR_HIT_EVERY_ROWS)
        .flat_map(|row| {
            let to_base = row.pose.isometry();
            (0..SENSOR_COUNT).filter(|&i| row.distances[i] < below_m).map(move |i| {
                let hit = to_base * frames.measurement_point(i, row.distances[i]);
                (hit.x, hit.y)
            })
        })
        .collect()
}

fn draw_ir_hits(chart: &mut Chart, hits: &[(f64, f64)], legend: &mut Legend) -> Drawn {
    if hits.is_empty() {
        return Ok(());
    }
    chart.draw_series(hits.iter().map(|&p| Circle::new(p, MEMORY_DOT_PX, RAY_COLOUR.mix(0.7).filled())))?;
    legend.push(("IR hits (where the beams met something)".into(), Swatch::Dot(RAY_COLOUR, MEMORY_DOT_PX)));
    Ok(())
}

/// A legend entry's swatch: the same kind of mark, in the same colour, as on the map.
enum Swatch {
    /// Paths, bodies and rays.
    Line(RGBColor),
    /// Obstacles (walls are drawn as thick lines of the same colour).
    Area(RGBAColor),
    /// The start and the remembered points: a dot of this radius, px.
    Dot(RGBColor, u32),
    /// The goal.
    Cross(RGBColor),
}

/// The legend, in its own panel beside the map: a swatch and a label per entry.
fn draw_legend(
    panel: &DrawingArea<SVGBackend, Shift>,
    entries: &[(String, Swatch)],
) -> Result<(), Box<dyn std::error::Error>> {
    let font = ("sans-serif", 14).into_font();
    for (i, (label, swatch)) in entries.iter().enumerate() {
        let y = 70 + 24 * i as i32;
        match *swatch {
            Swatch::Line(colour) => {
                panel.draw(&PathElement::new(vec![(8, y), (28, y)], colour.stroke_width(3)))?
            }
            Swatch::Area(colour) => {
                panel.draw(&Rectangle::new([(8, y - 6), (28, y + 6)], colour.filled()))?
            }
            Swatch::Dot(colour, radius) => panel.draw(&Circle::new((18, y), radius, colour.filled()))?,
            Swatch::Cross(colour) => panel.draw(&Cross::new((18, y), 6, colour.stroke_width(2)))?,
        }
        panel.draw(&Text::new(label.as_str(), (34, y - 7), font.clone()))?;
    }
    Ok(())
}

/// A square view around everything drawn, so metres look the same in x and y, with a margin
/// beyond the farthest point, ray end included, so that nothing ends on the edge.
fn bounds(
    map: &RunMap<'_>,
    recorder: &Recorder,
    rays: &[Ray],
    hits: &[(f64, f64)],
    body_radius_m: f64,
) -> (std::ops::Range<f64>, std::ops::Range<f64>) {
    let rows = &recorder.rows;
    let mut points: Vec<(f64, f64)> = std::iter::once(map.start).chain(map.goal).collect();
    points.extend(rows.iter().map(|r| (r.pose.x, r.pose.y)));
    points.extend(rays.iter().map(|&(_, to)| to));
    points.extend_from_slice(hits);
    let extent = |o: &Obstacle, points: &mut Vec<(f64, f64)>| match *o {
        Obstacle::Circle { x, y, radius } => {
            points.extend([(x - radius, y - radius), (x + radius, y + radius)])
        }
        Obstacle::Box { .. } => points.extend(o.corners().iter().map(|p| (p.x, p.y))),
        Obstacle::Wall { x0, y0, x1, y1 } => points.extend([(x0, y0), (x1, y1)]),
    };
    for o in map.obstacles {
        extent(&o.shape, &mut points);
    }
    for (k, &index) in recorder.moving.iter().enumerate() {
        let shape = map.obstacles[index].shape;
        for now in recorder.moving_positions.iter().filter_map(|row| row.get(k)) {
            extent(&shape.translated(now - shape.reference()), &mut points);
        }
    }
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for (x, y) in points {
        (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
    }
    let half = 0.5 * (x1 - x0).max(y1 - y0) + body_radius_m + 0.05;
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    (cx - half..cx + half, cy - half..cy + half)
}

/// A bar chart of success rate per bin: `bins` are (label, runs, reached).
pub fn success_rate(
    path: &Path,
    title: &str,
    x_label: &str,
    bins: &[(String, usize, usize)],
) -> Result<(), PlotError> {
    draw_success(path, title, x_label, bins).map_err(PlotError::drawing(path))
}

fn draw_success(
    path: &Path,
    title: &str,
    x_label: &str,
    bins: &[(String, usize, usize)],
) -> Result<(), Box<dyn std::error::Error>> {
    let root = SVGBackend::new(path, (800, 480)).into_drawing_area();
    root.fill(&WHITE)?;
    let labels: Vec<String> = bins.iter().map(|(l, n, _)| format!("{l} (n={n})")).collect();
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 20))
        .margin(15)
        .x_label_area_size(45)
        .y_label_area_size(50)
        .build_cartesian_2d((0..bins.len()).into_segmented(), 0.0..100.0)?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc("reached (%)")
        .x_label_formatter(&|v| match v {
            SegmentValue::CenterOf(i) => labels.get(*i).cloned().unwrap_or_default(),
            _ => String::new(),
        })
        .draw()?;
    chart.draw_series(bins.iter().enumerate().map(|(i, (_, n, ok))| {
        let rate = if *n == 0 { 0.0 } else { *ok as f64 / *n as f64 * 100.0 };
        let mut bar = Rectangle::new(
            [(SegmentValue::Exact(i), 0.0), (SegmentValue::Exact(i + 1), rate)],
            RGBColor(31, 119, 180).mix(0.8).filled(),
        );
        bar.set_margin(0, 0, 8, 8);
        bar
    }))?;
    root.present()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use detour_core::frames::Pose;
    use nalgebra::Point2;

    #[test]
    fn the_view_holds_every_ray_end_with_a_margin() {
        let mut distances = [0.8; SENSOR_COUNT];
        distances[3] = f64::INFINITY;
        let row = Row {
            time_s: 0.0,
            pose: Pose::new(0.0, 0.0, 0.3),
            odometry: Pose::new(0.0, 0.0, 0.3),
            contacts_at_fault: 0,
            contacts_struck: 0,
            wheels: [0.0; 3],
            mode: Mode::Avoid,
            distances,
            target: Point2::origin(),
            controller: None,
        };
        let rays = rays(&row, 0.1);
        assert_eq!(rays.len(), SENSOR_COUNT - 1, "a sensor that read nothing has no ray");
        let recorder = Recorder { rows: vec![row], ..Recorder::default() };
        let map = RunMap {
            title: String::new(),
            start: (0.0, 0.0),
            goal: Some((0.1, 0.0)),
            obstacles: &[],
            rays_at_end: true,
            ir_hits_below_m: None,
        };
        let (x, y) = bounds(&map, &recorder, &rays, &[], 0.1);
        for (_, (ex, ey)) in rays {
            let inside = x.start + 0.05 < ex && ex < x.end - 0.05 && y.start + 0.05 < ey && ey < y.end - 0.05;
            assert!(inside, "ray end ({ex}, {ey}) not well inside {x:?} × {y:?}");
        }
    }
}
