#!/usr/bin/env bash
# Builds the libFuzzer harnesses with clang (ASan + UBSan) into build-fuzz/ and runs each for
# RUNS executions (default 1,000,000) from its seed corpus in tests/fuzz/corpus/. New corpus
# entries go to build-fuzz/corpus/, crashes to build-fuzz/crashes/ (then: add them to the corpus
# as regression inputs). Prints one JSON line per harness.
set -euo pipefail
cd "$(dirname "$0")/.."
runs=${RUNS:-1000000}
CC=clang CXX=clang++ cmake -S . -B build-fuzz -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DHIGHER_FUZZ=ON >/dev/null
cmake --build build-fuzz -j 2
export ASAN_OPTIONS=detect_leaks=1
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
for harness in parse_instruction record_line config set_override; do
  mkdir -p "build-fuzz/corpus/$harness" build-fuzz/crashes
  start=$(date +%s)
  log="build-fuzz/$harness.log"
  if ./build-fuzz/${harness}_fuzz -runs="$runs" -max_len=512 -timeout=10 \
      -artifact_prefix=build-fuzz/crashes/${harness}- \
      "build-fuzz/corpus/$harness" "tests/fuzz/corpus/$harness" >"$log" 2>&1; then
    status=ok
  else
    status=failed
  fi
  executions=$(grep -o 'Done [0-9]* runs' "$log" | grep -o '[0-9]*' || echo 0)
  echo "{\"harness\": \"$harness\", \"status\": \"$status\", \"executions\": ${executions:-0}, \"seconds\": $(( $(date +%s) - start ))}"
  [ "$status" = ok ] || { tail -30 "$log" >&2; exit 1; }
done
