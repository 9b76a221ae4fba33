//! Detour's simulator: the robot, its IR hardware and its world, for `detourd` to control.
//!
//! # Layout
//! - [`world`]: obstacles, ray casting and body clearance.
//! - [`scenario`]: scenario files (TOML): world, start, goal, sensor and physics settings.
//! - [`sensors`]: the IR sensors: Table 4.2 response, noise, 12-bit quantisation.
//! - [`physics`]: the robot body: motor lag, wheel limit, forward kinematics.
//! - [`simulation`]: one run's world and its referee (reached / collision / timeout).
//! - [`driver`]: the simulated robot's driver, one physics tick ([`driver::SimDriver`]) that
//!   both runners call: publish schedule, command watchdog, commands applied, recording.
//! - [`in_process`]: the runner against the daemon's loop in this process, faster than real time.
//! - [`play`]: `detour-sim run`, one scenario with its outputs.
//! - [`sweep`]: randomised scenarios in-process, in parallel, each reproducible from its seed.
//! - [`record`] and [`plot`]: the recorded path as CSV and as SVG; [`mcap_export`]: as MCAP;
//!   [`map`]: what both draw beside the path (start, goal, obstacles when known);
//!   [`shadow`]: a live run's obstacle memory, from the samples the driver sent.
//! - [`replay`]: `detour-sim replay`, a daemon's record fed back through the loop and compared
//!   command by command; [`replay_trace`]: its rows, drawn as `run` draws a run.
//! - [`live`]: the real-time runner against `detourd` over iceoryx2; [`demo`]: Demo 4.1 in
//!   one command.

pub mod demo;
pub mod driver;
pub mod in_process;
pub mod live;
pub mod map;
pub mod mcap_export;
pub mod physics;
pub mod play;
pub mod plot;
pub mod record;
pub mod replay;
pub mod replay_trace;
pub mod scenario;
pub mod sensors;
pub mod shadow;
pub mod simulation;
pub mod sweep;
pub mod world;
