#!/usr/bin/env bash
# The test suite on a loaded machine: CPU-bound burners (RSP_LOAD_BURNERS, default two per core)
# run beside ctest -j(nproc) for as long as it runs, and every test deadline scales by
# RSP_TEST_TIME_SCALE (default 4; tests/support/test_deadlines.h). Servers are ready when their
# health says SERVING, never after a sleep, so only the deadlines need the scale. Needs a build
# (scripts/build.sh); `docs/operations.md` (Reliability) says what it checks.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${RSP_BUILD_DIR:-$root/build}
burners=${RSP_LOAD_BURNERS:-$((2 * $(nproc)))}
export RSP_TEST_TIME_SCALE=${RSP_TEST_TIME_SCALE:-4}
pids=()
trap 'kill "${pids[@]}" 2>/dev/null || true' EXIT
for ((k = 0; k < burners; ++k)); do
  (while :; do :; done) &
  pids+=($!)
done
echo "== ctest beside $burners CPU burners, RSP_TEST_TIME_SCALE=$RSP_TEST_TIME_SCALE ($(date +%T))"
start=$(date +%s)
(cd "$build" && ctest --output-on-failure -j"$(nproc)" --timeout $((600 * RSP_TEST_TIME_SCALE)) "$@")
echo "== passed under load in $(($(date +%s) - start)) s, load average $(cut -d' ' -f1-3 /proc/loadavg)"
