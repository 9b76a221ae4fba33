//! `detourctl --connect ENDPOINT`: the same requests over Zenoh, answered by a `detour-bridge`
//! on the robot's host (or anywhere in the bridges' network). `status` renders exactly as on
//! the robot (`crate::status`); `fleet` lists every robot whose bridge holds a presence token.

use std::path::Path;
use std::time::{Duration, Instant};

use detour_interface::exit::ExitCode;
use detour_interface::ipc::Channel;
use detour_interface::messages::{DaemonStatus, Goal};
use detour_interface::remote::{ALIVE_PATTERN, decode, encode, encoding, key, robot_of};
use zenoh::bytes::Encoding;
use zenoh::{Session, Wait};

use crate::status::measured_rate_hz;

/// How long a request waits for the network: connection, declarations, the answer.
const WAIT: Duration = Duration::from_secs(2);
/// Pause between two attempts while the new session learns the network's declarations.
const RETRY: Duration = Duration::from_millis(50);

/// Why a request over the network failed.
#[derive(Debug, thiserror::Error)]
pub enum RemoteError {
    #[error("invalid `--connect {endpoint}`: {source} (write e.g. tcp/192.0.2.7:7447)")]
    Endpoint { endpoint: String, source: zenoh::Error },
    #[error(
        "cannot read the Zenoh config file {path}: {source} (JSON5, as in docs/zenoh-tls-client.example.json5)"
    )]
    ZenohConfig { path: String, source: zenoh::Error },
    #[error(
        "cannot reach a bridge at {endpoint}: {source} (is detour-bridge listening there? see `[zenoh] listen` of its config; over tls/, --zenoh-config must give the CA and, with mTLS, a certificate the bridge accepts)"
    )]
    Connect { endpoint: String, source: zenoh::Error },
    #[error(
        "no bridge answered for robot {0:?} within 2 s: is its name right? `detourctl --connect … fleet` lists the robots"
    )]
    NoRobot(String),
    #[error("robot {robot:?}: {message}")]
    Answer { robot: String, message: String },
    #[error("robot {0:?} did not take the goal within 2 s (see its detourd log for a rejection)")]
    GoalNotTaken(String),
    #[error("the goal was refused by the bridge of robot {robot:?}: {reason}")]
    Refused { robot: String, reason: String },
    #[error("Zenoh request failed: {0}")]
    Zenoh(zenoh::Error),
}

impl RemoteError {
    pub fn exit_code(&self) -> ExitCode {
        match self {
            RemoteError::Endpoint { .. } => ExitCode::Usage,
            RemoteError::ZenohConfig { .. } => ExitCode::Config,
            RemoteError::Connect { .. } | RemoteError::NoRobot(_) | RemoteError::GoalNotTaken(_) => {
                ExitCode::Unavailable
            }
            RemoteError::Answer { .. } => ExitCode::Unavailable,
            RemoteError::Refused { .. } => ExitCode::NoPermission,
            RemoteError::Zenoh(_) => ExitCode::Software,
        }
    }
}

/// Where and how `detourctl` joins the network: `--connect` and `--zenoh-config`.
pub struct Network<'a> {
    pub endpoint: &'a str,
    /// A Zenoh JSON5 file read first (TLS client certificates, user/password); the endpoint,
    /// listening nowhere and scouting off are set on top, so the file cannot widen them.
    pub zenoh_config: Option<&'a Path>,
}

