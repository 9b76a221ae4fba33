//! Ports in memory: what an in-process simulation and the loop's tests plug into
//! [`ControlLoop`](crate::control_loop::ControlLoop) instead of iceoryx2. Each inbox behaves
//! like a subscriber of its channel: it holds at most the channel's buffer size, and a full
//! inbox drops its oldest sample (iceoryx2's safe overflow). Buffers are allocated once. A
//! replay's inboxes ([`MemoryPorts::unbounded`]) keep every sample: each cycle gets exactly
//! the samples the record says the daemon received in it.

use std::collections::VecDeque;

use detour_interface::ipc::Channel;
use detour_interface::messages::{DaemonStatus, Goal, IrSample, PoseSample, WheelCommand};

use crate::ports::{PortError, Ports};

/// Samples waiting to be received, oldest first.
#[derive(Debug, Clone)]
pub struct Inbox<T> {
    buffer: VecDeque<T>,
    capacity: usize,
}

impl<T> Inbox<T> {
    fn for_channel(channel: Channel) -> Self {
        let capacity = channel.qos().subscriber_buffer_size;
        Self { buffer: VecDeque::with_capacity(capacity), capacity }
    }

    fn unbounded() -> Self {
        Self { buffer: VecDeque::new(), capacity: usize::MAX }
    }

    /// Delivers a sample, dropping the oldest waiting one when the inbox is full.
    pub fn push(&mut self, sample: T) {
        if self.buffer.len() == self.capacity {
            self.buffer.pop_front();
        }
        self.buffer.push_back(sample);
    }

    /// The newest waiting sample.
    pub fn newest(&self) -> Option<&T> {
        self.buffer.back()
    }

    fn drain(&mut self, accept: &mut dyn FnMut(T)) {
        self.buffer.drain(..).for_each(accept);
    }
}

/// What the loop published on one channel.
#[derive(Debug, Clone, Copy, Default)]
pub struct Outbox<T> {
    /// The newest message.
    pub last: Option<T>,
    /// How many messages were published.
    pub sent: u64,
}

impl<T: Copy> Outbox<T> {
    fn publish(&mut self, message: &T) {
        self.last = Some(*message);
        self.sent += 1;
    }
}

/// A robot's channels in memory.
#[derive(Debug, Clone)]
pub struct MemoryPorts {
    pub ir: Inbox<IrSample>,
    pub pose: Inbox<PoseSample>,
    pub goal: Inbox<Goal>,
    pub commands: Outbox<WheelCommand>,
    pub status: Outbox<DaemonStatus>,
}

impl Default for MemoryPorts {
    fn default() -> Self {
        Self {
            ir: Inbox::for_channel(Channel::Ir),
            pose: Inbox::for_channel(Channel::Pose),
            goal: Inbox::for_channel(Channel::Goal),
            commands: Outbox::default(),
            status: Outbox::default(),
        }
    }
}

impl MemoryPorts {
    /// Ports whose inboxes never drop a sample (and allocate as they grow): a replay's.
    pub fn unbounded() -> Self {
        Self {
            ir: Inbox::unbounded(),
            pose: Inbox::unbounded(),
            goal: Inbox::unbounded(),
            commands: Outbox::default(),
            status: Outbox::default(),
        }
    }
}

impl Ports for MemoryPorts {
    fn receive_ir(&mut self, accept: &mut dyn FnMut(IrSample)) -> Result<(), PortError> {
        self.ir.drain(accept);
        Ok(())
    }
    fn pending_ir_ns(&mut self) -> Result<Option<u64>, PortError> {
        Ok(self.ir.newest().map(|s| s.timestamp_ns))
    }
    fn receive_pose(&mut self, accept: &mut dyn FnMut(PoseSample)) -> Result<(), PortError> {
        self.pose.drain(accept);
        Ok(())
    }
    fn receive_goal(&mut self, accept: &mut dyn FnMut(Goal)) -> Result<(), PortError> {
        self.goal.drain(accept);
        Ok(())
    }
    fn publish_command(&mut self, command: &WheelCommand) -> Result<(), PortError> {
        self.commands.publish(command);
        Ok(())
    }
    fn publish_status(&mut self, status: &DaemonStatus) -> Result<(), PortError> {
        self.status.publish(status);
        Ok(())
    }
}
