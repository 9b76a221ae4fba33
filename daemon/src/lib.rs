//! `detourd`: the real-time shell around the control loop. It opens the robot's iceoryx2
//! channels, applies the real-time settings, runs [`ControlLoop`](detour_control::control_loop::ControlLoop)
//! on the real clock until SIGINT/SIGTERM, and tells systemd how it is doing. Everything it
//! computes lives in `detour-control` and `detour-core`, which in-process simulations run too.
//!
//! # Layout
//! - [`app`]: the wiring: the run, its errors and their exit codes.
//! - [`ports`]: the channels over iceoryx2 as the loop's [`Ports`](detour_control::ports::Ports).
//! - [`goal_intake`]: goals received off the real-time thread, handed over through a lock-free
//!   queue.
//! - [`ir_wake`]: whether the IR driver notifies, and the loop's sleep until it does.
//! - [`record_ring`], [`recording_ports`], [`record_writer`]: the black box: the loop copies
//!   what it receives and sends into a lock-free ring, a writer thread writes it to disk.
//! - [`cli`]: the command line, shared with the packaging's manual page and completions.
//! - [`goal_file`]: the goal in force, kept across restarts so the newest goal wins.
//! - [`runtime_watch`]: stops the daemon when its runtime directory disappears, off the loop
//!   thread.
//! - [`supervisor`]: systemd notifications (READY, WATCHDOG, STATUS, STOPPING), off the loop
//!   thread.

pub mod app;
pub mod cli;
pub mod goal_file;
pub mod goal_intake;
pub mod ir_wake;
pub mod ports;
pub mod record_ring;
pub mod record_writer;
pub mod recording_ports;
pub mod runtime_watch;
pub mod supervisor;
