#!/usr/bin/env bash
# Builds the given targets in one clang tree with ASan + UBSan and libFuzzer's coverage
# instrumentation (build-fuzz/, or RSP_FUZZ_BUILD_DIR): the fuzzers and the sanitizer test stage
# share it, so CI compiles the sanitized libraries once. Clang, not GCC: GCC's UBSan takes ten
# to twenty times as long on the Eigen-heavy filters (ekf_slam.cc: 610 s against clang's 82 s).
# Usage: scripts/build-sanitized.sh TARGET...; prints the build directory last.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${RSP_FUZZ_BUILD_DIR:-$root/build-fuzz}
CC=clang CXX=clang++ cmake -S "$root" -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DRSP_SANITIZE=ON -DRSP_FUZZ=ON -DRSP_WERROR=ON >/dev/null
cmake --build "$build" -j"$(nproc)" --target "$@" >&2
echo "$build"
