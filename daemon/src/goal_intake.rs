//! Goals received on a thread of their own, so a real-time loop never waits on a goal peer.
//!
//! Anyone who may open the namespace can publish a goal (drivers, `detourctl`, a bridge), and
//! iceoryx2 sets up the connection to a new publisher inside the subscriber's `receive`: a
//! publisher whose shared memory cannot be mapped (another user's, a chmod-000 segment) makes
//! that call wait for iceoryx2's `creation_timeout`. [`GoalIntake`] therefore owns its own
//! iceoryx2 node and goal subscriber on a non-real-time thread (iceoryx2's ipc ports cannot
//! move between threads), and hands every goal it receives to the loop through a lock-free
//! queue allocated once ([`GoalInbox`]). The queue holds as many goals as the channel's
//! subscriber buffer and, like the subscriber with safe overflow, drops the oldest when full.
//! The intake neither validates nor chooses: the loop does both, as for goals in memory.
//!
//! The thread sleeps on the goal channel's event ([`Channel::event_service_name`]), which
//! `detourctl`, the bridge and the example drivers notify after each goal: it wakes for a goal
//! at once and costs nothing in between. It also looks every [`FALLBACK_POLL`] for goals of
//! publishers that do not notify.
//!
//! ```no_run
//! use detourd::goal_intake::GoalIntake;
//! use detour_interface::ipc::IpcConfig;
//!
//! let (intake, inbox) = GoalIntake::start(&IpcConfig::default(), "lab").unwrap();
//! // on the loop's thread, every cycle: never blocks, never allocates
//! inbox.drain(&mut |goal| println!("goal ({}, {})", goal.x, goal.y));
//! intake.stop();
//! ```

use std::io;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::sync_channel;
use std::thread::{Builder, JoinHandle};
use std::time::Duration;

use crossbeam_queue::ArrayQueue;

use detour_interface::ipc::{Channel, IpcConfig};
use detour_interface::messages::Goal;
use detour_link::{IpcError, Link, Listener, Subscriber};

/// How often the intake looks for goals when no publisher notifies: a goal of a publisher that
/// does not notify takes at most this long (plus a cycle) to reach the loop, little next to the
/// seconds a robot takes to drive to it.
pub const FALLBACK_POLL: Duration = Duration::from_millis(100);
/// The intake's iceoryx2 node name.
pub const NODE_NAME: &str = "detourd-goals";
/// The intake thread's name, in logs and errors.
const THREAD_NAME: &str = "goal-intake";

/// The loop's end: the goals received since the last [`GoalInbox::drain`], oldest first.
#[derive(Debug, Clone)]
pub struct GoalInbox {
    queue: Arc<ArrayQueue<Goal>>,
}

impl GoalInbox {
    /// A queue with room for the goal channel's subscriber buffer.
    fn new() -> Self {
        Self { queue: Arc::new(ArrayQueue::new(Channel::Goal.qos().subscriber_buffer_size)) }
    }

    /// Hands every waiting goal to `accept`, oldest first; lock-free, no allocation, no wait.
    pub fn drain(&self, accept: &mut dyn FnMut(Goal)) {
        while let Some(goal) = self.queue.pop() {
            accept(goal);
        }
    }

    /// Delivers a goal, dropping the oldest waiting one when the queue is full.
    fn push(&self, goal: Goal) {
        let _dropped = self.queue.force_push(goal);
    }
}

/// The intake thread; [`GoalIntake::stop`] (or dropping it) ends and joins it.
pub struct GoalIntake {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl GoalIntake {
    /// Attaches a node of its own to `namespace`, opens the goal subscriber and starts
    /// forwarding goals. Returns once the subscriber is open, or with the error that kept it
    /// from opening. The thread inherits the caller's scheduling: start it before the loop
    /// takes a real-time priority or a pinned CPU.
    pub fn start(ipc: &IpcConfig, namespace: &str) -> Result<(GoalIntake, GoalInbox), IpcError> {
        Self::start_with(ipc, namespace, |builder, body| builder.spawn(body))
    }

    /// [`GoalIntake::start`] with the thread started by `spawn` (tests make it fail).
    fn start_with(
        ipc: &IpcConfig,
        namespace: &str,
        spawn: impl FnOnce(Builder, Box<dyn FnOnce() + Send>) -> io::Result<JoinHandle<()>>,
    ) -> Result<(GoalIntake, GoalInbox), IpcError> {
        let inbox = GoalInbox::new();
        let stop = Arc::new(AtomicBool::new(false));
        let (opened, result) = sync_channel(1);
        let (ipc, namespace) = (ipc.clone(), namespace.to_owned());
        let (thread_inbox, thread_stop) = (inbox.clone(), Arc::clone(&stop));
        let thread = spawn(
            Builder::new().name(THREAD_NAME.into()),
            Box::new(move || {
                // iceoryx2's own patience for a peer's memory (1 s): on this thread a peer that
                // cannot be mapped delays goals only, and the loop keeps its period.
                let ports = Link::attach(&ipc, &namespace, NODE_NAME).and_then(|link| {
                    let subscriber = link.subscriber::<Goal>()?;
                    let listener = crate::ports::optional_listener(&link, Channel::Goal);
                    Ok((link, subscriber, listener))
                });
                let (_link, subscriber, listener) = match ports {
                    Ok(opened_ports) => {
                        let _ = opened.send(Ok(()));
                        opened_ports
                    }
                    Err(e) => {
                        let _ = opened.send(Err(e));
                        return;
                    }
                };
                forward(&subscriber, listener.as_ref(), &thread_inbox, &thread_stop);
            }),
        )
        .map_err(|source| IpcError::Thread { name: THREAD_NAME, source })?;
        let intake = GoalIntake { stop, thread: Some(thread) };
        match result.recv() {
            Ok(Ok(())) => Ok((intake, inbox)),
            Ok(Err(e)) => Err(e),
            Err(_) => Err(IpcError::ThreadEnded { name: THREAD_NAME }),
        }
    }

