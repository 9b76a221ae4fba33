//! `detourd`: the real-time shell around the control loop. It opens the robot's iceoryx2
//! channels, applies the real-time settings, runs [`ControlLoop`](detour_control::control_loop::ControlLoop)
//! on the real clock until SIGINT/SIGTERM, and tells systemd how it is doing. Everything it
//! computes lives in `detour-control` and `detour-core`, which in-process simulations run too.
//!
//! # Layout
//! - [`app`]: the wiring: channels as [`Ports`](detour_control::control_loop::Ports), the run,
//!   its errors and their exit codes.
//! - [`goal_file`]: the goal in force, kept across restarts so the newest goal wins.
//! - [`runtime_watch`]: stops the daemon when its runtime directory disappears, off the loop
//!   thread.
//! - [`supervisor`]: systemd notifications (READY, WATCHDOG, STATUS, STOPPING), off the loop
//!   thread.

pub mod app;
pub mod goal_file;
pub mod runtime_watch;
pub mod supervisor;
