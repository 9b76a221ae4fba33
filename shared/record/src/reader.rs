//! Reading a record back: a segment, or a directory of them, as runs (one daemon start to its
//! stop, over however many segments). A segment cut short (a crash, a power cut) is read up to
//! its last whole chunk, and on through what of the cut chunk still decompresses.

use std::path::{Path, PathBuf};

use crate::raw::{self, DecodeError, START_TOPIC};
use crate::record::{Record, Start};

/// Why a record could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    #[error("cannot read {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path} is not a Detour record: {reason}")]
    NotARecord { path: PathBuf, reason: String },
    #[error("{path}: {source}")]
    Decode { path: PathBuf, source: DecodeError },
    #[error(
        "{path} continues run {run} (segment {segment}) whose earlier segments are not given: a replay starts where its run started; give the directory, or the run's first segment"
    )]
    Orphan { path: PathBuf, run: String, segment: u32 },
    #[error("{0} holds no Detour segments (detour-*.mcap)")]
    Empty(PathBuf),
}

/// One segment as read.
#[derive(Debug, Clone)]
pub struct Segment {
    pub path: PathBuf,
    pub start: Start,
    pub records: Vec<Record>,
    /// Whether the segment ended before its summary: the writer was stopped mid-way.
    pub cut_short: bool,
}

/// One run: its start, and its records over all its segments in order.
#[derive(Debug, Clone)]
pub struct Run {
    pub start: Start,
    pub records: Vec<Record>,
    pub segments: Vec<PathBuf>,
    /// Whether a segment of the run was cut short.
    pub cut_short: bool,
}

/// Reads one segment.
pub fn read_segment(path: &Path) -> Result<Segment, ReadError> {
    let bytes = std::fs::read(path).map_err(|source| ReadError::Io { path: path.to_path_buf(), source })?;
    let not_a_record = |reason: String| ReadError::NotARecord { path: path.to_path_buf(), reason };
    let options = mcap::read::Options::IgnoreEndMagic.into();
    let stream =
        mcap::MessageStream::new_with_options(&bytes, options).map_err(|e| not_a_record(e.to_string()))?;
    let (mut start, mut records, mut cut_short) = (None, Vec::new(), false);
    for message in stream {
        let Ok(message) = message else {
            cut_short = true;
            break;
        };
        let decode = |source| ReadError::Decode { path: path.to_path_buf(), source };
        if message.channel.topic == START_TOPIC {
            start = Some(raw::decode_start(&message.data).map_err(decode)?);
        } else if let Some(record) =
            raw::decode(&message.channel.topic, message.log_time, &message.data).map_err(decode)?
        {
            records.push(record);
        }
    }
    cut_short |= mcap::read::footer(&bytes).is_err();
    let start = start.ok_or_else(|| not_a_record(format!("no {START_TOPIC} message")))?;
    Ok(Segment { path: path.to_path_buf(), start, records, cut_short })
}

/// The runs of a record, and in a directory the segments whose run started in a segment
/// rotated out since (they cannot be replayed: the loop's state at their start is not known).
#[derive(Debug, Clone, Default)]
pub struct Runs {
    pub runs: Vec<Run>,
    pub orphans: Vec<PathBuf>,
    /// In a directory, the segments that are not a record (no start: cut before its first
    /// chunk, or another file), with why; the others are read all the same.
    pub unreadable: Vec<(PathBuf, String)>,
}

/// The runs of a segment or of a directory of segments, in the order they started.
pub fn read_runs(path: &Path) -> Result<Runs, ReadError> {
    let is_dir = path.is_dir();
    let paths = if is_dir {
        let found = crate::directory::segments(path)
            .map_err(|source| ReadError::Io { path: path.to_path_buf(), source })?;
        if found.is_empty() {
            return Err(ReadError::Empty(path.to_path_buf()));
        }
        found
    } else {
        vec![path.to_path_buf()]
    };
    let mut runs: Vec<Run> = Vec::new();
    let (mut orphans, mut unreadable) = (Vec::new(), Vec::new());
    for path in paths {
        let segment = match read_segment(&path) {
            Err(ReadError::NotARecord { reason, .. }) if is_dir => {
                unreadable.push((path, reason));
                continue;
            }
            read => read?,
        };
        let continues = runs.last_mut().filter(|run| {
            run.start.run == segment.start.run && run.segments.len() as u32 == segment.start.segment
        });
        match continues {
            Some(run) => {
                run.records.extend(segment.records);
                run.segments.push(path);
                run.cut_short |= segment.cut_short;
            }
            None if segment.start.segment == 0 => runs.push(Run {
                start: segment.start,
                records: segment.records,
                segments: vec![path],
                cut_short: segment.cut_short,
            }),
            None if is_dir => orphans.push(path),
            None => {
                return Err(ReadError::Orphan {
                    path,
                    run: segment.start.run,
                    segment: segment.start.segment,
                });
            }
        }
    }
    Ok(Runs { runs, orphans, unreadable })
}
