#!/usr/bin/env bash
# Runs every libFuzzer target (tests/fuzz) for a bounded time each, under ASan + UBSan, from its
# seed corpus, and prints one line per target: executions, corpus size, crashes. Exit 1 on any
# crash. Usage: scripts/fuzz.sh [SECONDS_PER_TARGET (default 60)]; builds into build-fuzz/
# with Debian's clang (scripts/build-sanitized.sh). A crash leaves its input in
# build-fuzz/crashes/<target>/.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
seconds=${1:-60}
targets=(fuzz_sensor_messages fuzz_config fuzz_player_frames fuzz_writelog fuzz_dataset_tables
  fuzz_extractors fuzz_snapshots fuzz_map_files fuzz_journal)
build=$("$root/scripts/build-sanitized.sh" "${targets[@]}")
export ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1
failed=0
for target in "${targets[@]}"; do
  work="$build/fuzz-work/$target"  # The growing corpus: the seeds are never written to.
  crashes="$build/crashes/$target"
  mkdir -p "$work" "$crashes"
  log="$build/fuzz-work/$target.log"
  if "$build/tests/fuzz/$target" -max_total_time="$seconds" -rss_limit_mb=4096 -timeout=25 \
      -print_final_stats=1 -artifact_prefix="$crashes/" "$work" "$root/tests/fuzz/corpus/$target" \
      >"$log" 2>&1; then
    result="0 crashes"
  else
    result="CRASHED (see $log and $crashes)"
    failed=1
  fi
  runs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo '?')
  corpus=$(ls "$work" | wc -l)
  printf '%-22s %10s executions in %ss, corpus %5s, %s\n' "$target" "$runs" "$seconds" "$corpus" \
    "$result"
done
exit $failed
