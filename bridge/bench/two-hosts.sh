#!/bin/bash
# Two "hosts" on one machine: A runs detourd, detour-sim and a bridge; B a bridge connected to A.
set -u
cd "$(dirname "$0")/../.."
T=target/release
export DETOUR_IPC_ROOT=/tmp/bench-bridge-a/ DETOUR_IPC_PREFIX=bba_
rm -rf /tmp/bench-bridge-a /tmp/bench-bridge-b; mkdir -p /tmp/bench-bridge-a /tmp/bench-bridge-b
cat > /tmp/bench-bridge-a/bridge.toml <<T
[zenoh]
listen = ["tcp/127.0.0.1:17447"]
[[robot]]
namespace = "bench"
name = "alpha"
T
cat > /tmp/bench-bridge-b/bridge.toml <<T
[zenoh]
listen = ["tcp/127.0.0.1:17448"]
connect = ["tcp/127.0.0.1:17447"]
[[robot]]
namespace = "benchb"
name = "beta"
T
$T/detourd --namespace bench 2>/tmp/bench-bridge-a/detourd.log & D=$!
$T/detour-bridge --config /tmp/bench-bridge-a/bridge.toml 2>/tmp/bench-bridge-a/bridge.log & BA=$!
DETOUR_IPC_ROOT=/tmp/bench-bridge-b/ DETOUR_IPC_PREFIX=bbb_ $T/detour-bridge --config /tmp/bench-bridge-b/bridge.toml 2>/tmp/bench-bridge-b/bridge.log & BB=$!
sleep 2
$T/detour-sim run scenarios/lab-demo-obstacle.toml --namespace bench --json > /tmp/bench-bridge-a/sim.json 2>/tmp/bench-bridge-a/sim.log & S=$!
sleep 1
$T/examples/bridge_latency --connect tcp/127.0.0.1:17448 --robot alpha --namespace bench --seconds ${SECONDS_RUN:-25} \
   --pid "detourd=$D" --pid "bridge A (1 robot)=$BA" --pid "bridge B (0 local traffic)=$BB" --pid "detour-sim=$S"
kill $S $BA $BB 2>/dev/null; wait $S $BA $BB 2>/dev/null
kill $D; wait $D
tail -1 /tmp/bench-bridge-a/sim.json
