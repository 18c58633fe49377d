#!/usr/bin/env bash
# Rebuilds models/default: trains a HIGhER agent on the default config (the demo's command: it
# starts from models/relation_generator), exports it without its replay buffer, and records its
# evaluation (300 episodes per split) and the commands beside it. STEPS and SEED can be set; the
# run itself stays in runs/.
set -euo pipefail
cd "$(dirname "$0")/.."
steps=${STEPS:-80000}
seed=${SEED:-0}
run=runs/default_model_s${seed}
train=(./build/higher train --relabel higher --steps "$steps" --seed "$seed" --out "$run")
"${train[@]}"
./build/higher export --run "$run" --out models/default
./build/higher eval --run models/default --episodes 300 --out models/default
cat > models/default/COMMAND <<DONE
# models/default was made by scripts/make-default-model.sh (STEPS=$steps SEED=$seed):
${train[*]}
./build/higher export --run $run --out models/default
./build/higher eval --run models/default --episodes 300 --out models/default
DONE
du -sh models/default
