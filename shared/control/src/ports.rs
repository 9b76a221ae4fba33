//! The loop's channels: iceoryx2 in the daemon, memory in simulations and tests.

use std::error::Error;

use detour_interface::messages::{DaemonStatus, Goal, IrSample, PoseSample, WheelCommand};

/// The loop's channels. Receivers hand over every sample since the last call, oldest first.
pub trait Ports {
    fn receive_ir(&mut self, accept: &mut dyn FnMut(IrSample)) -> Result<(), PortError>;
    /// The timestamp of the newest IR sample waiting to be received, unvalidated, if any
    /// (wake-on-sample polls this, to tell its slot's sample from a late one of the slot
    /// before). It takes nothing from the next [`Ports::receive_ir`].
    fn pending_ir_ns(&mut self) -> Result<Option<u64>, PortError>;
    /// Sleeps until the IR publisher notifies ([`Channel::event_service_name`]) or the
    /// absolute CLOCK_MONOTONIC time `deadline_ns`, whichever comes first; returns whether it
    /// notified. `None` (the default, and ports without notifications) when the publisher does
    /// not notify: wake-on-sample then polls for the sample instead ([`crate::wake`]).
    ///
    /// [`Channel::event_service_name`]: detour_interface::ipc::Channel::event_service_name
    fn wait_ir_until_ns(&mut self, _deadline_ns: u64) -> Option<bool> {
        None
    }
    fn receive_pose(&mut self, accept: &mut dyn FnMut(PoseSample)) -> Result<(), PortError>;
    fn receive_goal(&mut self, accept: &mut dyn FnMut(Goal)) -> Result<(), PortError>;
    fn publish_command(&mut self, command: &WheelCommand) -> Result<(), PortError>;
    fn publish_status(&mut self, status: &DaemonStatus) -> Result<(), PortError>;
}

/// Why a port could not receive or send. It keeps the transport's own error as its source, so
/// the loop's log line shows that error's message. Errors are rare: boxing costs the steady
/// path nothing.
#[derive(Debug, thiserror::Error)]
#[error(transparent)]
pub struct PortError(Box<dyn Error + Send + Sync>);

impl PortError {
    pub fn new(source: impl Error + Send + Sync + 'static) -> Self {
        Self(Box::new(source))
    }
}
