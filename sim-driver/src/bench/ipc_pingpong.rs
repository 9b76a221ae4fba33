//! Figure 2b: IPC latency measured as iceoryx2's own benchmark measures it: a ping-pong
//! between two processes, each busy-polling, one message in flight; half of each round trip
//! is one one-way latency. Unlike the one-way figure it needs no shared clock and no pacing
//! (the next ping leaves as soon as the pong is back), so both ends stay hot in their caches.
//!
//! The bench process pings on namespace `<ns>` (iceoryx2) or socket `<ns>.sock`; the child
//! (`detour-sim bench-peer --wait echo`) sends every sample straight back on `<ns>-back`.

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
                End::Uds { socket, peer: dir.join(format!("{send_ns}.sock")) }
            }
        }
    }

    fn send(&self, sample: IrSample) {
        match self {
            End::Iceoryx2 { publisher, .. } => {
                publisher.update_connections();
                publisher.send(sample).expect("send");
            }
            // Until the other end has bound its socket, a send fails: the retry covers it.
            End::Uds { socket, peer } => drop(socket.send_to(&encode(&sample), peer)),
        }
    }

    fn try_receive(&self) -> Option<IrSample> {
        match self {
            End::Iceoryx2 { subscriber, .. } => subscriber.latest().expect("receive"),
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

/// Half of each of `count` round trips, ns.
fn run(sandbox: &Sandbox, transport: Transport, count: usize, stop: &AtomicBool) -> Distribution {
    let namespace = format!("pingpong-{transport:?}").to_lowercase();
    let peer = Peer::start(sandbox, transport, Wait::Echo, count, &namespace);
    let end = End::open(transport, &sandbox.ipc(), &namespace, &back_name(&namespace), &sandbox.root);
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
                break monotonic_now_ns();
            }
            if monotonic_now_ns() - ping > RETRY_NS {
                ping = monotonic_now_ns();
                end.send(IrSample { seq, timestamp_ns: ping, raw: [76; 6], reserved: 0 });
            }
            std::hint::spin_loop();
        };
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
        format!("IrSample (32 B), {count} round trips back to back, both ends busy-polling"),
        iceoryx2,
    )
    .with_baseline("Unix datagram socket", uds, Ratio::BaselineOverValue)
    .with_extra(serde_json::json!({ "mean_ratio_socket_over_iceoryx2": mean_ratio }))
}
