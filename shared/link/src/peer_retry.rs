//! Peers a real-time loop's ports could not connect, retried off the loop's thread.
//!
//! iceoryx2 connects a port to new peers inside `send` and `receive`, on the loop's thread,
//! each time the peer list changes, and retries then every peer it could not connect. A
//! real-time link lets it wait for no peer ([`REALTIME_PEER_TIMEOUT`](crate::link::REALTIME_PEER_TIMEOUT)),
//! so a peer whose memory cannot be mapped costs one failed `open` per change. A legitimate peer
//! can fail too, when it is caught while still initialising its memory, and iceoryx2 would not
//! try it again until the list changes for another reason. [`PeerRetry`] changes it: at most
//! once a second, for each channel where a port of the link recorded a failure
//! ([`FailedConnections`]), its thread adds a port of its own (a subscriber beside a publisher,
//! a publisher beside a subscriber) and drops it again, so the loop's port retries its
//! unconnected peers at its next `send` or `receive`, with no wait. A channel whose retries
//! keep failing (a peer that can never be mapped) is retried ever less often, up to once every
//! [`MAX_RETRY_INTERVAL`], and logged at each retry, so no local user can flood the log. The
//! port takes one of the channel's slots while it exists (microseconds): a peer that needs the
//! last slot at that moment is refused and must try again.

use std::collections::HashSet;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::link::{FailedConnections, IpcError, Link};
use crate::planted::{Planted, planted};
use detour_interface::ipc::{CHANNELS, Channel, IpcConfig, Payload};
use detour_interface::messages::{DaemonStatus, Goal, IrSample, PoseSample, WheelCommand};

/// How often failed connections are retried at most.
pub const RETRY_INTERVAL: Duration = Duration::from_secs(1);
/// The longest wait between retries of a channel whose retries keep failing: the interval
/// doubles from [`RETRY_INTERVAL`] after each retry that left a failure behind.
pub const MAX_RETRY_INTERVAL: Duration = Duration::from_secs(64);
/// The retry thread's iceoryx2 node name.
pub const NODE_NAME: &str = "detourd-retry";

/// The retry thread; [`PeerRetry::stop`] (or dropping it) ends and joins it.
pub struct PeerRetry {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl PeerRetry {
    /// Starts retrying the failures recorded in `failed` on `namespace`. The thread attaches
    /// a node of its own and inherits the caller's scheduling: start it before the loop takes
    /// a real-time priority or a pinned CPU.
    pub fn start(
        ipc: &IpcConfig,
        namespace: &str,
        failed: Arc<FailedConnections>,
    ) -> Result<PeerRetry, IpcError> {
        let stop = Arc::new(AtomicBool::new(false));
        let (ipc, namespace, thread_stop) = (ipc.clone(), namespace.to_owned(), Arc::clone(&stop));
        let thread = std::thread::Builder::new()
            .name("peer-retry".into())
            .spawn(move || retry(&ipc, &namespace, &failed, &thread_stop))
            .map_err(|source| IpcError::Thread { name: "peer-retry", source })?;
        Ok(PeerRetry { stop, thread: Some(thread) })
    }

    /// Stops the thread and waits for it.
    pub fn stop(mut self) {
        self.end();
    }

    fn end(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            thread.thread().unpark();
            let _ = thread.join();
        }
    }
}

impl Drop for PeerRetry {
    fn drop(&mut self) {
        self.end();
    }
}

/// When one channel is retried next, backing off while its retries keep failing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Backoff {
    interval: Duration,
    next: Instant,
}

impl Backoff {
    fn new(now: Instant) -> Self {
        Self { interval: RETRY_INTERVAL, next: now }
    }

    fn due(&self, now: Instant) -> bool {
        now >= self.next
    }

    /// After a retry at `now`: the next one waits twice as long as this one did (capped).
    fn retried(&mut self, now: Instant) {
        self.next = now + self.interval;
        self.interval = (self.interval * 2).min(MAX_RETRY_INTERVAL);
    }

    /// A due channel that recorded no failure: its peers are connected; start afresh.
    fn settled(&mut self, now: Instant) {
        *self = Self::new(now);
    }
}

/// Every [`RETRY_INTERVAL`] until `stop`: one port added and dropped on each due channel that
/// recorded a failure. The node is attached on the first failure, so a daemon whose peers all
/// connect never opens it. A retry that could not be made leaves the failure recorded.
fn retry(ipc: &IpcConfig, namespace: &str, failed: &FailedConnections, stop: &AtomicBool) {
    let mut link = None;
    let mut backoff = CHANNELS.map(|_| Backoff::new(Instant::now()));
    let mut reported = HashSet::new();
    while pause(stop) {
        let now = Instant::now();
        let mut retried = false;
        for (channel, backoff) in CHANNELS.into_iter().zip(&mut backoff) {
            if !backoff.due(now) {
                continue;
            }
            if !failed.take(channel) {
                backoff.settled(now);
                continue;
            }
            if link.is_none() {
                link = Link::attach(ipc, namespace, NODE_NAME)
                    .inspect_err(|error| tracing::warn!(%error, "cannot attach to retry failed connections"))
                    .ok();
            }
            let Some(link) = &link else {
                failed.record(channel);
                break;
            };
            let service = channel.service_name(namespace);
            tracing::warn!(
                %service,
                next_retry_s = backoff.interval.as_secs(),
                "a peer could not be connected (its shared memory cannot be mapped, or was not ready); retrying"
            );
            if let Err(error) = nudge(link, channel) {
                tracing::warn!(%service, %error, "cannot change the peer list to retry");
                failed.record(channel);
            }
            backoff.retried(now);
            retried = true;
        }
        if retried {
            report_planted(ipc, &mut reported);
        }
    }
}

