//! Figure 2b: IPC latency measured as iceoryx2's own benchmark measures it: a ping-pong
//! between two processes, each busy-polling, one message in flight; half of each round trip
//! is one one-way latency. Unlike the one-way figure it needs no shared clock and no pacing
//! (the next ping leaves as soon as the pong is back), so both ends stay hot in their caches.
//! The trips are timed one by one and then many together, as upstream ([`round_trip`]).
//!
//! The bench process pings on namespace `<ns>` (iceoryx2) or socket `<ns>.sock`; the child
//! (`detour-bench peer --wait echo`) sends every sample straight back on `<ns>-back`.
//! As upstream, each end is pinned to a CPU of its own (the pinging thread to the first usable
//! CPU, the echo to the last), here at SCHED_FIFO where permitted (on a shared host a pinned
//! SCHED_OTHER spinner shares its CPU with whatever else runs there, in slices of ms), and
//! polls with one non-blocking receive per turn. iceoryx2 goes through the daemon's own path
//! (`Link`, the channel's QoS, `send` loaning on the critical path); the socket is used at its
//! best too: a connected datagram socket (`send`, no address lookup per message), non-blocking
//! `recv` in the same busy loop.

use std::os::unix::net::UnixDatagram;
use std::path::Path;
use std::sync::atomic::AtomicBool;

use detour_interface::ipc::IpcConfig;
use detour_interface::messages::IrSample;
use detour_link::Link;

use serde::Serialize;

use super::ipc_latency::{Peer, Transport, Wait, decode, encode};
use super::round_trip::{self, RoundTrips, Trip};
use super::{Figure, Ratio, Sandbox};

/// A ping whose pong does not come back within this time is sent again (ports connecting).
const RETRY_NS: u64 = 10_000_000;

fn back_name(namespace: &str) -> String {
    format!("{namespace}-back")
}

/// One end's send and non-blocking receive, over either transport.
enum End {
    Iceoryx2 {
        publisher: detour_link::Publisher<IrSample>,
        subscriber: detour_link::Subscriber<IrSample>,
        _links: Box<(Link, Link)>,
    },
    Uds {
        socket: UnixDatagram,
        peer: std::path::PathBuf,
        connected: std::cell::Cell<bool>,
    },
}

impl End {
    /// `send_ns` is where this end sends to, `receive_ns` where it listens.
    fn open(transport: Transport, ipc: &IpcConfig, send_ns: &str, receive_ns: &str, dir: &Path) -> End {
        match transport {
            Transport::Iceoryx2 => {
                let out = Link::attach(ipc, send_ns, "bench-pingpong-out").expect("attach");
                let back = Link::attach(ipc, receive_ns, "bench-pingpong-in").expect("attach");
                End::Iceoryx2 {
                    publisher: out.publisher().expect("publisher"),
                    subscriber: back.subscriber().expect("subscriber"),
                    _links: Box::new((out, back)),
                }
            }
            Transport::Uds => {
                let own = dir.join(format!("{receive_ns}.sock"));
                let _ = std::fs::remove_file(&own);
                let socket = UnixDatagram::bind(&own).expect("bind the socket");
                socket.set_nonblocking(true).expect("non-blocking");
                End::Uds { socket, peer: dir.join(format!("{send_ns}.sock")), connected: false.into() }
            }
        }
    }

    fn send(&self, sample: IrSample) {
        match self {
            // (`send` connects to new subscribers itself.)
            End::Iceoryx2 { publisher, .. } => publisher.send(sample).expect("send"),
            // Until the other end has bound its socket, connecting fails: the retry covers it.
            End::Uds { socket, peer, connected } => {
                if !connected.get() {
                    connected.set(socket.connect(peer).is_ok());
                }
                drop(socket.send(&encode(&sample)));
            }
        }
    }

    fn try_receive(&self) -> Option<IrSample> {
        match self {
            End::Iceoryx2 { subscriber, .. } => subscriber.try_receive().expect("receive"),
            End::Uds { socket, .. } => {
                let mut buffer = [0u8; 64];
                match socket.recv(&mut buffer) {
                    Ok(32) => Some(decode(&buffer)),
                    _ => None,
                }
            }
        }
    }
}

/// The echoing side, run in the child process: prints `ready`, returns every ping at once,
/// polling as the pinging end does ([`round_trip::wait`]).
pub fn echo(transport: Transport, count: usize, ipc: &IpcConfig, namespace: &str, socket: &Path) {
    let dir = socket.parent().expect("the socket's directory");
    pin_to(usable_cpus().last().copied());
    let end = End::open(transport, ipc, &back_name(namespace), namespace, dir);
    println!("ready");
    loop {
        let mut ping = None;
        if round_trip::wait(|| end.try_receive().map(|s| ping = Some(s)).is_some(), None, || {}) == Trip::Lost
        {
            break;
        }
        let sample = ping.expect("answered");
        end.send(sample);
        if sample.seq >= round_trip::last_seq(count) {
            break;
        }
    }
    println!("[]");
}

pub(super) fn usable_cpus() -> Vec<usize> {
    detour_rt::usable_cpus().unwrap_or_default()
}