impl Network<'_> {
    /// Joins the network through `endpoint` as a peer that listens nowhere, with multicast
    /// scouting off: it reaches only the bridge named and the peers that bridge knows.
    pub fn connect(&self) -> Result<Session, RemoteError> {
        let endpoint = self.endpoint;
        let mut config = match self.zenoh_config {
            Some(path) => zenoh::Config::from_file(path)
                .map_err(|source| RemoteError::ZenohConfig { path: path.display().to_string(), source })?,
            None => zenoh::Config::default(),
        };
        let endpoints = serde_json::to_string(&[endpoint]).expect("a string serialises");
        let settings = [
            ("mode", "\"peer\"".to_owned()),
            ("listen/endpoints", "[]".to_owned()),
            ("connect/endpoints", endpoints),
            ("connect/timeout_ms", WAIT.as_millis().to_string()),
            ("connect/exit_on_failure", "true".to_owned()),
            ("scouting/multicast/enabled", "false".to_owned()),
        ];
        for (key, value) in settings {
            config
                .insert_json5(key, &value)
                .map_err(|source| RemoteError::Endpoint { endpoint: endpoint.to_owned(), source })?;
        }
        zenoh::open(config)
            .wait()
            .map_err(|source| RemoteError::Connect { endpoint: endpoint.to_owned(), source })
    }
}

/// Repeats `attempt` until it yields a value or `WAIT` passes: a session just opened learns
/// the bridges' queryables over a few round trips.
fn retry<T>(mut attempt: impl FnMut() -> Result<Option<T>, RemoteError>) -> Result<Option<T>, RemoteError> {
    let deadline = Instant::now() + WAIT;
    loop {
        if let Some(value) = attempt()? {
            return Ok(Some(value));
        }
        if Instant::now() >= deadline {
            return Ok(None);
        }
        std::thread::sleep(RETRY);
    }
}

/// A robot's status as its bridge last received it, with the robot's namespace.
pub struct RemoteStatus {
    pub robot: String,
    pub namespace: String,
    pub status: DaemonStatus,
}

/// Every status answering `selector` (one robot's key, or `detour/*/status`).
fn statuses(
    session: &Session,
    selector: &str,
) -> Result<Vec<Result<RemoteStatus, RemoteError>>, RemoteError> {
    let replies = session.get(selector).timeout(WAIT).wait().map_err(RemoteError::Zenoh)?;
    let mut found = Vec::new();
    while let Ok(reply) = replies.recv() {
        found.push(match reply.into_result() {
            Ok(sample) => {
                let robot = robot_of(sample.key_expr().as_str()).unwrap_or("?").to_owned();
                let namespace = sample
                    .attachment()
                    .and_then(|a| a.try_to_string().ok().map(|s| s.into_owned()))
                    .unwrap_or_default();
                let tag = sample.encoding().to_string();
                decode::<DaemonStatus>(&sample.payload().to_bytes(), Some(&tag))
                    .map(|status| RemoteStatus { robot: robot.clone(), namespace, status })
                    .map_err(|e| RemoteError::Answer { robot, message: e.to_string() })
            }
            Err(e) => Err(RemoteError::Answer {
                robot: robot_of(selector).unwrap_or("?").to_owned(),
                message: e.payload().try_to_string().map(|s| s.into_owned()).unwrap_or_default(),
            }),
        });
    }
    Ok(found)
}

/// The newest status of `robot`.
pub fn read_status(session: &Session, robot: &str) -> Result<RemoteStatus, RemoteError> {
    let selector = key(robot, Channel::Status);
    let mut last_error = None;
    let found = retry(|| {
        let mut answers = statuses(session, &selector)?;
        match answers.pop() {
            Some(Ok(status)) => Ok(Some(status)),
            Some(Err(e)) => {
                last_error = Some(e);
                Ok(None)
            }
            None => Ok(None),
        }
    })?;
    found.ok_or_else(|| last_error.unwrap_or_else(|| RemoteError::NoRobot(robot.to_owned())))
}

