//! The operator's view of a running daemon (status) and a way to set its goal.

use std::time::Duration;

use detour_core::avoidance::Strategy;
use detour_interface::ipc::Channel;
use detour_interface::messages::{DaemonStatus, DurationStats, Goal, side_name};
use detour_interface::mode::Mode;
use serde_json::json;

use detour_interface::exit::ExitCode;
use detour_link::{IpcError, Link};
use detour_rt::monotonic_now_ns;

/// Why a `detourctl` command failed.
#[derive(Debug, thiserror::Error)]
pub enum CtlError {
    #[error(transparent)]
    Ipc(#[from] IpcError),
    #[error(
        "no status from detourd on namespace {0:?} within 2 s: is it running (`detourd --namespace {0}`), as this user? (each user has their own root path and prefix; another user's daemon is reached only with its DETOUR_IPC_ROOT / DETOUR_IPC_PREFIX, as that user)"
    )]
    NoDaemon(String),
    #[error(
        "not permitted to reach detourd on namespace {namespace:?}: {reason}; run as the daemon's user (e.g. `sudo -u detour detourctl …`)"
    )]
    NotPermitted { namespace: String, reason: String },
    #[error(
        "detourd on namespace {namespace:?} rejected the goal ({x}, {y}) (rejected goals: {rejected}); see its log for why"
    )]
    GoalRejected { namespace: String, x: f64, y: f64, rejected: u64 },
    #[error(
        "detourd on namespace {0:?} runs but did not take the goal within 2 s: it shows another goal (a newer one, or its connection to this publisher was not set up in time); try again"
    )]
    GoalNotTaken(String),
}

impl CtlError {
    pub fn exit_code(&self) -> ExitCode {
        match self {
            CtlError::Ipc(e) => e.exit_code(),
            CtlError::NotPermitted { .. } => ExitCode::NoPermission,
            CtlError::NoDaemon(_) | CtlError::GoalNotTaken(_) => ExitCode::Unavailable,
            CtlError::GoalRejected { .. } => ExitCode::Data,
        }
    }
}

/// Why attaching failed, when the cause is permissions: the runtime directory or a
/// shared-memory object of the prefix belongs to another user. `None` when it is not that.
pub fn permission_problem(root: &str, prefix: &str) -> Option<String> {
    use std::os::unix::fs::MetadataExt;
    let me = std::fs::metadata("/proc/self").ok()?.uid();
    let foreign = |path: &std::path::Path| {
        std::fs::metadata(path).ok().filter(|m| m.uid() != me && me != 0).map(|m| m.uid())
    };
    if let Some(owner) = foreign(std::path::Path::new(root)) {
        return Some(format!("the runtime directory {root} belongs to uid {owner}"));
    }
    let shm = std::fs::read_dir("/dev/shm").ok()?;
    shm.flatten().filter(|e| e.file_name().to_string_lossy().starts_with(prefix)).find_map(|e| {
        foreign(&e.path()).map(|owner| format!("{} belongs to uid {owner}", e.path().display()))
    })
}

const WAIT: Duration = Duration::from_secs(2);

