//! What a flood of goals from the network costs: the figures of docs/benchmarks.md
//! ("detour-bridge", the flood). One Zenoh client puts goals for a robot as fast as it can
//! (with `--flood`; without it, it only watches), over a loopback endpoint, for `--seconds`;
//! then it prints how many it put, the bridge's goal counters, and with `--pid NAME=PID` each
//! process's CPU share over the window. `bridge/bench/goal-flood.sh` runs it beside the same
//! window without the flood.

use std::time::{Duration, Instant};

use clap::Parser;
use detour_interface::ipc::Channel;
use detour_interface::messages::Goal;
use detour_interface::remote::{bridge_key, encode, encoding, key};
use zenoh::Wait;

#[derive(Debug, Parser)]
struct Args {
    /// The bridge's Zenoh endpoint, on loopback only: tcp/127.0.0.1:<port>.
    #[arg(long)]
    connect: String,
    /// The robot's network name.
    #[arg(long)]
    robot: String,
    #[arg(long, default_value_t = 10)]
    seconds: u64,
    /// Put goals as fast as possible; without it the window passes with none.
    #[arg(long)]
    flood: bool,
    /// A process to measure, as NAME=PID (repeatable).
    #[arg(long = "pid")]
    pids: Vec<String>,
}

/// CPU time of every thread of `pid`, ns (the scheduler's own accounting).
fn cpu_ns(pid: &str) -> u64 {
    let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) else { return 0 };
    tasks
        .flatten()
        .filter_map(|t| std::fs::read_to_string(t.path().join("schedstat")).ok())
        .filter_map(|s| s.split_whitespace().next().and_then(|v| v.parse::<u64>().ok()))
        .sum()
}

/// A client session to `endpoint`, which must be a loopback TCP endpoint; no scouting.
fn loopback_client(endpoint: &str) -> zenoh::Session {
    assert!(endpoint.starts_with("tcp/127.0.0.1:"), "--connect must be tcp/127.0.0.1:<port>, not {endpoint}");
    let mut config = zenoh::Config::default();
    for (k, v) in [
        ("mode", "\"client\"".to_owned()),
        ("connect/endpoints", serde_json::to_string(&[endpoint]).expect("a string")),
        ("scouting/multicast/enabled", "false".to_owned()),
    ] {
        config.insert_json5(k, &v).expect("a valid setting");
    }
    zenoh::open(config).wait().expect("the client connects to the bridge")
}

/// Puts goals for `robot` until `window` has passed; returns how many.
fn flood(session: &zenoh::Session, robot: &str, window: Duration) -> u64 {
    let publisher = session
        .declare_publisher(key(robot, Channel::Goal))
        .encoding(zenoh::bytes::Encoding::APPLICATION_OCTET_STREAM.with_schema(encoding::<Goal>()))
        .wait()
        .expect("a goal publisher");
    let start = Instant::now();
    let mut puts = 0u64;
    while start.elapsed() < window {
        // Every goal another, so that each would be a new goal for the robot.
        let goal = Goal { seq: 0, timestamp_ns: 0, x: 0.3 + (puts % 1000) as f64 * 1e-5, y: 0.5 };
        publisher.put(encode(&goal).to_vec()).wait().expect("a put");
        puts += 1;
    }
    puts
}

/// The bridge's counters of `robot`, as its JSON answer says.
fn counters(session: &zenoh::Session, robot: &str) -> String {
    let replies = session.get(bridge_key(robot)).wait().expect("a query");
    let reply = replies.recv().expect("the bridge answers");
    let body = reply.result().expect("its counters").payload().try_to_string().expect("UTF-8");
    body.into_owned()
}

fn main() {
    let args = Args::parse();
    let session = loopback_client(&args.connect);
    std::thread::sleep(Duration::from_secs(1)); // the connection settles before measuring
    let pids: Vec<(&str, &str)> = args.pids.iter().filter_map(|p| p.split_once('=')).collect();
    let before: Vec<u64> = pids.iter().map(|(_, pid)| cpu_ns(pid)).collect();
    let start = Instant::now();
    let window = Duration::from_secs(args.seconds);
    let puts = if args.flood { flood(&session, &args.robot, window) } else { 0 };
    std::thread::sleep(window.saturating_sub(start.elapsed()));
    let elapsed_ns = start.elapsed().as_nanos() as f64;
    println!("puts {puts} in {:.1} s ({:.0} a second)", elapsed_ns / 1e9, puts as f64 * 1e9 / elapsed_ns);
    for ((name, pid), before) in pids.iter().zip(before) {
        let share = (cpu_ns(pid) - before) as f64 / elapsed_ns * 100.0;
        println!("{name:<12} {share:.2} % of a core");
    }
    println!("bridge counters {}", counters(&session, &args.robot));
}
