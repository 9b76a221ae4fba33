#!/bin/sh
# Sensor-to-wheels latency and IPC in one command (docs/benchmarks.md, sections 2 and 4):
#  1. `detour-bench --only ipc,e2e`: iceoryx2 against the Unix socket (one-way, blocking,
#     ping-pong pinned), and end to end with the bench's own driver: free, phase-locked and
#     wake-on-sample, 100 Hz and 1 kHz, SCHED_OTHER and SCHED_FIFO (about 6 minutes);
#  2. examples/python/driver.py as the driver (100 Hz, polls every 200 µs after a sample),
#     for each `phase_lock` value, SCHED_OTHER and SCHED_FIFO 80, 20 s each, the daemon and the
#     driver pinned to CPUs of their own when there are two.
# The load average is written beside every part (load.txt). Needs `cargo build --release` and a
# Python with iceoryx2: target/py-venv (made by `cargo test --release -p detour-tests --test
# python_driver`) or $PYTHON. Usage: bench/sensor-to-wheels.sh [OUT_DIR]
set -eu
repo=$(cd "$(dirname "$0")/.." && pwd)
out=${1:-sensor-to-wheels-output}
bin=$repo/target/release
python=${PYTHON:-$repo/target/py-venv/bin/python}
mkdir -p "$out"
load() { echo "$1: $(date -u +%FT%TZ) load $(cut -d' ' -f1-3 /proc/loadavg)" | tee -a "$out/load.txt"; }

: > "$out/load.txt"
load "bench start"
"$bin/detour-bench" --only ipc,e2e --out "$out/bench" > "$out/bench.txt"
load "bench end"

cpus=$(nproc)
daemon_cpu=$((cpus - 1))
for policy in other fifo; do
    for lock in off sensor wake; do
        root=$(mktemp -d /tmp/detour-py-XXXXXX)
        prefix="dpy$$${policy}${lock}_"
        config="$root/detourd.toml"
        printf '[loop]\nphase_lock = "%s"\n[realtime]\n' "$lock" > "$config"
        run=""
        if [ "$policy" = fifo ]; then
            printf 'policy = "fifo"\npriority = 80\n' >> "$config"
            run="chrt -f 80"
        fi
        if [ "$cpus" -ge 2 ]; then
            printf 'cpu_affinity = [%s]\n' "$daemon_cpu" >> "$config"
            run="taskset -c 0 $run"
        fi
        load "python $policy $lock start"
        DETOUR_IPC_ROOT="$root/" DETOUR_IPC_PREFIX="$prefix" \
            "$bin/detourd" --namespace py --config "$config" 2> "$out/detourd-$policy-$lock.log" &
        daemon=$!
        # A goal out of reach: the run ends on its timeout (exit 4) with 20 s of latencies.
        DETOUR_IPC_ROOT="$root/" DETOUR_IPC_PREFIX="$prefix" \
            $run "$python" "$repo/examples/python/driver.py" --namespace py --goal 50 50 \
            --timeout 20 --json 2> "$out/python-$policy-$lock.log" | tail -n 1 > "$out/python-$policy-$lock.json" || true
        kill -INT "$daemon"
        wait "$daemon" || true
        load "python $policy $lock end"
        rm -rf "$root"
        rm -f /dev/shm/"$prefix"*
    done
done

cat "$out/bench.txt"
echo
echo "Python driver (examples/python/driver.py), IR sample to command picked up, ms (from 2 s"
echo "after the first command; 'first 2 s': the worst before, while the daemon verifies the rate):"
printf '%-8s %-8s %8s %8s %8s %8s %8s %10s\n' policy lock commands p50 p90 p99 max "first 2 s"
for policy in other fifo; do
    for lock in off sensor wake; do
        python3 - "$out/python-$policy-$lock.json" "$policy" "$lock" <<'PY'
import json, sys
try:
    r = json.load(open(sys.argv[1]))
except (OSError, ValueError):
    print(f"{sys.argv[2]:<8} {sys.argv[3]:<8} no result (see the .log files)")
    sys.exit()
f = lambda v: "-" if v is None else f"{v:.3f}"
print(f"{sys.argv[2]:<8} {sys.argv[3]:<8} {r['commands']:>8} {f(r['latency_p50_ms']):>8} "
      f"{f(r['latency_p90_ms']):>8} {f(r['latency_p99_ms']):>8} {f(r['latency_max_ms']):>8} "
      f"{f(r['startup_latency_max_ms']):>10}")
PY
    done
done
echo
cat "$out/load.txt"
