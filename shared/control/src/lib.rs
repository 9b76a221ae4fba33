//! Detour's control loop, the one the daemon runs and in-process simulations run alike: each
//! cycle takes the newest valid samples, checks their freshness, takes new goals, runs the
//! core's [`step`](detour_core::cycle::step), publishes the command, and reports to the
//! deadline monitor. Time and I/O come in through traits ([`clock::Clock`],
//! [`ports::Ports`]); this crate opens no channel and forbids `unsafe`.
//!
//! # Layout
//! - [`config`]: the configuration file (TOML) shared by `detourd`, `detourctl` and
//!   `detour-sim`, and its validation.
//! - [`control_loop`]: one cycle and the fixed-rate loop.
//! - [`clock`]: the loop's source of time.
//! - [`ports`]: the loop's channels.
//! - [`memory_ports`]: in-memory ports for in-process runs and tests.
//! - [`release`]: when each cycle is released: the schedule, the phase lock, wake-on-sample.
//! - [`schedule`]: absolute-time releases with overrun skipping.
//! - [`phase`]: the phase lock of the releases to the IR sample stream.
//! - [`wake`]: wake-on-sample, with the phase-locked release as the backstop.
//! - [`monitor`]: deadline monitoring, latency histograms, and the overrun policy.
//! - [`realtime`]: the `[realtime]` settings and how they are applied.
//! - [`throttle`]: at most one report a second of a repeated condition.
//!
//! # Errors
//! Set-up errors are typed enums whose messages say what to do. The loop itself does not fail:
//! a send or receive error is logged and counted, and the robot is held safe.

pub mod clock;
pub mod config;
pub mod control_loop;
pub mod memory_ports;
pub mod monitor;
pub mod phase;
pub mod ports;
pub mod realtime;
pub mod release;
pub mod schedule;
pub mod throttle;
pub mod wake;
