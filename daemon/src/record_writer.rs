//! The record's writer thread: takes what the loop put into the [`RecordRing`], writes it as
//! MCAP segments, ends a chunk (synced to disk) every second, starts a new segment when one is
//! long or large enough, and rotates the oldest out to keep the directory within its bound.
//! When the disk fails (full, read-only) it stops recording, says why, and counts what it
//! drops; the loop never waits for it.

use std::os::unix::fs::DirBuilderExt;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use detour_control::config::DaemonConfig;
use detour_control::control_loop::LoopSettings;
use detour_record::directory;
use detour_record::events::Events;
use detour_record::record::{Record, ResumedGoal, Start};
use detour_record::segment::{RECORD_DIR_MODE, SegmentWriter, WriteError};

use crate::record_ring::RecordRing;

/// The writer thread's name (as `/proc/<pid>/task/*/comm` shows it).
pub const THREAD_NAME: &str = "detourd-record";
/// How often the writer looks at the ring: at 1 kHz about 250 items wait each time, and the
/// ring holds over three seconds' worth.
const POLL: Duration = Duration::from_millis(50);
/// How often a chunk ends: a crash loses at most this much of the record.
const CHUNK_NS: u64 = 1_000_000_000;

/// The running writer thread.
pub struct RecordWriter {
    stop: Arc<AtomicBool>,
    thread: JoinHandle<()>,
}

impl RecordWriter {
    /// Starts writing the record of this daemon run on `namespace` (which resumed
    /// `resumed_goal`) into `[record] directory`.
    pub fn start(
        config: &DaemonConfig,
        namespace: &str,
        resumed_goal: Option<ResumedGoal>,
        ring: Arc<RecordRing>,
    ) -> Self {
        let start = Start {
            run: format!("{:013}-{}", unix_ms(), std::process::id()),
            segment: 0,
            version: env!("CARGO_PKG_VERSION").to_owned(),
            git_commit: option_env!("DETOUR_GIT_COMMIT").unwrap_or("unknown").to_owned(),
            host: std::fs::read_to_string("/proc/sys/kernel/hostname")
                .map_or_else(|_| "unknown".into(), |h| h.trim().to_owned()),
            namespace: namespace.to_owned(),
            config_toml: config.to_toml(),
            resumed_goal,
        };
        let record = &config.record;
        let max_bytes = (record.max_total_mib * 1024.0 * 1024.0) as u64;
        let mut writer = Writer {
            dir: record.resolved_directory(),
            max_bytes,
            segment_bytes: max_bytes / 5,
            segment_ns: (record.segment_s * 1e9) as u64,
            start,
            ring,
            events: Events::new(&LoopSettings::from_config(config)),
            segment: None,
            opened_ns: 0,
            stopped: None,
            in_chunk: 0,
            reported: (0, 0),
        };
        let stop = Arc::new(AtomicBool::new(false));
        let stopping = Arc::clone(&stop);
        let thread = std::thread::Builder::new()
            .name(THREAD_NAME.into())
            .spawn(move || writer.run(&stopping))
            .expect("the record's writer thread starts");
        Self { stop, thread }
    }

    /// Writes what is left in the ring, ends the segment, and stops the thread.
    pub fn stop(self) {
        self.stop.store(true, Ordering::Relaxed);
        if self.thread.join().is_err() {
            tracing::error!("the record's writer thread panicked: the last segment may lack its summary");
        }
    }
}

fn unix_ms() -> u128 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_millis())
}

/// The writer thread's state.
struct Writer {
    dir: PathBuf,
    max_bytes: u64,
    segment_bytes: u64,
    segment_ns: u64,
    /// The start of the segment being written (or to be written next).
    start: Start,
    ring: Arc<RecordRing>,
    events: Events,
    segment: Option<SegmentWriter>,
    opened_ns: u64,
    /// Why recording stopped, once it has.
    stopped: Option<String>,
    /// Items written since the open chunk began: lost with it if the disk fails.
    in_chunk: u64,
    /// The drop counts last logged: ring full, not written.
    reported: (u64, u64),
}

impl Writer {
    fn run(&mut self, stop: &AtomicBool) {
        self.open();
        let mut last_chunk_ns = detour_rt::monotonic_now_ns();
        loop {
            let stopping = stop.load(Ordering::Relaxed);
            // At most what waits now: a writer slower than the loop still ends its chunks and
            // segments, and drops what it cannot keep up with rather than fall further behind.
            let ring = Arc::clone(&self.ring);
            for record in std::iter::from_fn(|| ring.take()).take(ring.waiting()) {
                self.write(&record);
            }
            let now = detour_rt::monotonic_now_ns();
            if stopping {
                self.close();
                break;
            }
            if self.segment_full(now) {
                self.next_segment();
            } else if now.saturating_sub(last_chunk_ns) >= CHUNK_NS {
                self.end_chunk();
                last_chunk_ns = now;
            }
            std::thread::sleep(POLL);
        }
    }

