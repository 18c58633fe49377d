#!/usr/bin/env bash
# Installs the Debian packages higher builds and runs with. Idempotent: packages already
# present are left alone, and apt-get update runs only when something is missing.
set -euo pipefail

packages=(
  build-essential cmake ninja-build pkg-config
  libtorch-dev          # agent and instruction generator
  libopenblas0-pthread  # without it libtorch falls back to the reference BLAS (3x slower)
  libblas-dev           # cblas.h: agent/blocks_kernel.cc calls the same OpenBLAS directly
  libmujoco-dev         # the block world's physics and renderer
  libqhull-dev          # MuJoCo's CMake target names libqhull_r's include folder
  libeigen3-dev         # geometry
  libsentencepiece-dev  # tokenizer
  nlohmann-json3-dev    # configs and datasets
  libcli11-dev          # command line
  libgtest-dev          # tests
  libbenchmark-dev      # benchmarks
  libosmesa6-dev        # headless OpenGL context for rendering
  libpng-dev            # PNG output
  libgif-dev            # episode GIFs
  gnuplot-nox           # higher plot draws its curves with gnuplot
  libedit-dev           # line editing and history in higher shell
  libgloo-dev           # the headers libtorch's c10d ProcessGroupGloo needs (train --workers)
  libhdf5-dev           # data export --minari / data import: Minari's HDF5 layout
  chromium              # the test that opens higher report's page in a headless browser
  pybind11-dev          # the Python module (python/)
  python3-dev           # its headers and libpython
  python3-numpy         # its arrays
  python3-pytest        # its tests, run by ctest
  python3-torch         # examples/python: a DQN written in PyTorch over the module
  iproute2              # ip netns and tc: the multi-host tests, scripts/bench-allreduce-link.sh
)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done

if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#packages[@]} packages present"
  exit 0
fi

echo "install-deps: installing ${missing[*]}"
SUDO=""
[ "$(id -u)" -eq 0 ] || SUDO="sudo"
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update
$SUDO apt-get install -y --no-install-recommends "${missing[@]}"
