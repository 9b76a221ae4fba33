//! Detour's IPC contract, owned by neither end: what the daemon, the simulator, `detourctl`
//! and any robot driver (Rust, C, C++, Python) agree on. `docs/interface.md` documents every
//! item field by field; changing a payload is a versioned event (a new `::vN` type name).
//!
//! # Layout
//! - [`messages`]: the `#[repr(C)]` payloads with their iceoryx2 type names.
//! - [`validation`]: which samples a consumer may use (ranges, finiteness, sequence, time).
//! - [`mode`]: what the daemon is doing, as commands and status carry it.
//! - [`ipc`]: channel names, QoS, root path and prefix.
//! - [`remote`]: Zenoh key expressions and the payload encoding of `detour-bridge`.
//! - [`exit`]: the exit codes of every Detour binary.
//!
//! The iceoryx2 link that opens the channels is `detour-link`'s.
//!
//! # Unsafe
//! `derive(ZeroCopySend)` expands to an `unsafe impl` (the payload is self-contained and
//! `#[repr(C)]`, so it may live in shared memory). This crate denies `unsafe` everywhere else:
//! only [`messages`] allows it, for those derives.

pub mod exit;
pub mod ipc;
#[allow(unsafe_code)]
pub mod messages;
pub mod mode;
pub mod remote;
pub mod validation;
