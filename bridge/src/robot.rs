//! One robot's bridge: an ordinary iceoryx2 peer on its namespace (it only subscribes, and
//! publishes goals when allowed), and its channels on Zenoh under `detour/<robot>/…`.
//!
//! Everything of one robot runs on one thread that polls its subscribers: the daemon's loop
//! never waits for the bridge (its publishers overwrite the oldest sample when a subscriber
//! lags, `enable_safe_overflow`), so a slow network, a slow bridge or a killed one costs the
//! robot nothing. Goals from the network pass at most `max_goals_per_second` ([`GoalRate`]):
//! a put is only held as the newest pending one (Zenoh's thread replaces it, counting the one
//! replaced), and the robot's thread forwards it when the interval allows; a query beyond the
//! rate is answered with the refusal at once. So a flood of goals costs a pointer swap each.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use detour_interface::ipc::{Channel, IpcConfig};
use detour_interface::messages::{DaemonStatus, Goal, IrSample, PoseSample, WheelCommand};
use detour_interface::remote::{self, WirePayload, alive_key, bridge_key, encode, encoding};
use detour_link::{IpcError, Link, Notifier, Publisher, Subscriber};
use serde_json::json;
use zenoh::bytes::Encoding;
use zenoh::handlers::FifoChannelHandler;
use zenoh::liveliness::LivelinessToken;
use zenoh::query::{Query, Queryable};
use zenoh::sample::Sample;
use zenoh::{Session, Wait};

use crate::config::RobotConfig;
use crate::goals::{GoalGate, GoalRate, Refusal};
use crate::live::LiveView;

/// How often the subscribers are polled: at most 1 ms added to the latency, about 1000
/// cheap wake-ups a second per robot.
pub const POLL: Duration = Duration::from_millis(1);
/// At most this many goal queries are answered per poll, so a flood of them cannot hold the
/// robot's thread (Zenoh's queue behind them holds the flooding peer back).
const GOAL_QUERIES_PER_POLL: usize = 64;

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
    /// Goals beyond `max_goals_per_second`: puts replaced by a newer one, queries refused.
    pub goals_rate_limited: AtomicU64,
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
    /// The notifier wakes the daemon's goal intake after each goal.
    goal_publisher: Option<(Publisher<Goal>, Notifier)>,
    gate: GoalGate,
    rate: GoalRate,
    /// The newest goal put not yet forwarded, left by Zenoh's thread.
    pending_put: Arc<Mutex<Option<Sample>>>,
    goal_queries: Queryable<FifoChannelHandler<Query>>,
    latest_status: Arc<Mutex<Option<DaemonStatus>>>,
    counters: Arc<Counters>,
    view: Option<LiveView>,
    _status_queryable: Queryable<()>,
    _bridge_queryable: Queryable<()>,
    _goal_puts: zenoh::pubsub::Subscriber<()>,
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
        let counters = Arc::new(Counters::default());
        let pending_put = Arc::new(Mutex::new(None));
        let goal_puts = hold_newest_put(session, &key_goal, &pending_put, &counters)
            .map_err(|e| zenoh_err(&key_goal, e))?;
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
            goal_publisher: robot
                .allow_goals
                .then(|| Ok((link.publisher()?, link.channel_notifier(Channel::Goal)?)))
                .transpose()
                .map_err(ipc_err)?,
            rate: GoalRate::new(robot.max_goals_per_second.get()),
            pending_put,
            name,
            key_goal,
            link,
            status,
            wheel_cmd,
            ir,
            pose,
            goal_queries,
            latest_status,
            counters,
            view,
            _status_queryable: status_queryable,
            _bridge_queryable: bridge_queryable,
            _goal_puts: goal_puts,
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
        self.forward_pending_put()?;
        for _ in 0..GOAL_QUERIES_PER_POLL {
            let Ok(Some(query)) = self.goal_queries.try_recv() else { break };
            let outcome = if self.rate.admit(detour_rt::monotonic_now_ns()) {
                let tag = query.encoding().map(ToString::to_string).unwrap_or_default();
                let bytes = query.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
                self.goal(&bytes, &tag)?
            } else {
                self.counters.goals_rate_limited.fetch_add(1, Ordering::Relaxed);
                Err(Refusal::RateLimited { robot: self.name.clone(), per_second: self.rate.per_second() }
                    .to_string())
            };
            let replied = match outcome {
                Ok(()) => query.reply(self.key_goal.as_str(), "forwarded").wait(),
                Err(refusal) => query.reply_err(refusal).wait(),
            };
            if let Err(e) = replied {
                tracing::warn!(robot = %self.name, error = %e, "cannot answer a goal query");
            }
        }
        Ok(())
    }

    /// Forwards the newest goal put, if there is one and the rate lets it pass. A put has no one
    /// to answer: the outcome is logged and counted.
    fn forward_pending_put(&mut self) -> Result<(), IpcError> {
        let sample = {
            let mut pending = self.pending_put.lock().expect("the goal lock is never poisoned");
            if pending.is_none() || !self.rate.admit(detour_rt::monotonic_now_ns()) {
                return Ok(());
            }
            pending.take()
        };
        if let Some(sample) = sample {
            let tag = sample.encoding().to_string();
            let _ = self.goal(&sample.payload().to_bytes(), &tag)?;
        }
        Ok(())
    }

    /// Forwards a goal from the network if the gate admits it; the refusal's text otherwise.
    fn goal(&mut self, bytes: &[u8], tag: &str) -> Result<Result<(), String>, IpcError> {
        let tag = (!tag.is_empty()).then_some(tag);
        match self.gate.admit(bytes, tag, detour_rt::monotonic_now_ns()) {
            Ok(goal) => {
                // The gate admits goals only when allowed, which is when the publisher exists.
                if let Some((publisher, notifier)) = &self.goal_publisher {
                    publisher.update_connections();
                    publisher.send(goal)?;
                    notifier.notify();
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

/// Declares the subscriber of goal puts on `key`: Zenoh's thread keeps the newest in `pending`
/// and counts the one it replaces as rate-limited.
fn hold_newest_put(
    session: &Session,
    key: &str,
    pending: &Arc<Mutex<Option<Sample>>>,
    counters: &Arc<Counters>,
) -> zenoh::Result<zenoh::pubsub::Subscriber<()>> {
    let (pending, counters) = (Arc::clone(pending), Arc::clone(counters));
    session
        .declare_subscriber(key.to_owned())
        .callback(move |sample| {
            let replaced = pending.lock().expect("the goal lock is never poisoned").replace(sample);
            if replaced.is_some() {
                counters.goals_rate_limited.fetch_add(1, Ordering::Relaxed);
            }
        })
        .wait()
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
    body["goals_rate_limited"] = json!(n(&counters.goals_rate_limited));
    if let Err(e) = query.reply(key, body.to_string()).encoding(Encoding::APPLICATION_JSON).wait() {
        tracing::warn!(key, error = %e, "cannot answer a counters query");
    }
}
