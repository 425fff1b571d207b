#!/usr/bin/env bash
# Sets up a fresh Debian machine, builds RSP with warnings as errors and runs every test, then
# the sanitizer stages: the server end-to-end and session tests under AddressSanitizer + UBSan,
# every libFuzzer target for a bounded time (RSP_FUZZ_SECONDS, default 15), and the gRPC-free
# session machinery under ThreadSanitizer (Debian's gRPC is not TSan-built).
# --quick skips the sanitizer stages.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
build=${RSP_BUILD_DIR:-$root/build}
"$root/scripts/setup.sh"

echo "== clang-format: every C++ file as .clang-format says ($(date +%T))"
(cd "$root" && git ls-files '*.cc' '*.h' | xargs clang-format --dry-run --Werror)

echo "== build and test (warnings as errors) ($(date +%T))"
RSP_BUILD_DIR=$build "$root/scripts/build.sh" -DRSP_WERROR=ON
(cd "$build" && ctest --output-on-failure -j"$(nproc)" --timeout 600)
[ "${1:-}" = "--quick" ] && exit 0

echo "== AddressSanitizer + UBSan (clang): server, bridge and web viewer (security_test) end to end, sessions, storage, core ($(date +%T))"
sanitized=$("$root/scripts/build-sanitized.sh" rsp_server_e2e_tests rsp_bridge_e2e_tests \
  rsp_session_tests rsp_core_tests rsp_compressed_ekf_tests rsp_storage_tests rsp_security_tests \
  rsp_http_tests)
export ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1
"$sanitized/server/rsp_session_tests"
"$sanitized/server/rsp_storage_tests"
# The simulated worlds that localization tests drive cost minutes under the sanitizers; the
# relocalizer's code runs here through the Case Study One map tests and under fuzz_map_files.
# The remote experiment runs here with the EKF only: the particle filters' runs are filter work
# (86 s of the stage), and their service path is the EKF's; likewise the particle filters'
# calibration drive (the EKF's runs here). The smoother's three-robot world (4.5 min here) too:
# the team smoother's code runs here through SmootherTeamTest and the shorter team worlds. And the
# team EKF's three longest worlds (2 min 5 s here): their code runs here through the shorter team
# tests (a robot's own map joining, merges where a map fits, saves and joins).
"$sanitized/core/rsp_core_tests" \
  --gtest_filter='-RelocalizationTest.*:SavedMapTest.Continuing*:CalibratingPipelineTest.ParticleFilters*:TeamPipelineTest.ThreeSmootherRobots*:TeamPipelineTest.ThreeRobotsShareOneMap*:TeamPipelineTest.ABlindRobotWithAnUnknownStart*:TeamPipelineTest.EachRobotMayHaveItsOwnLaserMount'
"$sanitized/core/rsp_compressed_ekf_tests"
"$sanitized/tests/rsp_server_e2e_tests" \
  --gtest_filter='-MapE2eTest.ARelocalizing*:Algorithms/RemoteExperimentTest.*/mpf:Algorithms/RemoteExperimentTest.*/fastslam2'
"$sanitized/tests/rsp_bridge_e2e_tests"
"$sanitized/tests/rsp_security_tests"
"$sanitized/common/rsp_http_tests"

echo "== libFuzzer (clang, ASan + UBSan): each target ${RSP_FUZZ_SECONDS:-15} s from its seeds ($(date +%T))"
"$root/scripts/fuzz.sh" "${RSP_FUZZ_SECONDS:-15}"

echo "== ThreadSanitizer: session registry, input queues, workers, watcher fan-out, the compressed EKF's background pass ($(date +%T))"
cmake -S "$root" -B "$root/build-tsan" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DRSP_TSAN=ON -DRSP_SESSION_ONLY=ON -DRSP_WERROR=ON >/dev/null
cmake --build "$root/build-tsan" -j"$(nproc)" --target rsp_session_tests rsp_compressed_ekf_tests
export TSAN_OPTIONS=halt_on_error=1:second_deadlock_stack=1
"$root/build-tsan/server/rsp_session_tests"
# The equality drive (a minute here) reads as the others do; these three cover the pass beside
# reads of the rest, corrections that wait for it, and a snapshot taken while it runs.
"$root/build-tsan/core/rsp_compressed_ekf_tests" --gtest_filter='CompressedEkfTest.Corrections*:CompressedEkfTest.ASaved*:CompressedEkfTest.CaseStudyOne*'
echo "== all stages passed ($(date +%T))"
