#!/bin/sh
# The IPC ping-pong beside iceoryx2's own benchmark, interleaved, with the load average beside
# every figure (docs/benchmarks.md, section 2). Each round runs `detour-bench --only ipc`
# (iceoryx2, the Unix socket and the bare cache line, pinned at SCHED_FIFO 80), then every
# upstream benchmark binary given, at SCHED_FIFO 80 on the same two CPUs, 32-byte payload.
#
# The upstream binaries are built outside this repository, e.g.:
#   git --git-dir=<mirror of eclipse-iceoryx/iceoryx2> archive <tag> | tar -x -C /tmp/iox2-upstream
#   (cd /tmp/iox2-upstream && cargo build --release -p benchmark-publish-subscribe)
# The upstream tool takes CPUs 0 and 1, the bench the first and last usable CPU: the same two on
# a 2-CPU machine. It uses iceoryx2's default config: it leaves /tmp/iceoryx2 and a
# /dev/shm/iox2_*global_mgmt file behind. Needs root (chrt) and `cargo build --release`.
# Usage: bench/ipc-vs-upstream.sh OUT_DIR ROUNDS UPSTREAM_BINARY...
set -eu
repo=$(cd "$(dirname "$0")/.." && pwd)
out=$1
rounds=$2
shift 2
mkdir -p "$out"
load() { cut -d' ' -f1-3 /proc/loadavg; }
round=1
while [ "$round" -le "$rounds" ]; do
    echo "== round $round $(date -u +%FT%TZ) load $(load)" | tee -a "$out/log.txt"
    "$repo/target/release/detour-bench" --only ipc --out "$out/round-$round" \
        | sed -n '/^ipc/,/^cost/p' >> "$out/log.txt"
    echo "   load $(load)" | tee -a "$out/log.txt"
    for binary in "$@"; do
        line=$(chrt -f 80 "$binary" --bench-ipc -p 32 -i 1000000 \
            --cpu-core-participant-1 0 --cpu-core-participant-2 1 | grep 'ipc::Service ')
        echo "   $binary: ${line#*:::}  load $(load)" | tee -a "$out/log.txt"
    done
    round=$((round + 1))
done
