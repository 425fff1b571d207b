#!/usr/bin/env bash
# The main job: sets up and builds RSP, starts rsp-server on a free loopback port, attaches a
# watcher, runs the paper's Case Study One (simulated robot) through the server with rsp-eval,
# and prints the accuracy/timing table. Outputs go to out/.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${RSP_BUILD_DIR:-$root/build}
out=$root/out
"$root/scripts/setup.sh"
"$root/scripts/build.sh"
mkdir -p "$out"
rm -f "$out/server.port"

# The robot is replayed as fast as the server acknowledges (not at 1x): a deep watcher queue lets
# the evaluating watcher see every step instead of conflated ones.
"$build/server/rsp-server" --listen 127.0.0.1:0 --port-file "$out/server.port" \
  --watcher-queue 100000 > "$out/server.log" 2>&1 &
server_pid=$!
watch_pid=""
cleanup() {
  [ -n "$watch_pid" ] && kill "$watch_pid" 2>/dev/null || true
  kill -TERM "$server_pid" 2>/dev/null || true
  wait "$server_pid" 2>/dev/null || true
}
trap cleanup EXIT
for _ in $(seq 100); do [ -s "$out/server.port" ] && break; sleep 0.1; done
[ -s "$out/server.port" ] || { echo "rsp-server did not start; see $out/server.log"; exit 1; }
address=127.0.0.1:$(cat "$out/server.port")
echo "rsp-server listening on $address"

session=case-study-one-demo
"$build/clients/rsp-watch" --server "$address" --session "$session" --wait-seconds 30 \
  --every 500 --record "$out/watch.jsonl" > "$out/watch.log" 2>&1 &
watch_pid=$!

"$build/clients/eval/rsp-eval" --server "$address" --session-id "$session" \
  --scenario case-study-one --algorithm ekf --seed 1 \
  --json "$out/case-study-one-ekf.json" --trajectory-csv "$out/case-study-one-ekf.csv" \
  --map-csv "$out/case-study-one-ekf-map.csv"

wait "$watch_pid" || true
watch_pid=""
echo
echo "watcher (rsp-watch, every 500th update):"
tail -n 4 "$out/watch.log"
echo
echo "outputs: $out/case-study-one-ekf.json (figures), $out/case-study-one-ekf.csv (trajectories),"
echo "         $out/case-study-one-ekf-map.csv (map), $out/watch.jsonl (every update the watcher saw),"
echo "         $out/server.log"