    /// Stops the thread and waits for it.
    pub fn stop(mut self) {
        self.end();
    }

    fn end(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

impl Drop for GoalIntake {
    fn drop(&mut self) {
        self.end();
    }
}

/// Moves goals from the subscriber to the inbox until `stop` is set, asleep until a publisher
/// notifies or [`FALLBACK_POLL`] has passed.
fn forward(subscriber: &Subscriber<Goal>, listener: Option<&Listener>, inbox: &GoalInbox, stop: &AtomicBool) {
    let mut failing = false;
    while !stop.load(Ordering::Relaxed) {
        match subscriber.drain(|goal| inbox.push(goal)) {
            Ok(()) => failing = false,
            Err(error) if !failing => {
                failing = true;
                tracing::warn!(%error, "cannot receive goals; retrying");
            }
            Err(_) => {}
        }
        let waited = listener.map(|l| l.wait(FALLBACK_POLL));
        if !matches!(waited, Some(Ok(_))) {
            std::thread::sleep(FALLBACK_POLL);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use detour_link::sandbox::Sandbox;

    #[test]
    fn the_inbox_drops_the_oldest_goal_when_full_like_the_subscriber() {
        let inbox = GoalInbox::new();
        let capacity = Channel::Goal.qos().subscriber_buffer_size as u64;
        for seq in 1..=capacity + 2 {
            inbox.push(Goal { seq, timestamp_ns: seq, x: 0.0, y: 0.0 });
        }
        let mut received = Vec::new();
        inbox.drain(&mut |g| received.push(g.seq));
        assert_eq!(received, (3..=capacity + 2).collect::<Vec<_>>());
        inbox.drain(&mut |_| panic!("drained twice"));
    }

    #[test]
    fn an_intake_whose_thread_cannot_start_is_an_error_that_says_what_to_do() {
        let sandbox = Sandbox::new("gi");
        let out_of_threads = |_: Builder, _: Box<dyn FnOnce() + Send>| Err(io::ErrorKind::WouldBlock.into());
        let error = GoalIntake::start_with(&sandbox.ipc(), "intake", out_of_threads).err().expect("refused");
        assert!(matches!(error, IpcError::Thread { name: "goal-intake", .. }), "{error:?}");
        assert!(error.to_string().contains("TasksMax="), "{error}");
        assert_eq!(error.exit_code(), detour_interface::exit::ExitCode::Software);
    }

    #[test]
    fn an_intake_whose_thread_ends_before_opening_is_an_error_not_a_panic() {
        let sandbox = Sandbox::new("gi");
        let never_runs = |builder: Builder, body: Box<dyn FnOnce() + Send>| {
            drop(body);
            builder.spawn(|| ())
        };
        let error = GoalIntake::start_with(&sandbox.ipc(), "intake", never_runs).err().expect("refused");
        assert!(matches!(error, IpcError::ThreadEnded { name: "goal-intake" }), "{error:?}");
        assert_eq!(error.exit_code(), detour_interface::exit::ExitCode::Software);
    }

    #[test]
    fn a_goal_published_and_notified_once_reaches_the_sleeping_intake() {
        let sandbox = Sandbox::new("gi");
        let (intake, inbox) = GoalIntake::start(&sandbox.ipc(), "intake").unwrap();
        let link = Link::attach(&sandbox.ipc(), "intake", "publisher").unwrap();
        let (publisher, notifier) =
            (link.publisher::<Goal>().unwrap(), link.channel_notifier(Channel::Goal).unwrap());
        // Let the intake go to sleep on its listener, then publish one goal and notify once.
        publisher.update_connections();
        std::thread::sleep(FALLBACK_POLL * 3);
        publisher.send(Goal { seq: 1, timestamp_ns: 1, x: 0.1, y: 0.2 }).unwrap();
        notifier.notify();
        let mut looks = 0;
        let mut received = None;
        while received.is_none() && looks < 1000 {
            std::thread::sleep(FALLBACK_POLL / 100);
            inbox.drain(&mut |g| received = Some(g.seq));
            looks += 1;
        }
        assert_eq!(received, Some(1));
        intake.stop();
    }

    #[test]
    fn goals_published_on_the_channel_reach_the_inbox() {
        let sandbox = Sandbox::new("gi");
        let (intake, inbox) = GoalIntake::start(&sandbox.ipc(), "intake").unwrap();
        let link = Link::attach(&sandbox.ipc(), "intake", "publisher").unwrap();
        let publisher = link.publisher::<Goal>().unwrap();
        let goal = Goal { seq: 7, timestamp_ns: 42, x: 0.5, y: -0.2 };
        let mut received = None;
        for _ in 0..2000 {
            publisher.update_connections();
            publisher.send(goal).unwrap();
            inbox.drain(&mut |g| received = Some(g));
            if received.is_some() {
                break;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        assert_eq!(received.map(|g| (g.seq, g.x, g.y)), Some((7, 0.5, -0.2)));
        intake.stop();
    }
}
