//! `detour-bridge`: a robot's channels on Zenoh, goals from afar when allowed, and a live
//! Foxglove view. Its own process, an ordinary iceoryx2 peer: nothing of it touches the
//! real-time loop. See `detour-bridge --help` and the README's "Watch and steer from another
//! machine".
//!
//! # Layout
//! - `config`: the TOML file (`[ipc]`, `[zenoh]`, `[foxglove]`, `[[robot]]`).
//! - `session`: the Zenoh session from `[zenoh]` (loopback, no multicast by default).
//! - `robot`: one robot's thread: iceoryx2 → Zenoh, the status queryable, presence, goals.
//! - `goals`: which goals from the network are forwarded (pure).
//! - `live`: the robot as Foxglove messages, served over the Foxglove WebSocket protocol.

mod config;
mod goals;
mod live;
mod robot;
mod session;

use std::process::ExitCode as ProcessExit;
use std::sync::Arc;
use std::sync::atomic::Ordering;

use clap::Parser;
use detour_bridge::cli::Cli;
use detour_interface::exit::ExitCode;

use crate::config::BridgeConfig;
use crate::live::LiveView;
use crate::robot::RobotBridge;

fn main() -> ProcessExit {
    let cli = Cli::parse();
    let _log = detour_rt::process::init_logging("info");
    let mut config = match cli
        .config
        .as_deref()
        .map(BridgeConfig::load)
        .unwrap_or_else(|| BridgeConfig::parse("", "(defaults)"))
    {
        Ok(config) => config,
        Err(e) => {
            tracing::error!("{e}");
            return ExitCode::Config.into();
        }
    };
    if cli.check_config {
        println!("configuration is valid");
        return ExitCode::Ok.into();
    }
    if let Some(addr) = cli.foxglove {
        config.foxglove.listen = Some(addr);
    }
    match run(&config) {
        Ok(()) => ExitCode::Ok,
        Err(e) => {
            tracing::error!("{e}");
            ExitCode::Software
        }
    }
    .into()
}

/// Opens the session and the Foxglove server, serves every robot on its own thread until
/// SIGINT/SIGTERM, then withdraws from the network (presence tokens go with the session).
fn run(config: &BridgeConfig) -> Result<(), Box<dyn std::error::Error>> {
    let shutdown = detour_rt::process::shutdown_on_signals()?;
    let session = session::open(&config.zenoh)?;
    tracing::info!(listen = ?config.zenoh.listen, connect = ?config.zenoh.connect, id = %session.zid(), "joined the Zenoh network");
    let _foxglove = match config.foxglove.listen {
        Some(addr) => {
            let handle = foxglove::WebSocketServer::new()
                .name("detour-bridge")
                .bind(addr.ip().to_string(), addr.port())
                .start_blocking()
                .map_err(|e| format!("cannot serve Foxglove on {addr}: {e} (is the port free?)"))?;
            tracing::info!(url = %format!("ws://{addr}"), "serving the live view to Foxglove");
            Some(handle)
        }
        None => None,
    };
    let threads: Vec<_> = config
        .robot
        .iter()
        .map(|robot| {
            let (session, ipc, robot, shutdown) =
                (session.clone(), config.ipc.clone(), robot.clone(), Arc::clone(&shutdown));
            let view = match config.foxglove.listen {
                Some(_) => {
                    let prefix = if config.robot.len() == 1 {
                        String::new()
                    } else {
                        format!("/{}", robot.network_name())
                    };
                    Some(LiveView::new(&prefix, config.foxglove.ir, config.foxglove.robot)?)
                }
                None => None,
            };
            Ok(std::thread::Builder::new().name(robot.network_name()).spawn(move || {
                let served =
                    RobotBridge::new(&session, &ipc, &robot, view).and_then(|bridge| bridge.run(&shutdown));
                if served.is_err() {
                    // One robot failing stops the bridge: a supervisor restarts it whole.
                    shutdown.store(true, Ordering::Relaxed);
                }
                served
            })?)
        })
        .collect::<Result<_, Box<dyn std::error::Error>>>()?;
    let mut failure = None;
    for thread in threads {
        if let Err(e) = thread.join().expect("a robot thread does not panic") {
            failure.get_or_insert(e);
        }
    }
    if let Err(e) = zenoh::Wait::wait(session.close()) {
        tracing::warn!(error = %e, "closing the Zenoh session failed");
    }
    failure.map_or(Ok(()), |e| Err(e.into()))
}
