//! The end-to-end tests: the real `detourd`, `detourctl`, `detour-sim` and `detour-bridge` as
//! separate processes. One test binary, one module per subject: linked once, and its tests run
//! side by side (each in a sandbox of its own).

mod bridge;
mod faults;
mod goals;
mod hostile_host;
mod python_driver;
mod record;
mod restarts;
mod service;
mod sweep_and_recording;
mod two_processes;
