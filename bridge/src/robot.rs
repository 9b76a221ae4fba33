//! One robot's bridge: an ordinary iceoryx2 peer on its namespace (it only subscribes, and
//! publishes goals when allowed), and its channels on Zenoh under `detour/<robot>/…`.
//!
//! Everything of one robot runs on one thread that polls its subscribers: the daemon's loop
//! never waits for the bridge (its publishers overwrite the oldest sample when a subscriber
//! lags, `enable_safe_overflow`), so a slow network, a slow bridge or a killed one costs the
//! robot nothing.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use detour_interface::ipc::{Channel, IpcConfig, IpcError, Link, Publisher, Subscriber};
use detour_interface::messages::{DaemonStatus, Goal, IrSample, PoseSample, WheelCommand};
use detour_interface::remote::{self, WirePayload, alive_key, bridge_key, encode, encoding};
use serde_json::json;
use zenoh::bytes::Encoding;
use zenoh::handlers::FifoChannelHandler;
use zenoh::liveliness::LivelinessToken;
use zenoh::query::{Query, Queryable};
use zenoh::sample::Sample;
use zenoh::{Session, Wait};

use crate::config::RobotConfig;
use crate::goals::GoalGate;
use crate::live::LiveView;

/// How often the subscribers are polled: at most 1 ms added to the latency, about 1000
/// cheap wake-ups a second per robot.
pub const POLL: Duration = Duration::from_millis(1);

/// Why a robot's bridge stopped.
#[derive(Debug, thiserror::Error)]
pub enum RobotError {
    #[error("robot {robot:?}: {source}")]
    Ipc { robot: String, source: IpcError },
    #[error("robot {robot:?}: cannot declare {what} on Zenoh: {source}")]
    Zenoh { robot: String, what: String, source: zenoh::Error },
}

/// What the bridge did for one robot, shown on query of `detour/<robot>/bridge`.
#[derive(Debug, Default)]
pub struct Counters {
    pub status: AtomicU64,
    pub wheel_cmd: AtomicU64,
    pub ir: AtomicU64,
    pub pose: AtomicU64,
    pub goals_forwarded: AtomicU64,
    pub goals_refused: AtomicU64,
}

/// One channel from iceoryx2 to Zenoh, every `every`-th sample.
struct Forward<T: WirePayload> {
    subscriber: Subscriber<T>,
    publisher: zenoh::pubsub::Publisher<'static>,
    every: u64,
    received: u64,
}

impl<T: WirePayload> Forward<T> {
    /// Publishes the samples received since the last call (decimated) and hands each to `tap`.
    fn pump(&mut self, counter: &AtomicU64, mut tap: impl FnMut(&T)) -> Result<(), IpcError> {
        self.subscriber.drain(|sample| {
            tap(&sample);
            self.received += 1;
            if self.received.is_multiple_of(self.every) {
                match self.publisher.put(encode(&sample)).wait() {
                    Ok(()) => {
                        counter.fetch_add(1, Ordering::Relaxed);
                    }
                    Err(e) => {
                        tracing::warn!(key = %self.publisher.key_expr(), error = %e, "Zenoh put failed")
                    }
                }
            }
        })
    }
}

/// The bridge of one robot, driven by [`RobotBridge::run`] on its own thread.
pub struct RobotBridge {
    name: String,
    key_goal: String,
    link: Link,
    status: Forward<DaemonStatus>,
    wheel_cmd: Forward<WheelCommand>,
    ir: Forward<IrSample>,
    pose: Forward<PoseSample>,
    /// Only when goals from the network are allowed: a read-only bridge holds no publisher.
    goal_publisher: Option<Publisher<Goal>>,
    gate: GoalGate,
    goal_puts: zenoh::pubsub::Subscriber<FifoChannelHandler<Sample>>,
    goal_queries: Queryable<FifoChannelHandler<Query>>,
    latest_status: Arc<Mutex<Option<DaemonStatus>>>,
    counters: Arc<Counters>,
    view: Option<LiveView>,
    _status_queryable: Queryable<()>,
    _bridge_queryable: Queryable<()>,
    _alive: LivelinessToken,
}

