#!/usr/bin/env bash
# Configures and builds higher into build/ (Release). Safe to re-run: only what changed rebuilds.
set -euo pipefail
cd "$(dirname "$0")/.."
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build -j 2