/// Pins the calling thread to `cpu` when there are two CPUs or more to share between the ends,
/// and raises it to SCHED_FIFO 80 where permitted (a round trip takes about a microsecond, so
/// a whole run spins far less than the kernel's real-time throttling allows). On one CPU it
/// does neither: two ends spinning at SCHED_FIFO there would starve each other.
pub(super) fn pin_to(cpu: Option<usize>) {
    let Some(cpu) = cpu.filter(|_| usable_cpus().len() >= 2) else { return };
    if let Err(e) = detour_rt::set_cpu_affinity(&[cpu]) {
        eprintln!("bench: cannot pin the ping-pong end to CPU {cpu}: {e}");
    }
    // Not permitted: the end stays at SCHED_OTHER, and the figure says so by its tail.
    let _ = detour_rt::set_scheduling(detour_rt::SchedulingPolicy::Fifo(80));
}

/// Round trips to the echo child from a thread pinned to the first CPU.
/// (The echo is started first: a child inherits the CPUs and policy of the thread that starts it.)
fn run(sandbox: &Sandbox, transport: Transport, count: usize, stop: &AtomicBool) -> RoundTrips {
    let namespace = format!("pingpong-{transport:?}").to_lowercase();
    let peer = Peer::start(sandbox, transport, Wait::Echo, count, &namespace);
    let trips = std::thread::scope(|scope| {
        scope
            .spawn(|| {
                pin_to(usable_cpus().first().copied());
                let end =
                    End::open(transport, &sandbox.ipc(), &namespace, &back_name(&namespace), &sandbox.root);
                let sample = |seq| IrSample { seq, timestamp_ns: 0, raw: [76; 6], reserved: 0 };
                round_trip::time(count, stop, |seq| {
                    end.send(sample(seq));
                    let pong = || end.try_receive().is_some_and(|s| s.seq == seq);
                    let trip = round_trip::wait(pong, Some(RETRY_NS), || end.send(sample(seq)));
                    if trip == Trip::Lost {
                        eprintln!("bench: no pong for ping {seq} ({transport:?}): the echo stopped");
                    }
                    trip
                })
            })
            .join()
            .expect("the ping thread does not panic")
    });
    peer.finish();
    trips
}

/// Beside the ping-pong: the mean ratio, and upstream's figure (round trips timed together).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PingPongExtra {
    pub mean_ratio_socket_over_iceoryx2: f64,
    pub batch_half_mean_ns: Batch,
    pub batch_ratio_socket_over_iceoryx2: Option<f64>,
}

/// Upstream's figure of each transport: the mean half round trip of a batch timed together, ns.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Batch {
    pub iceoryx2: Option<f64>,
    pub socket: Option<f64>,
}

/// Beside the floor: how many of its hand-overs each transport costs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FloorExtra {
    pub batch_half_mean_ns: Option<f64>,
    pub iceoryx2_over_floor_p50: f64,
    pub socket_over_floor_p50: f64,
    pub iceoryx2_over_floor_batch_mean: Option<f64>,
    pub socket_over_floor_batch_mean: Option<f64>,
}

/// The ping-pong of iceoryx2 and of the socket (one figure, the socket its baseline), then the
/// bare cache line's ([`super::ipc_floor`]) with how many of its hand-overs each costs.
pub fn measure(sandbox: &Sandbox, count: usize, stop: &AtomicBool) -> Vec<Figure> {
    let iceoryx2 = run(sandbox, Transport::Iceoryx2, count, stop);
    let uds = run(sandbox, Transport::Uds, count, stop);
    let floor = super::ipc_floor::measure(count, stop);
    let over = |a: Option<f64>, b: Option<f64>| a.zip(b).map(|(a, b)| a / b);
    let ping_pong = Figure::new(
        "ipc",
        "IPC ping-pong, round trip / 2 (iceoryx2's method): iceoryx2",
        format!(
            "IrSample (32 B), {count} round trips each timed alone, then {count} timed together (upstream's figure: batch mean), both ends busy-polling (one receive per poll, the clock read every {} polls), each pinned to its own CPU at SCHED_FIFO 80 where permitted; socket connected",
            round_trip::POLLS_PER_CLOCK_READ
        ),
        iceoryx2.halves.clone(),
    )
    .with_baseline("Unix datagram socket", uds.halves.clone(), Ratio::BaselineOverValue)
    .with_extra(PingPongExtra {
        mean_ratio_socket_over_iceoryx2: uds.halves.mean_ns / iceoryx2.halves.mean_ns,
        batch_half_mean_ns: Batch { iceoryx2: iceoryx2.batch_half_mean_ns, socket: uds.batch_half_mean_ns },
        batch_ratio_socket_over_iceoryx2: over(uds.batch_half_mean_ns, iceoryx2.batch_half_mean_ns),
    });
    let floor_figure = Figure::new(
        "ipc",
        "IPC floor: one cache line between the pinned CPUs, round trip / 2",
        format!(
            "two threads pinned and scheduled as the ping-pong's ends, one atomic u64 each way (its own 128-byte line pair), same timing: {count} round trips alone, {count} together"
        ),
        floor.halves.clone(),
    )
    .with_extra(FloorExtra {
        batch_half_mean_ns: floor.batch_half_mean_ns,
        iceoryx2_over_floor_p50: iceoryx2.halves.p50_ns / floor.halves.p50_ns,
        socket_over_floor_p50: uds.halves.p50_ns / floor.halves.p50_ns,
        iceoryx2_over_floor_batch_mean: over(iceoryx2.batch_half_mean_ns, floor.batch_half_mean_ns),
        socket_over_floor_batch_mean: over(uds.batch_half_mean_ns, floor.batch_half_mean_ns),
    });
    vec![ping_pong, floor_figure]
}
