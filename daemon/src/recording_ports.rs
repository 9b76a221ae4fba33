//! The loop's ports with a record: every sample handed to the loop, with its receive time,
//! and every command and status it sends are copied into the [`RecordRing`] on their way, each
//! status with the record's state and drops filled in. The loop computes exactly what it
//! computes without them.

use std::sync::Arc;

use detour_control::control_loop::ControlLoop;
use detour_control::ports::{PortError, Ports};
use detour_interface::messages::{DaemonStatus, Goal, IrSample, PoseSample, WheelCommand};
use detour_record::record::{CycleRecord, Record, Safety};

use crate::record_ring::RecordRing;

/// `inner` with every item copied into `ring` (none without a ring: recording is off).
pub struct RecordingPorts<P> {
    inner: P,
    ring: Option<Arc<RecordRing>>,
}

impl<P: Ports> RecordingPorts<P> {
    pub fn new(inner: P, ring: Option<Arc<RecordRing>>) -> Self {
        Self { inner, ring }
    }

    /// Copies each sample `receive` hands over, stamped with the time of the call, then
    /// hands it to `accept`.
    fn received<T: Copy>(
        ring: Option<&RecordRing>,
        item: fn(u64, T) -> Record,
        receive: impl FnOnce(&mut dyn FnMut(T)) -> Result<(), PortError>,
        accept: &mut dyn FnMut(T),
    ) -> Result<(), PortError> {
        let Some(ring) = ring else { return receive(accept) };
        let received_ns = detour_rt::monotonic_now_ns();
        receive(&mut |sample| {
            ring.offer(item(received_ns, sample));
            accept(sample);
        })
    }

    fn sent(&self, record: Record) {
        if let Some(ring) = &self.ring {
            ring.offer(record);
        }
    }
}

/// The record of the cycle `control` just ran, for its `after_cycle`.
pub fn cycle_record(control: &ControlLoop) -> Record {
    let safety = control.last_step().map(|s| Safety {
        min_distance_m: s.diagnostics.min_distance_m,
        clearance_m: s.diagnostics.clearance_m,
        speed_scale: s.diagnostics.speed_scale,
    });
    Record::Cycle(CycleRecord { timing: control.last_timing(), mode: control.mode(), safety })
}

impl<P: Ports> Ports for RecordingPorts<P> {
    fn receive_ir(&mut self, accept: &mut dyn FnMut(IrSample)) -> Result<(), PortError> {
        let item = |received_ns, sample| Record::Ir { received_ns, sample };
        Self::received(self.ring.as_deref(), item, |a| self.inner.receive_ir(a), accept)
    }
    fn pending_ir_ns(&mut self) -> Result<Option<u64>, PortError> {
        self.inner.pending_ir_ns()
    }
    fn wait_ir_until_ns(&mut self, deadline_ns: u64) -> Option<bool> {
        self.inner.wait_ir_until_ns(deadline_ns)
    }
    fn receive_pose(&mut self, accept: &mut dyn FnMut(PoseSample)) -> Result<(), PortError> {
        let item = |received_ns, sample| Record::Pose { received_ns, sample };
        Self::received(self.ring.as_deref(), item, |a| self.inner.receive_pose(a), accept)
    }
    fn receive_goal(&mut self, accept: &mut dyn FnMut(Goal)) -> Result<(), PortError> {
        let item = |received_ns, sample| Record::Goal { received_ns, sample };
        Self::received(self.ring.as_deref(), item, |a| self.inner.receive_goal(a), accept)
    }
    fn publish_command(&mut self, command: &WheelCommand) -> Result<(), PortError> {
        self.sent(Record::Command(*command));
        self.inner.publish_command(command)
    }
    fn publish_status(&mut self, status: &DaemonStatus) -> Result<(), PortError> {
        let Some(ring) = &self.ring else { return self.inner.publish_status(status) };
        let status = ring.report(status);
        ring.offer(Record::Status(status));
        self.inner.publish_status(&status)
    }
}
