#!/usr/bin/env bash
# AddressSanitizer + UndefinedBehaviorSanitizer: builds the modules without torch (envs,
# tokenizer, data) and their tests into build-sanitize/ and runs them. Any report fails the run.
set -euo pipefail
cd "$(dirname "$0")/.."
cmake -S . -B build-sanitize -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DHIGHER_SANITIZE=ON >/dev/null
cmake --build build-sanitize -j 2
export ASAN_OPTIONS=detect_leaks=1:abort_on_error=1
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
export LSAN_OPTIONS=suppressions=$PWD/tests/sanitize/lsan.supp
cd build-sanitize && ctest --output-on-failure -j 2
