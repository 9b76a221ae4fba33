//! One segment: an MCAP file, zstd-compressed chunk by chunk. [`SegmentWriter::finish_chunk`]
//! ends the open chunk and syncs it to disk, so a crash loses only what came after the last
//! one; the reader takes a segment cut short up to its last whole chunk.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};

use serde_json::Value;

use crate::events::Event;
use crate::json_channel;
use crate::raw::{self, RAW_ENCODING, START_TOPIC};
use crate::record::{Record, Start};
use crate::view::{self, EVENTS_TOPIC};

/// A chunk ends at [`SegmentWriter::finish_chunk`] (the writer calls it every second), or at
/// this size: larger chunks compress better, and a second at 1 kHz is well below it.
const CHUNK_BYTES: u64 = 4 * 1024 * 1024;

/// Why a segment could not be written.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    #[error("cannot create {path}: {source}; check that its directory exists and is writable")]
    Create { path: PathBuf, source: std::io::Error },
    #[error("cannot write {path}: {}; check the disk's free space and that it is writable", cause(.source))]
    Write { path: PathBuf, source: mcap::McapError },
    #[error("cannot sync {path} to disk: {source}")]
    Sync { path: PathBuf, source: std::io::Error },
}

impl WriteError {
    /// Whether the disk is full: removing an old segment may make room.
    pub fn is_no_space(&self) -> bool {
        let io = match self {
            WriteError::Create { source, .. } | WriteError::Sync { source, .. } => Some(source),
            WriteError::Write { source: mcap::McapError::Io(source), .. } => Some(source),
            WriteError::Write { .. } => None,
        };
        io.is_some_and(|e| e.kind() == std::io::ErrorKind::StorageFull)
    }
}

/// What went wrong beneath an MCAP error: the system's own words for an I/O error (a full
/// disk, a read-only file system), which the MCAP error's message leaves out.
fn cause(error: &mcap::McapError) -> String {
    match error {
        mcap::McapError::Io(io) => io.to_string(),
        other => other.to_string(),
    }
}

/// An open segment.
pub struct SegmentWriter {
    writer: mcap::Writer<BufWriter<File>>,
    /// The same file, for its size and to sync it.
    file: File,
    path: PathBuf,
    channels: BTreeMap<&'static str, u16>,
    sequence: u32,
    buffer: Vec<u8>,
}

/// A segment's mode: the daemon's user writes it, its group reads it, no one else.
pub const RECORD_FILE_MODE: u32 = 0o640;
/// The record directory's mode, when the daemon creates it.
pub const RECORD_DIR_MODE: u32 = 0o750;

impl SegmentWriter {
    /// Creates the segment `path`, which begins with `start` at `start_ns` (CLOCK_MONOTONIC).
    pub fn create(path: &Path, start: &Start, start_ns: u64) -> Result<Self, WriteError> {
        let create = |source| WriteError::Create { path: path.to_path_buf(), source };
        // A new file, never an existing one or a planted link's target: names are unique per run.
        // Readable by the daemon's group only: the record holds the configuration and the run.
        let file =
            File::options().write(true).create_new(true).mode(RECORD_FILE_MODE).open(path).map_err(create)?;
        let handle = file.try_clone().map_err(create)?;
        let options = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .compression_threads(0)
            .chunk_size(Some(CHUNK_BYTES))
            .profile("detour");
        let writer = options.create(BufWriter::new(file)).map_err(|e| Self::error(path, e))?;
        let mut segment = Self {
            writer,
            file: handle,
            path: path.to_path_buf(),
            channels: BTreeMap::new(),
            sequence: 0,
            buffer: Vec::with_capacity(1024),
        };
        segment.add_channels().map_err(|e| Self::error(path, e))?;
        segment.put(START_TOPIC, start_ns, &raw::encode_start(start))?;
        segment.event(&(start_ns, view::Level::Info, started(start)))?;
        // On disk at once: a daemon killed in its first second leaves a segment that says whose
        // run it was, not an empty file.
        segment.finish_chunk()?;
        Ok(segment)
    }

    fn error(path: &Path, source: mcap::McapError) -> WriteError {
        WriteError::Write { path: path.to_path_buf(), source }
    }

    fn add_channels(&mut self) -> mcap::McapResult<()> {
        let no_metadata = BTreeMap::new();
        let start = self.writer.add_channel(0, START_TOPIC, "json", &no_metadata)?;
        self.channels.insert(START_TOPIC, start);
        for (topic, type_name) in raw::raw_topics() {
            let metadata = BTreeMap::from([("type".to_owned(), type_name.to_owned())]);
            self.channels.insert(topic, self.writer.add_channel(0, topic, RAW_ENCODING, &metadata)?);
        }
        for (topic, name, schema) in view::topics() {
            self.channels.insert(topic, json_channel::add(&mut self.writer, topic, name, &schema)?);
        }
        Ok(())
    }

    fn put(&mut self, topic: &str, log_ns: u64, data: &[u8]) -> Result<(), WriteError> {
        self.sequence = self.sequence.wrapping_add(1);
        json_channel::write(&mut self.writer, self.channels[topic], self.sequence, log_ns, data)
            .map_err(|e| Self::error(&self.path, e))
    }

    fn put_json(&mut self, topic: &str, log_ns: u64, message: &Value) -> Result<(), WriteError> {
        self.put(topic, log_ns, message.to_string().as_bytes())
    }

    /// Writes `record`: its raw message, then its viewing messages.
    pub fn write(&mut self, record: &Record) -> Result<(), WriteError> {
        let mut buffer = std::mem::take(&mut self.buffer);
        buffer.clear();
        let (topic, log_ns) = raw::encode(record, &mut buffer);
        let written = self.put(topic, log_ns, &buffer);
        self.buffer = buffer;
        written?;
        for (topic, log_ns, message) in view::messages(record) {
            self.put_json(topic, log_ns, &message)?;
        }
        Ok(())
    }

    /// Writes an `/events` message.
    pub fn event(&mut self, &(t_ns, level, ref message): &Event) -> Result<(), WriteError> {
        self.put_json(EVENTS_TOPIC, t_ns, &view::event(t_ns, level, message))
    }

    /// Ends the open chunk and syncs the file.
    pub fn finish_chunk(&mut self) -> Result<(), WriteError> {
        self.writer.flush().map_err(|e| Self::error(&self.path, e))?;
        self.file.sync_data().map_err(|source| WriteError::Sync { path: self.path.clone(), source })
    }

    /// The bytes written to the file so far (those still being compressed not among them).
    pub fn size(&self) -> u64 {
        self.file.metadata().map_or(0, |m| m.len())
    }

    /// Ends the segment with its summary (index and statistics).
    pub fn finish(mut self) -> Result<(), WriteError> {
        self.writer.finish().map_err(|e| Self::error(&self.path, e))?;
        let sync = |source| WriteError::Sync { path: self.path.clone(), source };
        self.writer.into_inner().flush().map_err(sync)?;
        self.file.sync_data().map_err(sync)
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// The start event's message.
fn started(s: &Start) -> String {
    let what =
        if s.segment == 0 { "started".to_owned() } else { format!("continues (segment {})", s.segment) };
    format!(
        "detourd {} (commit {}) on {}, namespace {}: run {} {what}",
        s.version, s.git_commit, s.host, s.namespace, s.run
    )
}
