//! The latency the bridge adds, and what it costs: the figures of docs/benchmarks.md
//! ("detour-bridge"). Run on host A's clock (both "hosts" on one machine): it reads each status
//! and wheel command twice, locally over iceoryx2 and through Zenoh from a bridge endpoint
//! (host B's), and reports for each path the age of the sample on arrival (now − its
//! `timestamp_ns`). With `--pid NAME=PID` it also reports each process's CPU share and RSS over
//! the run. See docs/benchmarks.md for the set-up.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use clap::Parser;
use detour_interface::ipc::{Channel, IpcConfig};
use detour_interface::messages::{DaemonStatus, WheelCommand};
use detour_interface::remote::{WirePayload, decode, key};
use detour_link::Link;
use detour_rt::monotonic_now_ns;
use zenoh::Wait;

#[derive(Debug, Parser)]
struct Args {
    /// The Zenoh endpoint to read through (host B's bridge), e.g. tcp/127.0.0.1:7448.
    #[arg(long)]
    connect: String,
    /// The robot's network name.
    #[arg(long)]
    robot: String,
    /// The robot's iceoryx2 namespace on this host (read locally for comparison).
    #[arg(long)]
    namespace: String,
    #[arg(long, default_value_t = 30)]
    seconds: u64,
    /// A process to measure, as NAME=PID (repeatable).
    #[arg(long = "pid")]
    pids: Vec<String>,
}

type Ages = Arc<Mutex<Vec<u64>>>;

fn remote<T: WirePayload>(
    session: &zenoh::Session,
    key: String,
    ages: &Ages,
    stamp: fn(&T) -> u64,
) -> zenoh::pubsub::Subscriber<()> {
    let ages = Arc::clone(ages);
    session
        .declare_subscriber(key)
        .callback(move |sample| {
            let now = monotonic_now_ns();
            if let Ok(value) = decode::<T>(&sample.payload().to_bytes(), None) {
                ages.lock().unwrap().push(now.saturating_sub(stamp(&value)));
            }
        })
        .wait()
        .expect("a subscriber")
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

fn rss_kib(pid: &str) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()
        .and_then(|s| s.lines().find(|l| l.starts_with("VmRSS:")).map(str::to_owned))
        .and_then(|l| l.split_whitespace().nth(1).and_then(|v| v.parse().ok()))
        .unwrap_or(0)
}

fn percentile(sorted: &[u64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i] as f64 / 1e3
}

fn report(name: &str, ages: &mut [u64]) {
    ages.sort_unstable();
    println!(
        "{name:<28} n={:>6}  p50 {:>8.1} us  p99 {:>8.1} us  max {:>8.1} us",
        ages.len(),
        percentile(ages, 0.5),
        percentile(ages, 0.99),
        percentile(ages, 1.0)
    );
}

fn main() {
    let args = Args::parse();
    let mut config = zenoh::Config::default();
    for (k, v) in [
        ("mode", "\"peer\"".to_owned()),
        ("listen/endpoints", "[]".to_owned()),
        ("connect/endpoints", serde_json::to_string(&[&args.connect]).unwrap()),
        ("scouting/multicast/enabled", "false".to_owned()),
    ] {
        config.insert_json5(k, &v).unwrap();
    }
    let session = zenoh::open(config).wait().expect("the Zenoh session opens");
    let (remote_status, remote_cmd): (Ages, Ages) = Default::default();
    let _s = remote::<DaemonStatus>(&session, key(&args.robot, Channel::Status), &remote_status, |s| {
        s.timestamp_ns
    });
    let _c = remote::<WheelCommand>(&session, key(&args.robot, Channel::WheelCmd), &remote_cmd, |c| {
        c.timestamp_ns
    });
    let link = Link::attach(&IpcConfig::default(), &args.namespace, "bridge-latency").expect("attach");
    let status = link.subscriber::<DaemonStatus>().unwrap();
    let commands = link.subscriber::<WheelCommand>().unwrap();
    let (mut local_status, mut local_cmd) = (Vec::new(), Vec::new());
    std::thread::sleep(Duration::from_secs(2)); // connections settle before measuring
    // What queued up meanwhile is old by the settling time: not a latency.
    status.drain(|_| ()).unwrap();
    commands.drain(|_| ()).unwrap();
    remote_status.lock().unwrap().clear();
    remote_cmd.lock().unwrap().clear();
    let before: Vec<(String, String, u64)> = args
        .pids
        .iter()
        .filter_map(|p| p.split_once('=').map(|(n, pid)| (n.to_owned(), pid.to_owned(), cpu_ns(pid))))
        .collect();
    let start = monotonic_now_ns();
    let end = start + args.seconds * 1_000_000_000;
    while monotonic_now_ns() < end {
        // Polled every 100 µs: the local path's own share of the age stays small.
        status.drain(|s| local_status.push(monotonic_now_ns().saturating_sub(s.timestamp_ns))).unwrap();
        commands.drain(|c| local_cmd.push(monotonic_now_ns().saturating_sub(c.timestamp_ns))).unwrap();
        std::thread::sleep(Duration::from_micros(100));
    }
    let elapsed_ns = monotonic_now_ns() - start;
    report("status, local (iceoryx2)", &mut local_status);
    report("status, via the bridges", &mut remote_status.lock().unwrap());
    report("wheel_cmd, local (iceoryx2)", &mut local_cmd);
    report("wheel_cmd, via the bridges", &mut remote_cmd.lock().unwrap());
    for (name, pid, cpu_before) in before {
        let cpu = cpu_ns(&pid).saturating_sub(cpu_before);
        println!(
            "{name:<28} CPU {:>6.2} % of one core   RSS {:>6.1} MiB",
            cpu as f64 * 100.0 / elapsed_ns as f64,
            rss_kib(&pid) as f64 / 1024.0
        );
    }
}
