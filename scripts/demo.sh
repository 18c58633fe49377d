#!/usr/bin/env bash
# The main job: installs what is missing, builds, trains a HIGhER agent on the default task
# (progress on stderr), evaluates it, gives it a text command filmed as a GIF, and says where
# everything went. STEPS (env steps of training) and RUN (the run directory) can be set.
set -euo pipefail
cd "$(dirname "$0")/.."
steps=${STEPS:-80000}
run=${RUN:-runs/quickstart}
instruction=${INSTRUCTION:-"move the red block into the centre"}

bash scripts/install-deps.sh
# Only the executable: the tests and benchmarks are scripts/test.sh's.
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build -j 2 --target higher
if [ -f "$run/checkpoint.bin" ]; then
  # The env steps of its last evaluation (0 when it has none yet).
  trained=$(grep -o '"env_steps":[0-9]*' "$run/metrics.jsonl" 2>/dev/null | tail -1 | cut -d: -f2)
  if [ "${trained:-0}" -ge "$steps" ]; then
    echo "demo: $run is already trained to $trained env steps"
  else
    echo "demo: $run already holds a run; continuing it to $steps steps"
    ./build/higher train --relabel higher --steps "$steps" --out "$run" --resume
  fi
else
  ./build/higher train --relabel higher --steps "$steps" --out "$run"
fi
./build/higher eval --run "$run" --episodes 200
./build/higher render --seed 1 --out "$run/scene.png" --instruction "$instruction"
# `run` exits 1 when the agent does not achieve the instruction: a verdict, not an error.
./build/higher run --run "$run" "$instruction" --seed 1 --render "$run/command.gif" || true
./build/higher plot "$run" --out "$run/curves.png" --metric success_heldout
./build/higher report "$run" --out "$run/report"
cat <<DONE

Everything is in $run/:
  metrics.jsonl          one line per evaluation during training
  checkpoint.bin         the agent (higher run / shell / eval --run $run)
  generator/             the learned instruction generator (higher describe --run $run)
  eval.json, eval.md     success per split, goal kind and relation, with 95% intervals
  command.gif            the agent acting on "$instruction"
  curves.png             held-out success against env steps
  report/index.html      the run's page: curves per split and goal kind, the generator's
                         precision per kind, loss, Q, time per part, the last evaluation
Open $run/report/index.html in a browser. Try: ./build/higher shell --run $run
DONE