impl RobotBridge {
    /// Attaches to the robot's namespace and declares its keys; `view` also shows it in Foxglove.
    pub fn new(
        session: &Session,
        ipc: &IpcConfig,
        robot: &RobotConfig,
        view: Option<LiveView>,
    ) -> Result<Self, RobotError> {
        let name = robot.network_name();
        let ipc_err = |source| RobotError::Ipc { robot: name.clone(), source };
        let zenoh_err =
            |what: &str, source| RobotError::Zenoh { robot: name.clone(), what: what.into(), source };
        let link = Link::attach(ipc, &robot.namespace, "detour-bridge").map_err(ipc_err)?;
        let d = robot.decimate;
        macro_rules! forward {
            ($channel:expr, $every:expr, $ty:ty) => {{
                let key = remote::key(&name, $channel);
                let publisher = session
                    .declare_publisher(key.clone())
                    .encoding(Encoding::APPLICATION_OCTET_STREAM.with_schema(encoding::<$ty>()))
                    .wait()
                    .map_err(|e| zenoh_err(&key, e))?;
                Forward::<$ty> {
                    subscriber: link.subscriber().map_err(ipc_err)?,
                    publisher,
                    every: u64::from($every),
                    received: 0,
                }
            }};
        }
        let status = forward!(Channel::Status, d.status, DaemonStatus);
        let wheel_cmd = forward!(Channel::WheelCmd, d.wheel_cmd, WheelCommand);
        let ir = forward!(Channel::Ir, d.ir, IrSample);
        let pose = forward!(Channel::Pose, d.pose, PoseSample);
        let key_goal = remote::key(&name, Channel::Goal);
        let goal_puts =
            session.declare_subscriber(key_goal.clone()).wait().map_err(|e| zenoh_err(&key_goal, e))?;
        let goal_queries =
            session.declare_queryable(key_goal.clone()).wait().map_err(|e| zenoh_err(&key_goal, e))?;
        let latest_status = Arc::new(Mutex::new(None));
        let status_queryable = {
            let latest = Arc::clone(&latest_status);
            let namespace = robot.namespace.clone();
            let key = remote::key(&name, Channel::Status);
            session
                .declare_queryable(key.clone())
                .callback(move |query| reply_status(&query, &key, &namespace, &latest))
                .wait()
                .map_err(|e| zenoh_err("the status queryable", e))?
        };
        let counters = Arc::new(Counters::default());
        let bridge_queryable = {
            let counters = Arc::clone(&counters);
            let info = json!({"robot": name, "namespace": robot.namespace, "allow_goals": robot.allow_goals});
            let key = bridge_key(&name);
            session
                .declare_queryable(key.clone())
                .callback(move |query| reply_counters(&query, &key, &info, &counters))
                .wait()
                .map_err(|e| zenoh_err("the bridge queryable", e))?
        };
        let alive = session
            .liveliness()
            .declare_token(alive_key(&name))
            .wait()
            .map_err(|e| zenoh_err("the liveliness token", e))?;
        tracing::info!(robot = %name, namespace = %robot.namespace, allow_goals = robot.allow_goals, "serving robot");
        Ok(Self {
            gate: GoalGate {
                robot: name.clone(),
                allowed: robot.allow_goals,
                max_distance_m: robot.max_goal_distance_m,
            },
            goal_publisher: robot.allow_goals.then(|| link.publisher()).transpose().map_err(ipc_err)?,
            name,
            key_goal,
            link,
            status,
            wheel_cmd,
            ir,
            pose,
            goal_puts,
            goal_queries,
            latest_status,
            counters,
            view,
            _status_queryable: status_queryable,
            _bridge_queryable: bridge_queryable,
            _alive: alive,
        })
    }

    /// Polls until `shutdown` is set.
    pub fn run(mut self, shutdown: &AtomicBool) -> Result<(), RobotError> {
        while !shutdown.load(Ordering::Relaxed) {
            self.poll().map_err(|source| RobotError::Ipc { robot: self.name.clone(), source })?;
            std::thread::sleep(POLL);
        }
        tracing::info!(robot = %self.name, namespace = %self.link.namespace(), "stopped serving robot");
        Ok(())
    }

