//! The iceoryx2 link every Detour process opens to a robot namespace, and the hardening of the
//! host around it. The contract it carries (payloads, channels, QoS) is `detour-interface`'s.
//!
//! # Layout
//! - [`link`]: the node and the channels' ports ([`Link`], [`Publisher`], [`Subscriber`]).
//! - [`peer_retry`]: peers a real-time link's ports could not connect, retried off its thread.
//! - [`runtime_dir`]: the runtime directory, checked so no other local user can have planted it.
//! - [`management_segment`]: iceoryx2's node-id segment, kept private and recreated if corrupt.
//! - [`planted`]: shared-memory objects of the robot's prefix that another user created.
//! - [`sandbox`]: a private root path and prefix, removed when dropped (tests, benchmarks).

pub mod link;
pub mod management_segment;
pub mod peer_retry;
pub mod planted;
pub mod runtime_dir;
pub mod sandbox;

pub use link::{
    Announcement, AnnouncementError, FailedConnections, IpcError, Link, Listener, Notifier, Publisher,
    Subscriber,
};
