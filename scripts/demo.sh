#!/usr/bin/env bash
# The main job: sets up and builds RSP, then runs the paper's Case Study One through the whole
# service on loopback: rsp-server; rsp-player-sim, a simulated Pioneer behind the Player protocol;
# rsp-player-bridge streaming it into a session; rsp-watch following the session; and rsp-eval,
# which created the session, scores it against the ground truth and prints the table.
# rsp-web serves a live viewer of the session to any browser (its address is printed).
# Everything talks TLS with a test CA (scripts/make-certs.sh, in out/tls) and bearer tokens:
# rsp-eval and the bridge as the principal "writer", the watcher as "watcher", rsp-web with its
# own client certificate as "web" (which may watch the demo's session). Then a team of three
# simulated robots, and one of five real robots (MRCLAM Dataset 1 from ../shared), in one session.
# Outputs go to out/.
#   demo.sh [--serve]   --serve: keep the server and the viewer running until Ctrl-C
set -euo pipefail
serve=false
[ "${1:-}" = "--serve" ] && serve=true
root=$(cd "$(dirname "$0")/.." && pwd)
build=${RSP_BUILD_DIR:-$root/build}
out=$root/out
"$root/scripts/setup.sh"
"$root/scripts/build.sh"
mkdir -p "$out"
rm -f "$out"/*.port "$out/eval.txt"
tls=$out/tls
"$root/scripts/make-certs.sh" "$tls" > /dev/null
as_writer=(--tls-ca "$tls/ca.pem" --token-file "$tls/writer.token")

pids=()
cleanup() {
  for pid in "${pids[@]}"; do kill -TERM "$pid" 2>/dev/null || true; done
  wait 2>/dev/null || true
}
trap cleanup EXIT
wait_for_file() {
  for _ in $(seq 300); do [ -s "$1" ] && return 0; sleep 0.1; done
  echo "timed out waiting for $1"; exit 1
}

# The robot is replayed as fast as the link takes it (not at 1x); a deep watcher queue lets the
# evaluating watcher see every step instead of conflated ones.
"$build/bin/rsp-server" --listen 127.0.0.1:0 --port-file "$out/server.port" \
  --watcher-queue 100000 --tls-cert "$tls/server.pem" --tls-key "$tls/server.key" \
  --tls-client-ca "$tls/ca.pem" --principals "$tls/principals.json" \
  --audit-log "$out/audit.log" > "$out/server.log" 2>&1 &
pids+=($!)
# The simulated robot runs at 20x its real time (23 s). Flat out (--speed 0) the bridge's
# real-time overflow policy thins scans once half of --max-unacked waits for acks (2,436 of
# 4,595 seen here), and rsp-eval, which scores every message, then waits for them in vain.
"$build/bin/rsp-player-sim" --listen 127.0.0.1:0 --port-file "$out/player.port" \
  --scenario case-study-one --seed 1 --speed 20 > "$out/player-sim.log" 2>&1 &
pids+=($!)
wait_for_file "$out/server.port"
wait_for_file "$out/player.port"
server=127.0.0.1:$(cat "$out/server.port")
player=127.0.0.1:$(cat "$out/player.port")
"$build/bin/rsp-web" --server "$server" --tls-ca "$tls/ca.pem" \
  --tls-cert "$tls/web.pem" --tls-key "$tls/web.key" --listen 127.0.0.1:0 \
  --port-file "$out/web.port" > "$out/web.log" 2>&1 &
pids+=($!)
wait_for_file "$out/web.port"
viewer=http://127.0.0.1:$(cat "$out/web.port")
echo "rsp-server on $server (TLS, tokens), simulated Player robot on $player"
echo "viewer: $viewer/#session=case-study-one-demo (any session: give the token in $tls/watcher.token)"

session=case-study-one-demo
"$build/bin/rsp-eval" --server "$server" "${as_writer[@]}" --session-id "$session" \
  --external-robot \
  --scenario case-study-one --algorithm ekf --seed 1 \
  --json "$out/case-study-one-ekf.json" --trajectory-csv "$out/case-study-one-ekf.csv" \
  --map-csv "$out/case-study-one-ekf-map.csv" --tum "$out/case-study-one-ekf.tum" \
  $($serve && echo --keep-session) > "$out/eval.txt" 2>&1 &
eval_pid=$!
for _ in $(seq 300); do grep -q "waiting for the robot" "$out/eval.txt" 2>/dev/null && break; sleep 0.1; done
"$build/bin/rsp-watch" --server "$server" --tls-ca "$tls/ca.pem" \
  --token-file "$tls/watcher.token" --session "$session" --every 5000 \
  --record "$out/watch.jsonl" > "$out/watch.log" 2>&1 &
watch_pid=$!

"$build/bin/rsp-player-bridge" --server "$server" "${as_writer[@]}" \
  --session "$session" --attach \
  --player "$player" --mode push --player-timeout-ms 2000 | tee "$out/bridge.log" | tail -n 2

wait "$eval_pid"
wait "$watch_pid" || true
cat "$out/eval.txt"
echo
echo "watcher (rsp-watch, every 5000th update):"
tail -n 3 "$out/watch.log"
# A team of three simulated robots on Case Study One's loop, each seeing the others (rsp-eval
# starts a server of its own): each robot's ATE, then the same robots alone.
echo
echo "a team: three simulated robots in one session (rsp-eval --dataset simulated --robots 3 --team):"
"$build/bin/rsp-eval" --dataset simulated --robots 3 --team --quiet \
  --json "$out/simulated-team.json" > "$out/simulated-team.txt" 2>&1 ||
  { tail -n 5 "$out/simulated-team.txt"; exit 1; }
grep -E "robot[1-3]_ate_rmse_m|team_sightings_applied" "$out/simulated-team.txt"
"$build/bin/rsp-eval" --dataset simulated --robots 3 --quiet > "$out/simulated-alone.txt" 2>&1 ||
  { tail -n 5 "$out/simulated-alone.txt"; exit 1; }
echo "the same robots, each alone in a session of its own:"
grep -E "robot[1-3]_ate_rmse_m" "$out/simulated-alone.txt"
# A team: MRCLAM's five robots in one session, each on a stream of its own, seeing each other
# (real data from ../shared, when it is there; rsp-eval starts a server of its own).
mrclam=$root/../shared/datasets/utias_mrclam/MRCLAM_Dataset1
if [ -d "$mrclam" ]; then
  echo
  echo "a team: MRCLAM Dataset 1's five robots in one session (rsp-eval --robot all --team):"
  "$build/bin/rsp-eval" --dataset mrclam --data "$mrclam" --robot all --team --quiet \
    --json "$out/mrclam-team.json" > "$out/mrclam-team.txt" 2>&1 ||
    { tail -n 5 "$out/mrclam-team.txt"; exit 1; }
  grep -E "robot[1-5]_ate_rmse_m|team_sightings_applied|concurrent_wall" "$out/mrclam-team.txt"
fi
echo
echo "outputs: $out/case-study-one-ekf.json (figures), $out/case-study-one-ekf.csv (trajectories),"
echo "         $out/case-study-one-ekf.tum (the trajectory for evo), $out/case-study-one-ekf-map.csv"
echo "         (map), $out/watch.jsonl (every update the watcher saw),"
echo "         $out/server.log, $out/audit.log, $out/player-sim.log, $out/bridge.log, $out/web.log,"
echo "         $out/simulated-team.txt, $out/mrclam-team.txt (the teams' reports)"
if $serve; then
  echo
  echo "serving: the viewer at $viewer/#session=case-study-one-demo until Ctrl-C"
  wait
fi