/// At most this many planted objects are named per round of retries; the rest are counted.
const PLANTED_NAMED_PER_RETRY: usize = 4;

/// Names, once each while it exists, the prefix's shared-memory objects another user created:
/// the likely reason a peer cannot be connected, which only root can remove.
fn report_planted(ipc: &IpcConfig, reported: &mut HashSet<Planted>) {
    let Ok((_, prefix)) = ipc.resolved() else { return };
    let present = planted(&prefix);
    reported.retain(|object| present.contains(object));
    let new: Vec<Planted> = present.into_iter().filter(|object| !reported.contains(object)).collect();
    for object in new.iter().take(PLANTED_NAMED_PER_RETRY) {
        tracing::warn!(
            path = %object.path.display(),
            owner = object.owner,
            "another user created this shared-memory object under the robot's prefix; iceoryx2 refuses it, so the peers it names stay unconnected until root deletes it (`sudo rm {}`)",
            object.path.display()
        );
    }
    if new.len() > PLANTED_NAMED_PER_RETRY {
        tracing::warn!(
            more = new.len() - PLANTED_NAMED_PER_RETRY,
            "more shared-memory objects of the robot's prefix belong to other users (named at later retries)"
        );
    }
    reported.extend(new.into_iter().take(PLANTED_NAMED_PER_RETRY));
}

/// Waits one [`RETRY_INTERVAL`], or until [`PeerRetry::end`] unparks it; false once stopped.
fn pause(stop: &AtomicBool) -> bool {
    let until = Instant::now() + RETRY_INTERVAL;
    while !stop.load(Ordering::Relaxed) {
        let left = until.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return true;
        }
        std::thread::park_timeout(left);
    }
    false
}

/// Adds a port to `channel`'s peer list and drops it: the other side of what the loop holds.
fn nudge(link: &Link, channel: Channel) -> Result<(), IpcError> {
    fn subscribe<T: Payload>(link: &Link) -> Result<(), IpcError> {
        link.subscriber::<T>().map(drop)
    }
    fn publish<T: Payload>(link: &Link) -> Result<(), IpcError> {
        link.publisher::<T>().map(drop)
    }
    match channel {
        Channel::Ir => publish::<IrSample>(link),
        Channel::Pose => publish::<PoseSample>(link),
        // Goals are taken by the goal intake, whose link is not real-time and records no
        // failure; the arm keeps the match total.
        Channel::Goal => publish::<Goal>(link),
        Channel::WheelCmd => subscribe::<WheelCommand>(link),
        Channel::Status => subscribe::<DaemonStatus>(link),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sandbox::Sandbox;
    use std::os::unix::fs::PermissionsExt;
    use std::path::Path;

    /// Sets the mode of each shared-memory object in `names`; returns the modes they had.
    fn set_mode(names: &[String], mode: impl Fn(usize) -> u32) -> Vec<u32> {
        let path = |name: &String| Path::new("/dev/shm").join(name);
        let before = names.iter().map(|n| std::fs::metadata(path(n)).unwrap().permissions().mode()).collect();
        for (i, name) in names.iter().enumerate() {
            std::fs::set_permissions(path(name), std::fs::Permissions::from_mode(mode(i))).unwrap();
        }
        before
    }

    #[test]
    fn retries_that_keep_failing_back_off_to_the_longest_interval_and_start_afresh_once_settled() {
        let start = Instant::now();
        let mut backoff = Backoff::new(start);
        assert!(backoff.due(start));
        let mut at = start;
        let mut waits = Vec::new();
        for _ in 0..9 {
            backoff.retried(at);
            waits.push((backoff.next - at).as_secs());
            assert!(!backoff.due(at));
            at = backoff.next;
        }
        assert_eq!(waits, [1, 2, 4, 8, 16, 32, 64, 64, 64]);
        backoff.settled(at);
        assert_eq!(backoff, Backoff::new(at));
    }

    #[test]
    fn a_subscriber_the_real_time_publisher_could_not_connect_is_connected_once_its_memory_is_readable() {
        let sandbox = Sandbox::new("pr");
        let realtime = Link::attach_realtime(&sandbox.ipc(), "retry", "loop").unwrap();
        let publisher = realtime.publisher::<WheelCommand>().unwrap();
        let peer = Link::attach(&sandbox.ipc(), "retry", "peer").unwrap();
        let existing = sandbox.shm_objects();
        let subscriber = peer.subscriber::<WheelCommand>().unwrap();
        let connection: Vec<_> =
            sandbox.shm_objects().into_iter().filter(|n| !existing.contains(n)).collect();
        assert!(!connection.is_empty(), "the subscriber made no connection segment");
        // Unreadable, as while iceoryx2 initialises it: the publisher gives up at once.
        let modes = set_mode(&connection, |_| 0o000);
        let command = WheelCommand { seq: 3, ..WheelCommand::default() };
        publisher.send(command).unwrap();
        set_mode(&connection, |i| modes[i]);
        publisher.send(command).unwrap();
        assert!(subscriber.latest().unwrap().is_none(), "connected without a change of the peer list");
        let retry = PeerRetry::start(&sandbox.ipc(), "retry", realtime.failed_connections()).unwrap();
        let mut received = None;
        for _ in 0..500 {
            publisher.send(command).unwrap();
            received = subscriber.latest().unwrap();
            if received.is_some() {
                break;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        retry.stop();
        assert_eq!(received.map(|c| c.seq), Some(3), "the retry never connected the subscriber");
    }
}
