//! The daemon's channels over iceoryx2, as the loop's [`Ports`].

use std::collections::VecDeque;

use detour_control::ports::{PortError, Ports};
use detour_interface::ipc::{Channel, IpcConfig, Payload};
use detour_interface::messages::{DaemonStatus, Goal, IrSample, PoseSample, WheelCommand};
use detour_link::{IpcError, Link, Listener, Publisher, Subscriber};

use crate::goal_intake::{GoalInbox, GoalIntake};
use crate::ir_wake::IrWake;

/// The daemon's channels over iceoryx2. Goals come from the [`GoalIntake`] thread: any local
/// user who may open the namespace can publish one, and a publisher whose memory cannot be
/// mapped would hold up the subscriber's `receive`. IR and pose have the robot's driver as
/// their publisher, and the command and status publishers connect to new subscribers inside
/// `send`: those stay on the loop (a command sent from another thread would reach the wheels
/// later every cycle), where iceoryx2 waits for no peer's memory
/// ([`REALTIME_PEER_TIMEOUT`](detour_link::link::REALTIME_PEER_TIMEOUT)) and a
/// [`PeerRetry`](detour_link::peer_retry::PeerRetry) thread retries, at most once a second, the
/// peers it could not connect.
pub struct IpcPorts {
    ir: HeldSubscriber<IrSample>,
    /// The IR driver's notifications: the loop sleeps until them when the driver sends them.
    ir_wake: IrWake,
    pose: Subscriber<PoseSample>,
    goal: GoalInbox,
    command: Publisher<WheelCommand>,
    status: Publisher<DaemonStatus>,
}

impl IpcPorts {
    /// Opens the channels; the command publisher first, so a second daemon is refused before
    /// it touches anything else. Goals arrive through a [`GoalIntake`] started on `ipc` and
    /// the link's namespace, which runs until the returned handle is stopped or dropped.
    pub fn open(link: &Link, ipc: &IpcConfig) -> Result<(Self, GoalIntake), IpcError> {
        let command = link.publisher()?;
        let status = link.publisher()?;
        let ir = HeldSubscriber::new(link.subscriber()?);
        let ir_wake = IrWake::new(optional_listener(link, Channel::Ir));
        let pose = link.subscriber()?;
        let (intake, goal) = GoalIntake::start(ipc, link.namespace())?;
        Ok((Self { ir, ir_wake, pose, goal, command, status }, intake))
    }
}

impl Ports for IpcPorts {
    fn receive_ir(&mut self, accept: &mut dyn FnMut(IrSample)) -> Result<(), PortError> {
        let mut newest = None;
        let drained = self.ir.drain(|sample| {
            newest = Some(sample.timestamp_ns);
            accept(sample);
        });
        self.ir_wake.saw(newest);
        drained.map_err(PortError::new)
    }
    fn pending_ir_ns(&mut self) -> Result<Option<u64>, PortError> {
        let newest = self.ir.hold_pending().map_err(PortError::new)?.map(|s| s.timestamp_ns);
        self.ir_wake.saw(newest);
        Ok(newest)
    }
    fn wait_ir_until_ns(&mut self, deadline_ns: u64) -> Option<bool> {
        self.ir_wake.wait_until_ns(deadline_ns)
    }
    fn receive_pose(&mut self, accept: &mut dyn FnMut(PoseSample)) -> Result<(), PortError> {
        self.pose.drain(accept).map_err(PortError::new)
    }
    fn receive_goal(&mut self, accept: &mut dyn FnMut(Goal)) -> Result<(), PortError> {
        self.goal.drain(accept);
        Ok(())
    }
    fn publish_command(&mut self, command: &WheelCommand) -> Result<(), PortError> {
        self.command.send(*command).map_err(PortError::new)
    }
    fn publish_status(&mut self, status: &DaemonStatus) -> Result<(), PortError> {
        self.status.send(*status).map_err(PortError::new)
    }
}

/// The listener of `channel`'s event, or `None` with a warning: without it the loop polls.
pub fn optional_listener(link: &Link, channel: Channel) -> Option<Listener> {
    link.channel_listener(channel)
        .inspect_err(
            |error| tracing::warn!(%error, "no wake-up event: polling for the channel's samples instead"),
        )
        .ok()
}

/// A subscriber that can look at what is waiting without consuming it, for wake-on-sample: it
/// takes the waiting samples from the port and holds them for the next drain. It holds at most
/// the channel's buffer, dropping the oldest as iceoryx2's safe overflow does, and never
/// allocates after it is made.
struct HeldSubscriber<T: Payload> {
    subscriber: Subscriber<T>,
    /// Taken from the port and not yet handed out, oldest first.
    held: VecDeque<T>,
}

impl<T: Payload> HeldSubscriber<T> {
    const CAPACITY: usize = T::CHANNEL.qos().subscriber_buffer_size;

    fn new(subscriber: Subscriber<T>) -> Self {
        Self { subscriber, held: VecDeque::with_capacity(Self::CAPACITY) }
    }

    /// Hands every sample since the last call to `accept`, oldest first: the held ones, then
    /// those waiting in the port.
    fn drain(&mut self, mut accept: impl FnMut(T)) -> Result<(), IpcError> {
        self.held.drain(..).for_each(&mut accept);
        self.subscriber.drain(accept)
    }

    /// Takes every sample waiting in the port into the held ones; returns the newest held.
    fn hold_pending(&mut self) -> Result<Option<T>, IpcError> {
        let held = &mut self.held;
        self.subscriber.drain(|sample| {
            if held.len() == Self::CAPACITY {
                held.pop_front();
            }
            held.push_back(sample);
        })?;
        Ok(held.back().copied())
    }
}