/// Asks `robot`'s bridge to forward a goal, then waits until the robot's status shows it.
pub fn set_goal(session: &Session, robot: &str, x: f64, y: f64) -> Result<DaemonStatus, RemoteError> {
    let selector = key(robot, Channel::Goal);
    // The bridge stamps the goal with its own host's clock; seq and timestamp are left 0.
    let goal = Goal { seq: 0, timestamp_ns: 0, x, y };
    let answered = retry(|| {
        let replies = session
            .get(&selector)
            .payload(encode(&goal).to_vec())
            .encoding(Encoding::APPLICATION_OCTET_STREAM.with_schema(encoding::<Goal>()))
            .timeout(WAIT)
            .wait()
            .map_err(RemoteError::Zenoh)?;
        Ok(replies.recv().ok().map(|reply| reply.into_result().map(|_| ())))
    })?;
    match answered {
        None => return Err(RemoteError::NoRobot(robot.to_owned())),
        Some(Err(e)) => {
            let reason = e.payload().try_to_string().map(|s| s.into_owned()).unwrap_or_default();
            return Err(RemoteError::Refused { robot: robot.to_owned(), reason });
        }
        Some(Ok(())) => {}
    }
    let taken = retry(|| {
        let s = read_status(session, robot)?.status;
        Ok((s.has_goal == 1 && s.goal_x == x && s.goal_y == y).then_some(s))
    })?;
    taken.ok_or_else(|| RemoteError::GoalNotTaken(robot.to_owned()))
}

/// One line of `fleet`.
pub struct FleetEntry {
    pub robot: String,
    pub status: Option<RemoteStatus>,
}

/// Every robot with a presence token, and its status when its bridge has one.
pub fn fleet(session: &Session) -> Result<Vec<FleetEntry>, RemoteError> {
    let mut robots = retry(|| {
        let replies =
            session.liveliness().get(ALIVE_PATTERN).timeout(WAIT).wait().map_err(RemoteError::Zenoh)?;
        let mut names = Vec::new();
        while let Ok(reply) = replies.recv() {
            if let Ok(sample) = reply.result()
                && let Some(robot) = robot_of(sample.key_expr().as_str())
            {
                names.push(robot.to_owned());
            }
        }
        Ok((!names.is_empty()).then_some(names))
    })?
    .unwrap_or_default();
    robots.sort();
    robots.dedup();
    let mut known: Vec<RemoteStatus> =
        statuses(session, &format!("{}/*/status", detour_interface::remote::KEY_ROOT))?
            .into_iter()
            .flatten()
            .collect();
    Ok(robots
        .into_iter()
        .map(|robot| {
            let status = known.iter().position(|s| s.robot == robot).map(|i| known.swap_remove(i));
            FleetEntry { robot, status }
        })
        .collect())
}

/// The fleet as a table: robot, namespace, strategy, mode, distance to goal, loop rate,
/// deadline misses.
pub fn render_fleet(entries: &[FleetEntry]) -> String {
    let mut out = format!(
        "{:<28} {:<14} {:<9} {:<16} {:>12} {:>12} {:>16}\n",
        "robot", "namespace", "strategy", "mode", "goal dist", "loop rate", "deadline misses"
    );
    for entry in entries {
        out += &match &entry.status {
            Some(r) => format!(
                "{:<28} {:<14} {:<9} {:<16} {:>10.3} m {:>9.2} Hz {:>16}\n",
                entry.robot,
                r.namespace,
                crate::status::strategy_name(&r.status),
                crate::status::mode_name(&r.status),
                r.status.goal_distance_m,
                measured_rate_hz(&r.status),
                r.status.deadline_misses
            ),
            None => format!("{:<28} {:<14} {:<9} {:<16}\n", entry.robot, "-", "-", "no status yet"),
        };
    }
    out
}

/// The fleet as one JSON array, for scripts.
pub fn fleet_json(entries: &[FleetEntry]) -> serde_json::Value {
    serde_json::Value::Array(
        entries
            .iter()
            .map(|e| {
                let mut v = e.status.as_ref().map_or_else(
                    || serde_json::json!({"status": null}),
                    |r| crate::status::to_json(&r.namespace, &r.status),
                );
                v["robot"] = serde_json::json!(e.robot);
                v
            })
            .collect(),
    )
}
