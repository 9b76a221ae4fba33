#!/bin/bash
# What a flood of goals from the network costs the bridge and the robot's loop: detourd (no
# driver) and a bridge allowing goals, fresh for each window; one Zenoh client on loopback puts
# goals as fast as it can in the flood windows, and watches only in the others. Prints, per
# window, the load average, the bridge's and the client's CPU, the goals put, forwarded and
# refused, and the daemon's lateness over its run (from its final log line).
# Build first: cargo build --release -p detourd -p detour-bridge --example goal_flood
set -u
cd "$(dirname "$0")/../.."
T=target/release
DIR=/tmp/bench-goal-flood
SECONDS_RUN=${SECONDS_RUN:-10}
export DETOUR_IPC_ROOT=$DIR/ipc/ DETOUR_IPC_PREFIX=bgf_ DETOUR_RECORD_DIR=$DIR/record
rm -rf $DIR; mkdir -p $DIR
cat > $DIR/bridge.toml <<T
[zenoh]
listen = ["tcp/127.0.0.1:17449"]
[[robot]]
namespace = "flood"
name = "alpha"
allow_goals = true
T
for window in quiet flood quiet flood; do
  $T/detourd --namespace flood 2>$DIR/detourd-$window.log & D=$!
  $T/detour-bridge --config $DIR/bridge.toml 2>$DIR/bridge-$window.log & B=$!
  sleep 2
  echo "== $window, load average $(cut -d' ' -f1-3 /proc/loadavg)"
  flag=$([ $window = flood ] && echo --flood)
  $T/examples/goal_flood --connect tcp/127.0.0.1:17449 --robot alpha --seconds $SECONDS_RUN $flag \
    --pid "bridge=$B" --pid "detourd=$D"
  kill $B; wait $B
  kill $D; wait $D
  grep -o 'lateness_p50_us=[0-9.]* lateness_p99_us=[0-9.]* lateness_max_us=[0-9.]*' $DIR/detourd-$window.log
  echo "'new goal' lines: $(grep -c 'new goal' $DIR/detourd-$window.log)"
done
rm -rf $DIR
