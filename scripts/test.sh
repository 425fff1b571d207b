#!/usr/bin/env bash
# Sets up a fresh Debian machine, builds RSP with warnings as errors and runs every test.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
"$root/scripts/setup.sh"
"$root/scripts/build.sh" -DRSP_WERROR=ON
cd "${RSP_BUILD_DIR:-$root/build}"
ctest --output-on-failure -j"$(nproc)" --timeout 600
