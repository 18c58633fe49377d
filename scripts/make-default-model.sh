#!/usr/bin/env bash
# Rebuilds a shipped model (MODEL, default models/default): trains a HIGhER agent on the default
# config (the demo's command: it starts from models/relation_generator) in a world of BLOCKS
# blocks (default 3; "2-5": each episode draws its count), exports it without its replay buffer,
# and records its evaluation beside it (300 episodes per split; a mixed world's model in scenes of
# its largest count in eval.json and of each other count in blocks-N/) and the commands. STEPS,
# SEED and RUN (the run's directory, default runs/default_model_sSEED) can be set; a RUN that
# already holds a finished run of this command is exported as it is.
# models/blocks_2-5 is: BLOCKS=2-5 STEPS=160000 MODEL=models/blocks_2-5 bash scripts/make-default-model.sh
set -euo pipefail
cd "$(dirname "$0")/.."
steps=${STEPS:-80000}
seed=${SEED:-0}
blocks=${BLOCKS:-3}
model=${MODEL:-models/default}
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
# The counts the model is evaluated on: "3" -> 3, "2-5" -> 2 3 4 5, "2,4" -> 2 4.
counts=$(/usr/bin/python3 -c '
import sys
spec = sys.argv[1]
if "-" in spec:
    low, high = (int(c) for c in spec.split("-"))
    print(*range(low, high + 1))
else:
    print(*spec.split(","))' "$blocks")
largest=${counts##* }
evals=()
for count in $counts; do
  out=$model
  [ "$count" = "$largest" ] || out=$model/blocks-$count
  evals+=("./build/higher eval --run $model --blocks $count --episodes 300 --out $out")
done
./build/higher export --run "$run" --out "$model"
for command in "${evals[@]}"; do $command; done
{
  echo "# $model was made by scripts/make-default-model.sh (STEPS=$steps SEED=$seed BLOCKS=$blocks MODEL=$model):"
  echo "${train[*]}"
  echo "./build/higher export --run $run --out $model"
  printf '%s\n' "${evals[@]}"
} > "$model/COMMAND"
du -sh "$model"
