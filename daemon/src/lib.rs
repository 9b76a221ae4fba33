//! `detourd`: the real-time shell around the control core.
//!
//! # Layout
//! - [`config`]: the TOML configuration file and its validation.
//! - [`ipc`]: the iceoryx2 channels of a robot namespace and their QoS.
//! - [`control_loop`]: one cycle (inputs, validation, `step`, command, status) and the loop.
//! - [`schedule`]: absolute-time releases with overrun skipping.
//! - [`monitor`]: deadline monitoring and latency histograms.
//! - [`realtime`]: the `[realtime]` settings; [`rt`]: the platform calls behind them.
//! - [`supervisor`]: systemd notifications (READY, WATCHDOG, STATUS, STOPPING).
//! - [`calibrate`]: `detourd calibrate`, fitting Eq. (4.15) to a sensor's table.
//! - [`ctl`]: what `detourctl` shows and sends.
//! - [`sandbox`]: a private iceoryx2 root and prefix, for tests and benchmarks.
//! - [`app`]: wiring for the binary: signals, logging, IPC, exit codes.
//!
//! # Errors
//! Set-up errors are typed enums whose messages say what to do; each maps to its own exit code
//! ([`app::ExitCode`]). The loop itself does not fail: a send or receive error is logged and
//! counted, and the robot is held safe.

pub mod app;
pub mod calibrate;
pub mod config;
pub mod control_loop;
pub mod ctl;
pub mod ipc;
pub mod monitor;
pub mod realtime;
pub mod rt;
pub mod sandbox;
pub mod schedule;
pub mod supervisor;