    fn poll(&mut self) -> Result<(), IpcError> {
        let c = &self.counters;
        let view = &mut self.view;
        let latest = &self.latest_status;
        self.status.pump(&c.status, |s| {
            *latest.lock().expect("the status lock is never poisoned") = Some(*s);
            if let Some(v) = view.as_mut() {
                v.status(s);
            }
        })?;
        self.wheel_cmd.pump(&c.wheel_cmd, |w| view.as_mut().map_or((), |v| v.wheel_cmd(w)))?;
        self.ir.pump(&c.ir, |ir| view.as_mut().map_or((), |v| v.ir(ir)))?;
        self.pose.pump(&c.pose, |p| view.as_mut().map_or((), |v| v.pose(p)))?;
        while let Ok(Some(sample)) = self.goal_puts.try_recv() {
            let tag = sample.encoding().to_string();
            // A put has no one to answer: the outcome is logged and counted.
            let _ = self.goal(&sample.payload().to_bytes(), &tag)?;
        }
        while let Ok(Some(query)) = self.goal_queries.try_recv() {
            let tag = query.encoding().map(ToString::to_string).unwrap_or_default();
            let bytes = query.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
            let replied = match self.goal(&bytes, &tag)? {
                Ok(()) => query.reply(self.key_goal.as_str(), "forwarded").wait(),
                Err(refusal) => query.reply_err(refusal).wait(),
            };
            if let Err(e) = replied {
                tracing::warn!(robot = %self.name, error = %e, "cannot answer a goal query");
            }
        }
        Ok(())
    }

    /// Forwards a goal from the network if the gate admits it; the refusal's text otherwise.
    fn goal(&mut self, bytes: &[u8], tag: &str) -> Result<Result<(), String>, IpcError> {
        let tag = (!tag.is_empty()).then_some(tag);
        match self.gate.admit(bytes, tag, detour_rt::monotonic_now_ns()) {
            Ok(goal) => {
                // The gate admits goals only when allowed, which is when the publisher exists.
                if let Some(publisher) = &self.goal_publisher {
                    publisher.update_connections();
                    publisher.send(goal)?;
                }
                self.counters.goals_forwarded.fetch_add(1, Ordering::Relaxed);
                tracing::info!(robot = %self.name, x = goal.x, y = goal.y, "goal from the network forwarded");
                Ok(Ok(()))
            }
            Err(refusal) => {
                let refused = self.counters.goals_refused.fetch_add(1, Ordering::Relaxed) + 1;
                tracing::warn!(robot = %self.name, refused, "goal from the network refused: {refusal}");
                Ok(Err(refusal.to_string()))
            }
        }
    }
}

/// Answers `detour/<robot>/status` with the newest status, its namespace as the attachment.
fn reply_status(query: &Query, key: &str, namespace: &str, latest: &Mutex<Option<DaemonStatus>>) {
    let status = *latest.lock().expect("the status lock is never poisoned");
    let replied = match status {
        Some(s) => query
            .reply(key, encode(&s).to_vec())
            .encoding(Encoding::APPLICATION_OCTET_STREAM.with_schema(encoding::<DaemonStatus>()))
            .attachment(namespace)
            .wait(),
        None => query.reply_err(format!("no status from detourd on namespace {namespace:?} yet")).wait(),
    };
    if let Err(e) = replied {
        tracing::warn!(key, error = %e, "cannot answer a status query");
    }
}

/// Answers `detour/<robot>/bridge` with the counters as JSON.
fn reply_counters(query: &Query, key: &str, info: &serde_json::Value, counters: &Counters) {
    let n = |a: &AtomicU64| a.load(Ordering::Relaxed);
    let mut body = info.clone();
    body["forwarded"] = json!({
        "status": n(&counters.status), "wheel_cmd": n(&counters.wheel_cmd),
        "ir": n(&counters.ir), "pose": n(&counters.pose),
    });
    body["goals_forwarded"] = json!(n(&counters.goals_forwarded));
    body["goals_refused"] = json!(n(&counters.goals_refused));
    if let Err(e) = query.reply(key, body.to_string()).encoding(Encoding::APPLICATION_JSON).wait() {
        tracing::warn!(key, error = %e, "cannot answer a counters query");
    }
}
