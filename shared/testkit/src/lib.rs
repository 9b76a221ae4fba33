//! Detour's test kit, a dev-dependency only: what tests need to drive the real pieces.
//!
//! # Layout
//! - [`process`]: the real binaries as child processes, built from the current source, each
//!   test in its own iceoryx2 sandbox ([`process::Sandbox`], started with
//!   [`process::TestSandbox`]), every child reaped ([`process::Reaped`]).
//! - [`other_user`]: a second local user (`setpriv`), for tests of what other users can do.
//! - [`fakes`]: a [`Clock`](detour_control::clock::Clock) the test moves and scripted
//!   [`Ports`](detour_control::ports::Ports), to drive `ControlLoop::run` without time
//!   or IPC.

pub mod fakes;
pub mod other_user;
pub mod process;
