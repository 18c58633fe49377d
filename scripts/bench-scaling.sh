#!/bin/bash
# How a run's cost grows with the work (docs/performance.md, "Scaling with the work"):
# one update against the batch size and against the state layers' width, then a run's wall
# time against its env steps, read from the metrics lines of one long run (each evaluation
# writes the wall time so far).
#   bash scripts/bench-scaling.sh                 # trains the long run into runs/scaling
#   RUN=runs/some-run bash scripts/bench-scaling.sh  # reads an existing run instead
# Env: STEPS (300000), RELABEL (higher), SEED (0), RUN. Run it alone on the machine. Prints one
# JSON object.
set -euo pipefail
cd "$(dirname "$0")/.."
STEPS=${STEPS:-300000}
RELABEL=${RELABEL:-higher}
SEED=${SEED:-0}
BENCH=build/bench_learner_update
HIGHER=build/higher
[ -x "$BENCH" ] && [ -x "$HIGHER" ] || { echo "bench-scaling: build first (bash scripts/build.sh)" >&2; exit 2; }

update_ms() {  # median ms of one update for: --batch B --hidden H
  "$BENCH" --updates 200 --rounds 5 "$@" | /usr/bin/python3 -c 'import json,sys; print(json.loads(sys.stdin.read())["update_ms_median"])'
}
by_batch="{"
for b in 64 128 256 512; do by_batch+="\"$b\": $(update_ms --batch "$b"), "; done
by_batch="${by_batch%, }}"
by_hidden="{"
for h in 64 128 256; do by_hidden+="\"$h\": $(update_ms --hidden "$h"), "; done
by_hidden="${by_hidden%, }}"

if [ -z "${RUN:-}" ]; then
  RUN=runs/scaling
  [ -e "$RUN" ] && { echo "bench-scaling: $RUN exists; give RUN=$RUN to read it, or remove it" >&2; exit 2; }
  "$HIGHER" train --relabel "$RELABEL" --steps "$STEPS" --seed "$SEED" --out "$RUN" >/dev/null 2>&1
fi

/usr/bin/python3 - "$RUN/metrics.jsonl" "$by_batch" "$by_hidden" <<'EOF'
import json, sys
lines = [json.loads(l) for l in open(sys.argv[1])]
wall = {str(l["env_steps"]): round(l["wall_s"], 1) for l in lines}
print(json.dumps({"update_ms_by_batch (hidden 64)": json.loads(sys.argv[2]),
                  "update_ms_by_hidden (batch 128)": json.loads(sys.argv[3]),
                  "run": sys.argv[1], "wall_s_by_env_steps": wall,
                  "updating_s_at_end": round(lines[-1]["time_s"]["learn_parts"]["updating"], 1)}))
EOF
