#!/usr/bin/env bash
# Sets up, builds and runs the main job: Case Study One of the paper, simulated, through EKF SLAM,
# printing the accuracy/timing table and writing JSON to out/.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
"$root/scripts/setup.sh"
"$root/scripts/build.sh"
mkdir -p "$root/out"
"${RSP_BUILD_DIR:-$root/build}/clients/rsp-eval" --scenario case-study-one --algorithm ekf --seed 1 \
  --json "$root/out/case-study-one-ekf.json" --trajectory-csv "$root/out/case-study-one-ekf.csv"
echo "outputs: $root/out/case-study-one-ekf.json $root/out/case-study-one-ekf.csv"
