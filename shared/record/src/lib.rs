//! Detour's black box: the record of every sample the daemon received (with its receive
//! time), every cycle (its timing, mode and safety figures), every command and status, and the
//! events among them, as MCAP segments that open in Foxglove and replay bit for bit
//! (`detour-sim replay`). The daemon fills it off its loop thread; this crate holds no thread
//! and no clock.
//!
//! # Layout
//! - [`record`]: the items, and the start of a segment.
//! - [`raw`]: their exact bytes on the record's raw channels.
//! - [`view`]: the Foxglove channels beside them.
//! - [`events`]: the events told from the items.
//! - [`json_channel`]: a Foxglove JSON channel, written alike by the simulator's recordings.
//! - [`segment`]: writing one segment, chunk by chunk.
//! - [`directory`]: segment names and rotation.
//! - [`reader`]: reading segments back into runs.

pub mod directory;
pub mod events;
pub mod json_channel;
pub mod raw;
pub mod reader;
pub mod record;
pub mod segment;
pub mod view;
