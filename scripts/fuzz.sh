#!/usr/bin/env bash
# Builds the libFuzzer targets (fuzz/) with clang, AddressSanitizer and
# UndefinedBehaviorSanitizer in build-fuzz/ and runs each for SECONDS (default
# 60) from the repository's corpus. New inputs and any crashing input go to a
# temporary directory, never into the repository. Fails on any crash, leak,
# timeout, out-of-memory or sanitizer report.
# Usage: scripts/fuzz.sh [SECONDS]
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-60}
scripts/install-deps.sh
CC=clang CXX=clang++ cmake -S . -B build-fuzz -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1 -DNDEBUG" -DIMBUE_FUZZ=ON \
  -DIMBUE_OPENMP=OFF -DIMBUE_BUILD_TESTS=OFF > /dev/null
cmake --build build-fuzz -j "$(nproc)" --target config_fuzzer checkpoint_fuzzer returns_csv_fuzzer \
  sweep_file_fuzzer report_inputs_fuzzer

work=$(mktemp -d)
export UBSAN_OPTIONS=print_stacktrace=1
failed=0
# run NAME SECONDS FLAGS...: fuzzes build-fuzz/fuzz/NAME for SECONDS from fuzz/corpus/<NAME less _fuzzer>.
run() {
  local name=$1 corpus=fuzz/corpus/${1%_fuzzer} seconds=$2
  shift 2
  mkdir -p "$work/$name/corpus" "$work/$name/artifacts"
  local log="$work/$name/log" rc=0
  # -timeout: an input that takes seconds is a hang here (an iteration takes well under one).
  "build-fuzz/fuzz/$name" -max_total_time="$seconds" -print_final_stats=1 -timeout=10 \
    -artifact_prefix="$work/$name/artifacts/" "$@" "$work/$name/corpus" "$corpus" > "$log" 2>&1 || rc=$?
  local executions done_line artifacts
  # A fuzzer that dies on its seed corpus prints no stats: `|| true` keeps set -e from ending the script
  # here in silence, so that its log is shown below.
  executions=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" || true)
  done_line=$(grep -o 'cov: [0-9]* ft: [0-9]* corp: [^ ]*' "$log" | tail -n 1 || true)
  artifacts=$(ls "$work/$name/artifacts")
  if [ "$rc" -ne 0 ] || [ -n "$artifacts" ] || grep -q 'runtime error:' "$log"; then
    tail -n 60 "$log"
    echo "$name: ${executions:-?} executions, CRASH FOUND (exit $rc; input: $work/$name/artifacts/${artifacts:-none})"
    failed=1
  else
    echo "$name: $executions executions in ${seconds}s ($done_line), no crash"
  fi
}
run config_fuzzer "$seconds" -dict=fuzz/config.dict
run checkpoint_fuzzer "$seconds"
run returns_csv_fuzzer "$seconds"
# The sweep's inputs, twice as long (a minute in CI): issue 33 asked that each find nothing in a minute.
run sweep_file_fuzzer $((2 * seconds)) -dict=fuzz/config.dict
run report_inputs_fuzzer $((2 * seconds))
if [ "$failed" -ne 0 ]; then
  echo "fuzz: failed; logs and inputs kept in $work"
  exit 1
fi
rm -rf "$work"
