//! Whether the IR driver notifies, and the loop's sleep until it does.
//!
//! A driver that notifies the IR channel's event after each sample lets the loop sleep until
//! the sample instead of polling for it ([`detour_control::wake`]). Whether it does is learned
//! from the samples themselves: the driver notifies when a notification came between the
//! sample before and this one (it notifies after publishing, so the notification of a sample
//! found by polling arrives after it was found). A driver that stops notifying is polled for
//! again from its next sample on; one that starts is slept for from its next sample on.
//!
//! Without the listener (its event could not be opened: a peer holds its slots or opened it
//! with other settings) the loop polls, as for a driver that does not notify.

use detour_link::Listener;

/// The IR event's listener and what it has learned of the driver.
pub struct IrWake {
    listener: Option<Listener>,
    /// A notification was taken since the newest sample seen.
    notified: bool,
    /// Whether the driver notified its sample before the newest.
    driver_notifies: bool,
    /// The newest sample seen, by its timestamp.
    newest_ns: Option<u64>,
}

impl IrWake {
    pub fn new(listener: Option<Listener>) -> Self {
        Self { listener, notified: false, driver_notifies: false, newest_ns: None }
    }

    /// Notes the newest IR sample seen (taken from the port or waiting in it).
    pub fn saw(&mut self, newest_ns: Option<u64>) {
        let Some(listener) = &self.listener else { return };
        if newest_ns.is_none() || newest_ns == self.newest_ns {
            return;
        }
        self.newest_ns = newest_ns;
        // A failure to take counts as no notification: the loop polls.
        let taken = listener.take().is_ok_and(|n| n > 0);
        self.driver_notifies = std::mem::take(&mut self.notified) || taken;
    }

    /// Sleeps until the driver notifies or `deadline_ns`; `None` when it does not notify.
    pub fn wait_until_ns(&mut self, deadline_ns: u64) -> Option<bool> {
        let listener = self.listener.as_ref().filter(|_| self.driver_notifies)?;
        match listener.wait_until_ns(deadline_ns) {
            Ok(notified) => {
                self.notified |= notified;
                Some(notified)
            }
            Err(error) => {
                tracing::warn!(%error, "cannot wait for the IR driver's notification: polling for its samples instead");
                self.driver_notifies = false;
                None
            }
        }
    }
}
