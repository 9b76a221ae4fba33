//! Detour's control core: the obstacle-avoidance controller of the lab handout as functions of
//! plain data alone. No I/O, no clock, no allocation in the cycle; the daemon and the simulator
//! both call [`cycle::step`], which advances the caller's state in place.
//!
//! # Layout
//! - [`frames`]: the H-matrix (Eq. 4.14), H_R^0 (Eq. 4.9), the sensor frames (Table 4.1).
//! - [`ir_calibration`]: Eq. (4.15) fitted to Table 4.2 by least squares; `Vraw_to_distance`.
//! - [`avoidance`]: collision risk with hysteresis (Eq. 4.4–4.5), temporary goal (Eq. 4.6–4.11),
//!   and the choice of strategy (`[avoidance] strategy = "guarded" | "handout"`).
//! - [`guarded`]: the default strategy, beyond the handout: scan, go to goal, follow boundary,
//!   arrive, over [`obstacle_memory`] (remembered hit points, filtered by [`bearing_sectors`]),
//!   [`boundary_following`] (free directions for the body's width) and [`safety`] (speed
//!   limited by clearance), with [`motion_estimate`] (position and velocity estimates) and
//!   [`sensor_health`] (dead and stuck sensors).
//! - [`controller`]: the exponentially stabilising controller (Eq. 4.1–4.3, 4.12–4.13).
//! - [`kinematics`]: 3WD inverse and forward kinematics, wheel-speed saturation.
//! - [`cycle`]: the whole control cycle, `step`, and its modes and diagnostics.
//! - [`config`]: the configuration sections and their validation.
//!
//! The IPC payloads and their validity rules are the contract's (crate `detour-interface`);
//! this crate knows nothing of processes, and forbids `unsafe` (workspace lints).
//!
//! # Errors
//! Set-up errors are typed ([`config::ConfigError`] names the key); the cycle itself never
//! fails: bad input yields a zero command in a mode that says why.
pub mod avoidance;
pub mod bearing_sectors;
pub mod boundary_following;
pub mod config;
pub mod controller;
pub mod cycle;
pub mod frames;
pub mod guarded;
pub mod ir_calibration;
pub mod kinematics;
pub mod motion_estimate;
pub mod obstacle_memory;
pub mod safety;
pub mod sensor_health;

#[cfg(test)]
mod test_random;
