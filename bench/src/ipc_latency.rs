//! Figure 2: one-way latency of the real IR payload between two processes, iceoryx2 against a
//! Unix-domain datagram socket carrying the same 32 bytes, each polled and blocking.
//!
//! The bench process sends; a child (`detour-bench peer`) receives and reports, for every
//! sample, its receive time minus the timestamp the sender wrote into it (CLOCK_MONOTONIC).

use std::io::{BufRead, BufReader, Lines};
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::process::{ChildStdout, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use detour_interface::ipc::IpcConfig;
use detour_interface::messages::IrSample;
use detour_link::Link;
use detour_rt::child::Reaped;
use detour_rt::{monotonic_now_ns, sleep_until_ns};
use serde::{Deserialize, Serialize};

use super::round_trip::SILENCE_NS;
use super::stats::Distribution;
use super::{Figure, Ratio, Sandbox, sibling};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
pub enum Transport {
    Iceoryx2,
    Uds,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
pub enum Wait {
    /// Busy polling.
    Poll,
    /// Blocking wake-up: iceoryx2 event listener, or a blocking `recv`.
    Block,
    /// No measurement: send every sample straight back (the ping-pong of [`super::ipc_pingpong`]).
    Echo,
}

const EVENT: &str = "bench_wakeup";

/// The IR sample as the 32 bytes of its `#[repr(C)]` layout (docs/interface.md).
pub fn encode(sample: &IrSample) -> [u8; 32] {
    let mut bytes = [0u8; 32];
    bytes[0..8].copy_from_slice(&sample.seq.to_le_bytes());
    bytes[8..16].copy_from_slice(&sample.timestamp_ns.to_le_bytes());
    for (i, raw) in sample.raw.iter().enumerate() {
        bytes[16 + 2 * i..18 + 2 * i].copy_from_slice(&raw.to_le_bytes());
    }
    bytes
}

fn timestamp_of(bytes: &[u8]) -> u64 {
    u64::from_le_bytes(bytes[8..16].try_into().expect("32-byte sample"))
}

/// The inverse of [`encode`].
pub fn decode(bytes: &[u8]) -> IrSample {
    let word = |i: usize| u64::from_le_bytes(bytes[i..i + 8].try_into().expect("32-byte sample"));
    let raw = std::array::from_fn(|i| u16::from_le_bytes([bytes[16 + 2 * i], bytes[17 + 2 * i]]));
    IrSample { seq: word(0), timestamp_ns: timestamp_of(bytes), raw, reserved: 0 }
}

/// The receiving side, run in the child process. Prints `ready`, then one JSON array of
/// latencies (ns) once the last of `count` samples arrived (or the sender fell silent).
pub fn peer(transport: Transport, wait: Wait, count: usize, ipc: &IpcConfig, namespace: &str, socket: &Path) {
    if wait == Wait::Echo {
        return super::ipc_pingpong::echo(transport, count, ipc, namespace, socket);
    }
    let mut latencies = Vec::with_capacity(count);
    let mut last_seq = 0u64;
    let mut last_arrival = monotonic_now_ns();
    let done = |latencies: &Vec<u64>, last_seq: u64, last_arrival: u64| {
        last_seq >= count as u64 || monotonic_now_ns() - last_arrival > SILENCE_NS || latencies.len() >= count
    };
    match transport {
        Transport::Iceoryx2 => {
            let link = Link::attach(ipc, namespace, "bench-peer").expect("peer attaches");
            let subscriber = link.subscriber::<IrSample>().expect("subscriber");
            let listener = link.listener(EVENT).expect("event listener");
            println!("ready");
            while !done(&latencies, last_seq, last_arrival) {
                if wait == Wait::Block {
                    listener.wait(std::time::Duration::from_millis(100)).expect("listener waits");
                }
                subscriber
                    .drain(|s| {
                        let now = monotonic_now_ns();
                        latencies.push(now.saturating_sub(s.timestamp_ns));
                        (last_seq, last_arrival) = (s.seq, now);
                    })
                    .expect("receive");
            }
        }
        Transport::Uds => {
            let _ = std::fs::remove_file(socket);
            let receiver = UnixDatagram::bind(socket).expect("bind the socket");
            receiver.set_nonblocking(wait == Wait::Poll).expect("socket mode");
            receiver.set_read_timeout(Some(std::time::Duration::from_millis(100))).expect("socket timeout");
            println!("ready");
            let mut buffer = [0u8; 64];
            while !done(&latencies, last_seq, last_arrival) {
                match receiver.recv(&mut buffer) {
                    Ok(32) => {
                        let now = monotonic_now_ns();
                        latencies.push(now.saturating_sub(timestamp_of(&buffer)));
                        last_seq = u64::from_le_bytes(buffer[0..8].try_into().expect("32 bytes"));
                        last_arrival = now;
                    }
                    Ok(_) => {}
                    Err(e)
                        if matches!(
                            e.kind(),
                            std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                        ) =>
                    {
                        std::hint::spin_loop()
                    }
                    Err(e) => panic!("recv failed: {e}"),
                }
            }
            let _ = std::fs::remove_file(socket);
        }
    }
    println!("{}", serde_json::to_string(&latencies).expect("numbers serialise"));
}

/// A `detour-bench peer` child process in the sandbox, started and ready.
pub(super) struct Peer {
    child: Reaped,
    lines: Lines<BufReader<ChildStdout>>,
    /// The Unix socket it receives on (for [`Transport::Uds`]).
    pub socket: PathBuf,
}

impl Peer {
    /// Starts the peer for `transport` and `wait` on `namespace` and waits for its "ready".
    pub(super) fn start(
        sandbox: &Sandbox,
        transport: Transport,
        wait: Wait,
        count: usize,
        namespace: &str,
    ) -> Self {
        let socket = sandbox.root.join(format!("{namespace}.sock"));
        let mut command = sibling(sandbox, "detour-bench");
        command
            .arg("peer")
            .arg("--transport")
            .arg(format!("{transport:?}").to_lowercase())
            .arg("--wait")
            .arg(format!("{wait:?}").to_lowercase())
            .arg("--count")
            .arg(count.to_string())
            .arg("--namespace")
            .arg(namespace)
            .arg("--socket")
            .arg(&socket)
            .stdout(Stdio::piped());
        let mut child = Reaped::spawn(&mut command).expect("the benchmark peer starts");
        let mut lines = BufReader::new(child.take_stdout().expect("piped stdout")).lines();
        assert_eq!(lines.next().and_then(Result::ok).as_deref(), Some("ready"), "the peer did not start");
        Self { child, lines, socket }
    }

    /// Reads the peer's last line (its report) and reaps it.
    pub(super) fn finish(mut self) -> Option<String> {
        let report = self.lines.next().and_then(Result::ok);
        let _ = self.child.wait();
        report
    }
}

/// Sends `count` samples, one every `interval`, and collects the peer's measurements.
fn run(
    sandbox: &Sandbox,
    transport: Transport,
    wait: Wait,
    count: usize,
    interval: Duration,
    stop: &AtomicBool,
) -> Distribution {
    let namespace = format!("ipc-{transport:?}-{wait:?}").to_lowercase();
    let peer = Peer::start(sandbox, transport, wait, count, &namespace);
    let socket = peer.socket.clone();
    let link = Link::attach(&sandbox.ipc(), &namespace, "bench-sender").expect("sender attaches");
    let (publisher, notifier) =
        (link.publisher::<IrSample>().expect("publisher"), link.notifier(EVENT).expect("event notifier"));
    let sender = UnixDatagram::unbound().expect("socket");
    publisher.update_connections();
    std::thread::sleep(Duration::from_millis(100)); // let the ports connect
    let mut next = monotonic_now_ns();
    // On a stop the peer gives up after its silence timeout, and reports what it has.
    for seq in (1..=count as u64).take_while(|_| !stop.load(Ordering::Relaxed)) {
        next += interval.as_nanos() as u64;
        let _ = sleep_until_ns(next);
        let sample = IrSample { seq, timestamp_ns: monotonic_now_ns(), raw: [76; 6], reserved: 0 };
        match transport {
            Transport::Iceoryx2 => {
                publisher.send(sample).expect("send");
                if wait == Wait::Block {
                    notifier.notify();
                }
            }
            Transport::Uds => {
                sender.send_to(&encode(&sample), &socket).expect("send_to");
            }
        }
    }
    let json = peer.finish().expect("the peer reports");
    Distribution::from_u64(serde_json::from_str::<Vec<u64>>(&json).expect("latencies"))
}

pub fn measure(sandbox: &Sandbox, count: usize, stop: &AtomicBool) -> Vec<Figure> {
    let interval = Duration::from_micros(200);
    let one_way = [Wait::Poll, Wait::Block].into_iter().map(|wait| {
        let iceoryx2 = run(sandbox, Transport::Iceoryx2, wait, count, interval, stop);
        let uds = run(sandbox, Transport::Uds, wait, count, interval, stop);
        let (name, how) = match wait {
            Wait::Poll => ("IPC one-way, busy polling", "receiver spins on receive()"),
            Wait::Block | Wait::Echo => {
                ("IPC one-way, blocking wake-up", "iceoryx2 event listener / blocking recv")
            }
        };
        let settings = format!("IrSample (32 B), one every {} us, {how}", interval.as_micros());
        Figure::new("ipc", format!("{name}: iceoryx2"), settings, iceoryx2).with_baseline(
            "Unix datagram socket",
            uds,
            Ratio::BaselineOverValue,
        )
    });
    let mut figures: Vec<Figure> = one_way.collect();
    figures.extend(super::ipc_pingpong::measure(sandbox, count, stop));
    figures
}