    /// Opens the segment `self.start` describes, and rotates the oldest out to make room for it.
    fn open(&mut self) {
        let now = detour_rt::monotonic_now_ns();
        let path = directory::segment_path(&self.dir, &self.start.run, self.start.segment);
        let opened = std::fs::DirBuilder::new()
            .recursive(true)
            .mode(RECORD_DIR_MODE)
            .create(&self.dir)
            .map_err(|source| WriteError::Create { path: self.dir.clone(), source })
            .and_then(|()| SegmentWriter::create(&path, &self.start, now));
        match opened {
            Ok(segment) => {
                tracing::info!(path = %path.display(), "recording");
                (self.segment, self.opened_ns) = (Some(segment), now);
                self.rotate();
            }
            Err(e) => self.fail(&e),
        }
    }

    fn write(&mut self, record: &Record) {
        let Some(segment) = &mut self.segment else {
            self.ring.unwritten(1);
            return;
        };
        let events = self.events.of(record);
        let written = segment.write(record).and_then(|()| events.iter().try_for_each(|e| segment.event(e)));
        self.in_chunk += 1;
        if let Err(e) = written {
            self.fail(&e);
        }
    }

    /// Whether the open segment has reached its length or its size.
    fn segment_full(&self, now: u64) -> bool {
        self.segment.as_ref().is_some_and(|s| {
            now.saturating_sub(self.opened_ns) >= self.segment_ns || s.size() >= self.segment_bytes
        })
    }

    /// Ends the open segment with its summary and opens the next one of the run.
    fn next_segment(&mut self) {
        self.report_drops();
        if let Some(Err(e)) = self.segment.take().map(SegmentWriter::finish) {
            return self.fail(&e);
        }
        self.in_chunk = 0;
        self.start.segment += 1;
        self.open();
    }

    /// Ends the chunk (synced to disk) and logs what was dropped since the last time.
    fn end_chunk(&mut self) {
        self.report_drops();
        match self.segment.as_mut().map(SegmentWriter::finish_chunk) {
            Some(Err(e)) => self.fail(&e),
            _ => self.in_chunk = 0,
        }
    }

    /// Ends the last segment with its summary.
    fn close(&mut self) {
        self.report_drops();
        if let Some(segment) = self.segment.take() {
            let path = segment.path().to_path_buf();
            match segment.finish() {
                Ok(()) => tracing::info!(path = %path.display(), "record finished"),
                Err(e) => self.fail(&e),
            }
        }
    }

    /// Removes the oldest segments until they and a whole open segment fit in the bound: a
    /// segment ends at a fifth of it, and room for a quarter leaves its last second and summary
    /// room too.
    fn rotate(&self) {
        let Some(open) = self.segment.as_ref().map(SegmentWriter::path) else { return };
        match directory::rotate(&self.dir, open, self.max_bytes, self.max_bytes / 4) {
            Ok(removed) => {
                removed.iter().for_each(|p| tracing::info!(path = %p.display(), "old segment rotated out"))
            }
            Err(error) => {
                tracing::warn!(%error, dir = %self.dir.display(), "cannot rotate the record's old segments")
            }
        }
    }

    /// Stops recording for `error`, the items of the open chunk lost and counted, unless the
    /// disk is full and an old segment can go: then the run goes on in its next segment. The
    /// record keeps what it has, the loop goes on.
    fn fail(&mut self, error: &WriteError) {
        self.segment = None;
        self.ring.unwritten(std::mem::take(&mut self.in_chunk));
        if error.is_no_space() && self.make_room() {
            return;
        }
        self.ring.stopped();
        if self.stopped.is_none() {
            tracing::warn!(%error, "recording stopped (check the disk and [record] directory); the loop goes on, and the records from here on are dropped and counted");
            self.stopped = Some(error.to_string());
        }
    }

    /// Removes the oldest segment but the one just given up, and opens the run's next segment;
    /// false when there is no other segment to remove.
    fn make_room(&mut self) -> bool {
        let given_up = directory::segment_path(&self.dir, &self.start.run, self.start.segment);
        match directory::remove_oldest(&self.dir, &given_up) {
            Ok(Some(removed)) => {
                tracing::warn!(path = %removed.display(), "the disk is full: the oldest segment rotated out to go on recording");
                self.start.segment += 1;
                self.open();
                true
            }
            Ok(None) => false,
            Err(error) => {
                tracing::warn!(%error, dir = %self.dir.display(), "the disk is full and no old segment could be removed");
                false
            }
        }
    }

    /// Logs what was dropped since the last time, and why.
    fn report_drops(&mut self) {
        let now = self.ring.dropped();
        if now != self.reported {
            let reason = self.stopped.as_deref().unwrap_or("the ring was full: the writer fell behind");
            tracing::warn!(dropped_ring_full = now.0, dropped_not_written = now.1, reason, "records dropped");
            self.reported = now;
        }
    }
}
