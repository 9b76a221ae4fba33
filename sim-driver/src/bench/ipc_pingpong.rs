//! Figure 2b: IPC latency measured as iceoryx2's own benchmark measures it: a ping-pong
//! between two processes, each busy-polling, one message in flight; half of each round trip
//! is one one-way latency. Unlike the one-way figure it needs no shared clock and no pacing
//! (the next ping leaves as soon as the pong is back), so both ends stay hot in their caches.
//!
//! The bench process pings on namespace `<ns>` (iceoryx2) or socket `<ns>.sock`; the child
//! (`detour-sim bench-peer --wait echo`) sends every sample straight back on `<ns>-back`.
//! As upstream, each end is pinned to a CPU of its own (the pinging thread to the first usable
//! CPU, the echo to the last), here at SCHED_FIFO where permitted (on a shared host a pinned
//! SCHED_OTHER spinner shares its CPU with whatever else runs there, in slices of ms), and polls with one non-blocking receive per turn; the socket is
//! used at its best too: a connected datagram socket (`send`, no address lookup per message),
//! non-blocking `recv` in the same busy loop.

use std::os::unix::net::UnixDatagram;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

use detour_interface::ipc::{IpcConfig, Link};
use detour_interface::messages::IrSample;
use detour_rt::monotonic_now_ns;

use super::ipc_latency::{Peer, Transport, Wait, decode, encode};
use super::stats::Distribution;
use super::{Figure, Ratio, Sandbox};

/// Pings sent before measuring, to connect the ports and warm the caches.
const WARM_UP: u64 = 1_000;
/// A ping whose pong does not come back within this time is sent again (ports connecting).
const RETRY_NS: u64 = 10_000_000;
/// The echo gives up after this long without a ping.
const SILENCE_NS: u64 = 2_000_000_000;

fn back_name(namespace: &str) -> String {
    format!("{namespace}-back")
}

/// One end's send and non-blocking receive, over either transport.
enum End {
    Iceoryx2 {
        publisher: detour_interface::ipc::Publisher<IrSample>,
        subscriber: detour_interface::ipc::Subscriber<IrSample>,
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

/// The echoing side, run in the child process: prints `ready`, returns every ping at once.
pub fn echo(transport: Transport, count: usize, ipc: &IpcConfig, namespace: &str, socket: &Path) {
    let dir = socket.parent().expect("the socket's directory");
    pin_to(usable_cpus().last().copied());
    let end = End::open(transport, ipc, &back_name(namespace), namespace, dir);
    println!("ready");
    let mut last = monotonic_now_ns();
    let last_seq = WARM_UP + count as u64;
    loop {
        if let Some(sample) = end.try_receive() {
            end.send(sample);
            last = monotonic_now_ns();
            if sample.seq >= last_seq {
                break;
            }
        } else if monotonic_now_ns() - last > SILENCE_NS {
            break;
        }
        std::hint::spin_loop();
    }
    println!("[]");
}

fn usable_cpus() -> Vec<usize> {
    detour_rt::usable_cpus().unwrap_or_default()
}

/// Pins the calling thread to `cpu` when there are two CPUs or more to share between the ends,
/// and raises it to SCHED_FIFO 80 where permitted (a round trip takes about a microsecond, so
/// a whole run spins far less than the kernel's real-time throttling allows).
fn pin_to(cpu: Option<usize>) {
    if let Some(cpu) = cpu.filter(|_| usable_cpus().len() >= 2)
        && let Err(e) = detour_rt::set_cpu_affinity(&[cpu])
    {
        eprintln!("bench: cannot pin the ping-pong end to CPU {cpu}: {e}");
    }
    // Not permitted: the end stays at SCHED_OTHER, and the figure says so by its tail.
    let _ = detour_rt::set_scheduling(detour_rt::SchedulingPolicy::Fifo(80));
}

/// Half of each of `count` round trips, ns, pinging from a thread pinned to the first CPU.
/// (The echo is started first: a child inherits the CPUs and policy of the thread that starts it.)
fn run(sandbox: &Sandbox, transport: Transport, count: usize, stop: &AtomicBool) -> Distribution {
    let namespace = format!("pingpong-{transport:?}").to_lowercase();
    let peer = Peer::start(sandbox, transport, Wait::Echo, count, &namespace);
    std::thread::scope(|scope| {
        scope
            .spawn(|| {
                pin_to(usable_cpus().first().copied());
                ping(sandbox, transport, count, &namespace, peer, stop)
            })
            .join()
            .expect("the ping thread does not panic")
    })
}

fn ping(
    sandbox: &Sandbox,
    transport: Transport,
    count: usize,
    namespace: &str,
    peer: Peer,
    stop: &AtomicBool,
) -> Distribution {
    let end = End::open(transport, &sandbox.ipc(), namespace, &back_name(namespace), &sandbox.root);
    let mut halves = Vec::with_capacity(count);
    for seq in 1..=WARM_UP + count as u64 {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        let sent = monotonic_now_ns();
        let mut ping = sent;
        end.send(IrSample { seq, timestamp_ns: sent, raw: [76; 6], reserved: 0 });
        let back = loop {
            if end.try_receive().is_some_and(|s| s.seq == seq) {
                break Some(monotonic_now_ns());
            }
            if stop.load(Ordering::Relaxed) || monotonic_now_ns() - sent > SILENCE_NS {
                eprintln!("bench: no pong for ping {seq} ({transport:?}): the echo stopped");
                break None;
            }
            if monotonic_now_ns() - ping > RETRY_NS {
                ping = monotonic_now_ns();
                end.send(IrSample { seq, timestamp_ns: ping, raw: [76; 6], reserved: 0 });
            }
            std::hint::spin_loop();
        };
        let Some(back) = back else { break };
        if seq > WARM_UP && ping == sent {
            halves.push((back - sent) / 2);
        }
    }
    peer.finish();
    Distribution::from_u64(halves)
}

pub fn measure(sandbox: &Sandbox, count: usize, stop: &AtomicBool) -> Figure {
    let iceoryx2 = run(sandbox, Transport::Iceoryx2, count, stop);
    let uds = run(sandbox, Transport::Uds, count, stop);
    let mean_ratio = uds.mean_ns / iceoryx2.mean_ns;
    Figure::new(
        "ipc",
        "IPC ping-pong, round trip / 2 (iceoryx2's method): iceoryx2",
        format!(
            "IrSample (32 B), {count} round trips back to back, both ends busy-polling (one receive per turn), each pinned to its own CPU at SCHED_FIFO 80 where permitted; socket connected"
        ),
        iceoryx2,
    )
    .with_baseline("Unix datagram socket", uds, Ratio::BaselineOverValue)
    .with_extra(serde_json::json!({ "mean_ratio_socket_over_iceoryx2": mean_ratio }))
}