/// The newest status of the daemon on the link's namespace.
pub fn read_status(link: &Link) -> Result<DaemonStatus, CtlError> {
    let subscriber = link.subscriber::<DaemonStatus>()?;
    let deadline = monotonic_now_ns() + WAIT.as_nanos() as u64;
    while monotonic_now_ns() < deadline {
        if let Some(status) = subscriber.latest()? {
            return Ok(status);
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    Err(CtlError::NoDaemon(link.namespace().to_owned()))
}

/// Publishes a goal and waits until the daemon's status shows it. A daemon must be running
/// first (else [`CtlError::NoDaemon`]); a rise of its `rejected_goal` count is a rejection.
/// The publisher keeps updating its connections while waiting, so the daemon's subscriber is
/// connected and receives the goal from the history even if it attached after the send.
pub fn set_goal(link: &Link, x: f64, y: f64) -> Result<DaemonStatus, CtlError> {
    let before = read_status(link)?;
    let publisher = link.publisher::<Goal>()?;
    let notifier = link.channel_notifier(Channel::Goal)?;
    let subscriber = link.subscriber::<DaemonStatus>()?;
    let now = monotonic_now_ns();
    // Goals are commands, not a stream: the timestamp serves as an ever-increasing seq.
    publisher.send(Goal { seq: now, timestamp_ns: now, x, y })?;
    let deadline = now + WAIT.as_nanos() as u64;
    while monotonic_now_ns() < deadline {
        // A daemon that attached after the send gets the goal from the history on connecting;
        // each notification wakes its goal intake for it.
        publisher.update_connections();
        notifier.notify();
        if let Some(s) = subscriber.latest()? {
            if s.has_goal == 1 && s.goal_x == x && s.goal_y == y {
                return Ok(s);
            }
            if s.rejected_goal > before.rejected_goal {
                let namespace = link.namespace().to_owned();
                return Err(CtlError::GoalRejected { namespace, x, y, rejected: s.rejected_goal });
            }
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    Err(CtlError::GoalNotTaken(link.namespace().to_owned()))
}

pub fn mode_name(status: &DaemonStatus) -> &'static str {
    Mode::from_wire(status.mode).map_or("unknown", Mode::name)
}

pub fn strategy_name(status: &DaemonStatus) -> &'static str {
    status.strategy().map_or("unknown", Strategy::name)
}

/// The mode, with the side of the boundary while following one.
fn mode_line(s: &DaemonStatus) -> String {
    match s.follow_side() {
        Some(side) => format!("{} (boundary on the {})", mode_name(s), side_name(Some(side))),
        None => mode_name(s).to_owned(),
    }
}

/// What the guarded strategy's memory and safety layer are doing; the handout's uses neither.
fn guard_lines(s: &DaemonStatus) -> [(&'static str, String); 2] {
    if s.strategy() == Some(Strategy::Handout) {
        let unused = || "not used by the handout strategy".to_owned();
        return [("Obstacle memory", unused()), ("Safety layer", unused())];
    }
    let clearance = s.clearance().map_or("no point near".to_owned(), |c| format!("clearance {c:.3} m"));
    [
        ("Obstacle memory", format!("{} points", s.remembered_points)),
        ("Safety layer", format!("{clearance}, speed x{:.2}", s.speed_scale)),
    ]
}

/// The measured mean loop rate, Hz: cycles run between the first and the latest release.
pub fn measured_rate_hz(status: &DaemonStatus) -> f64 {
    if status.uptime_ns == 0 {
        0.0
    } else {
        status.cycles.saturating_sub(1) as f64 * 1e9 / status.uptime_ns as f64
    }
}

/// A duration for humans: µs below a millisecond, ms above.
fn duration(ns: u64) -> String {
    match ns {
        0..1_000_000 => format!("{:.1} us", ns as f64 / 1e3),
        _ => format!("{:.2} ms", ns as f64 / 1e6),
    }
}

fn age(ns: u64) -> String {
    if ns == u64::MAX { "none yet".into() } else { duration(ns) }
}

fn percentiles(d: &DurationStats) -> String {
    format!(
        "p50 {}, p99 {}, p99.9 {}, max {}",
        duration(d.p50_ns),
        duration(d.p99_ns),
        duration(d.p999_ns),
        duration(d.max_ns)
    )
}

/// The status as `chronyc tracking`-style lines.
pub fn render(namespace: &str, s: &DaemonStatus) -> String {
    let nominal = 1e9 / s.period_ns.max(1) as f64;
    let goal = if s.has_goal == 1 { format!("({:.3}, {:.3}) m", s.goal_x, s.goal_y) } else { "none".into() };
    let [memory, safety] = guard_lines(s);
    let rows = [
        ("Namespace", namespace.to_owned()),
        ("Strategy", strategy_name(s).to_owned()),
        ("Mode", mode_line(s)),
        ("Goal", goal),
        ("Target", format!("({:.3}, {:.3}) m", s.target_x, s.target_y)),
        ("Distance to goal", format!("{:.4} m", s.goal_distance_m)),
        ("Rho / alpha", format!("{:.4} m / {:.4} rad", s.rho, s.alpha)),
        ("Command v / omega", format!("{:.3} m/s / {:.3} rad/s", s.v, s.omega)),
        ("Wheels realise", format!("forward {:.3} m/s, left {:.3} m/s", s.vx_m_s, s.vy_m_s)),
        ("Nearest obstacle", format!("{:.3} m", s.min_distance_m)),
        memory,
        safety,
        ("Loop rate", format!("{:.3} Hz (nominal {nominal:.3} Hz)", measured_rate_hz(s))),
        ("Release lateness", percentiles(&s.lateness)),
        ("Execution time", percentiles(&s.execution)),
        (
            "Deadline misses",
            format!("{} of {} cycles ({} releases skipped)", s.deadline_misses, s.cycles, s.missed_releases),
        ),
        ("Sample age", format!("IR {}, pose {}", age(s.ir_age_ns), age(s.pose_age_ns))),
        (
            "Rejected samples",
            format!("IR {}, pose {}, goal {}", s.rejected_ir, s.rejected_pose, s.rejected_goal),
        ),
        ("Stale events", s.stale_events.to_string()),
        ("Record", format!("{}, {} items dropped", s.record_state_name(), s.record_dropped)),
        ("IR sensors", s.sensor_faults().to_string()),
    ];
    rows.iter().map(|(k, v)| format!("{k:<18}: {v}\n")).collect()
}

fn stats_json(d: &DurationStats) -> serde_json::Value {
    json!({"min_ns": d.min_ns, "mean_ns": d.mean_ns, "p50_ns": d.p50_ns, "p99_ns": d.p99_ns, "p999_ns": d.p999_ns, "max_ns": d.max_ns})
}

/// The status as one JSON object.
pub fn to_json(namespace: &str, s: &DaemonStatus) -> serde_json::Value {
    let optional_age = |ns: u64| if ns == u64::MAX { serde_json::Value::Null } else { json!(ns) };
    json!({
        "namespace": namespace,
        "strategy": strategy_name(s),
        "mode": mode_name(s),
        "follow_side": s.follow_side().map(|side| side_name(Some(side))),
        "goal": if s.has_goal == 1 { json!([s.goal_x, s.goal_y]) } else { serde_json::Value::Null },
        "target": [s.target_x, s.target_y],
        "goal_distance_m": s.goal_distance_m,
        "rho": s.rho,
        "alpha": s.alpha,
        "v": s.v,
        "omega": s.omega,
        "vx_m_s": s.vx_m_s,
        "vy_m_s": s.vy_m_s,
        "min_distance_m": s.min_distance_m,
        "remembered_points": s.remembered_points,
        "clearance_m": s.clearance(),
        "speed_scale": s.speed_scale,
        "rate_hz": measured_rate_hz(s),
        "nominal_rate_hz": 1e9 / s.period_ns.max(1) as f64,
        "cycles": s.cycles,
        "deadline_misses": s.deadline_misses,
        "missed_releases": s.missed_releases,
        "lateness": stats_json(&s.lateness),
        "execution": stats_json(&s.execution),
        "ir_age_ns": optional_age(s.ir_age_ns),
        "pose_age_ns": optional_age(s.pose_age_ns),
        "rejected_ir": s.rejected_ir,
        "rejected_pose": s.rejected_pose,
        "rejected_goal": s.rejected_goal,
        "stale_events": s.stale_events,
        "record": s.record_state_name(),
        "record_dropped": s.record_dropped,
        "dead_sensors": s.sensor_faults().dead.iter().collect::<Vec<_>>(),
        "stuck_sensors": s.sensor_faults().stuck.iter().collect::<Vec<_>>(),
    })
}
