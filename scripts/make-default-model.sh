#!/usr/bin/env bash
# Rebuilds models/default: trains a HIGhER agent on the default config (the demo's command: it
# starts from models/relation_generator) in a world of BLOCKS blocks (default 3; "2-5": each
# episode draws its count), exports it without its replay buffer, and records its evaluation (300
# episodes per split, in scenes of its largest count) and the commands beside it. STEPS, SEED
# and RUN (the run's directory, default runs/default_model_sSEED) can be set; a RUN that already
# holds a finished run of this command is exported as it is.
set -euo pipefail
cd "$(dirname "$0")/.."
steps=${STEPS:-80000}
seed=${SEED:-0}
blocks=${BLOCKS:-3}
run=${RUN:-runs/default_model_s${seed}}
train=(./build/higher train --relabel higher --steps "$steps" --seed "$seed" --out "$run")
[ "$blocks" = 3 ] || train+=(--set env.num_blocks="$blocks")
finished=$(/usr/bin/python3 -c '
import json, sys
try:
    lines = [json.loads(l) for l in open(sys.argv[1] + "/metrics.jsonl") if l.strip()]
    print(int(lines[-1]["env_steps"] >= int(sys.argv[2])))
except (OSError, ValueError, KeyError, IndexError):
    print(0)' "$run" "$steps")
[ "$finished" = 1 ] || "${train[@]}"
./build/higher export --run "$run" --out models/default
./build/higher eval --run models/default --episodes 300 --out models/default
cat > models/default/COMMAND <<DONE
# models/default was made by scripts/make-default-model.sh (STEPS=$steps SEED=$seed BLOCKS=$blocks):
${train[*]}
./build/higher export --run $run --out models/default
./build/higher eval --run models/default --episodes 300 --out models/default
DONE
du -sh models/default
