#!/usr/bin/env bash
# The main job: installs what is missing, builds, renders a scene and asks the oracle about it.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
bash scripts/build.sh
seed=${SEED:-1}
mkdir -p runs
./build/higher render --seed "$seed" --out runs/scene.png
./build/higher oracle describe --seed "$seed"
echo "The picture is in runs/scene.png"
