//! Detour's IPC contract, owned by neither end: what the daemon, the simulator, `detourctl`
//! and any robot driver (Rust, C, C++, Python) agree on. `docs/interface.md` documents every
//! item field by field; changing a payload is a versioned event (a new `::vN` type name).
//!
//! # Layout
//! - [`messages`]: the `#[repr(C)]` payloads with their iceoryx2 type names.
//! - [`validation`]: which samples a consumer may use (ranges, finiteness, sequence, time).
//! - [`ipc`]: channel names, QoS, root path and prefix, and the iceoryx2 link every peer opens.
//! - [`goal_intake`]: goals received off the real-time thread, handed over through a lock-free
//!   queue.
//! - [`peer_retry`]: peers a real-time link's ports could not connect, retried off its thread.
//! - [`runtime_dir`]: the runtime directory, checked so no other local user can have planted it.
//! - [`management_segment`]: iceoryx2's node-id segment, kept private and recreated if corrupt.
//! - [`planted`]: shared-memory objects of the robot's prefix that another user created.
//! - [`remote`]: Zenoh key expressions and the payload encoding of `detour-bridge`.
//! - [`sandbox`]: a private root path and prefix, removed when dropped (tests, benchmarks).
//! - [`exit`]: the exit codes of every Detour binary.
//!
//! # Unsafe
//! `derive(ZeroCopySend)` expands to an `unsafe impl` (the payload is self-contained and
//! `#[repr(C)]`, so it may live in shared memory). This crate denies `unsafe` everywhere else:
//! only [`messages`] allows it, for those derives.

pub mod exit;
pub mod goal_intake;
pub mod ipc;
pub mod management_segment;
#[allow(unsafe_code)]
pub mod messages;
pub mod peer_retry;
pub mod planted;
pub mod remote;
pub mod runtime_dir;
pub mod sandbox;
pub mod validation;
