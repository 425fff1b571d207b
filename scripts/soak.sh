#!/usr/bin/env bash
# The soak (bench/soak.cc), not in CI: builds, then runs N real-time sessions against a separate
# rsp-server for a bounded time (default 10 minutes) with cut links and watchers coming and
# going, and passes on stable memory and descriptors and nothing acknowledged lost.
# Usage: scripts/soak.sh [--minutes 10] [--sessions 100] [--cut-every-s 30]
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${RSP_BUILD_DIR:-$root/build}
"$root/scripts/build.sh" >/dev/null
cmake --build "$build" --target soak >/dev/null
exec "$build/bench/soak" "$@"
