//! The hand-over from the loop thread to the record's writer: a lock-free queue of
//! fixed-size items, allocated once, and the record's health as the status reports it. The
//! loop only copies into it; when it is full the item is dropped and counted, and the loop
//! goes on.

use std::sync::atomic::{AtomicU32, AtomicU64, Ordering};

use crossbeam_queue::ArrayQueue;
use detour_interface::messages::{DaemonStatus, RECORD_ON, RECORD_STOPPED};
use detour_record::record::Record;

/// The items waiting for the writer.
pub struct RecordRing {
    queue: ArrayQueue<Record>,
    /// Items dropped because the ring was full.
    full: AtomicU64,
    /// Items the writer took but could not write (recording stopped).
    unwritten: AtomicU64,
    state: AtomicU32,
}

impl RecordRing {
    /// Three seconds of a 1 kHz loop (about five items a cycle), written out every 50 ms.
    pub const CAPACITY: usize = 16 * 1024;

    /// A ring of `capacity` items, every slot allocated now.
    pub fn new(capacity: usize) -> Self {
        Self {
            queue: ArrayQueue::new(capacity),
            full: AtomicU64::new(0),
            unwritten: AtomicU64::new(0),
            state: AtomicU32::new(RECORD_ON),
        }
    }

    /// Hands `record` to the writer, or drops and counts it when the ring is full. Never
    /// blocks, never allocates.
    pub fn offer(&self, record: Record) {
        if self.queue.push(record).is_err() {
            self.full.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// The oldest waiting item.
    pub fn take(&self) -> Option<Record> {
        self.queue.pop()
    }

    /// How many items wait for the writer.
    pub fn waiting(&self) -> usize {
        self.queue.len()
    }

    /// Counts `items` taken but not written (or written, then lost with their chunk).
    pub fn unwritten(&self, items: u64) {
        self.unwritten.fetch_add(items, Ordering::Relaxed);
    }

    /// Recording stopped: what is taken from here on is dropped.
    pub fn stopped(&self) {
        self.state.store(RECORD_STOPPED, Ordering::Relaxed);
    }

    /// Items dropped: (ring full, not written).
    pub fn dropped(&self) -> (u64, u64) {
        (self.full.load(Ordering::Relaxed), self.unwritten.load(Ordering::Relaxed))
    }

    /// `status` with the record's state and drops.
    pub fn report(&self, status: &DaemonStatus) -> DaemonStatus {
        let (full, unwritten) = self.dropped();
        let record_state = self.state.load(Ordering::Relaxed);
        DaemonStatus { record_state, record_dropped: full + unwritten, ..*status }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use detour_interface::messages::WheelCommand;

    #[test]
    fn a_full_ring_drops_and_counts_and_the_status_says_so() {
        let ring = RecordRing::new(2);
        for seq in 1..=5 {
            ring.offer(Record::Command(WheelCommand { seq, ..Default::default() }));
        }
        assert_eq!(ring.take(), Some(Record::Command(WheelCommand { seq: 1, ..Default::default() })));
        ring.unwritten(1);
        ring.stopped();
        let status = ring.report(&DaemonStatus { seq: 4, ..Default::default() });
        assert_eq!((status.seq, status.record_state, status.record_dropped), (4, RECORD_STOPPED, 4));
    }
}
