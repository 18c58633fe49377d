#!/bin/bash
# The 80k-step runs' wall time, an earlier binary against this one, alternated back to back so
# that the machine's drift falls on both alike (docs/performance.md, "A whole run").
#   OLD=/tmp/higher-old bash scripts/bench-pace.sh
# Env: OLD (required: the binary to compare against), NEW (default build/higher), MODES
# ("higher oracle"), ROUNDS (3), STEPS (80000), SEED (0), OUT (runs/pace). Run it alone on the
# machine. Prints one JSON line per run, then the medians per binary and mode; the lines are
# also in OUT/runs.jsonl.
set -euo pipefail
cd "$(dirname "$0")/.."
OLD=${OLD:?set OLD to the binary to compare against}
NEW=${NEW:-build/higher}
MODES=${MODES:-higher oracle}
ROUNDS=${ROUNDS:-3}
STEPS=${STEPS:-80000}
SEED=${SEED:-0}
OUT=${OUT:-runs/pace}
for bin in "$OLD" "$NEW"; do [ -x "$bin" ] || { echo "bench-pace: $bin is not an executable" >&2; exit 2; }; done
if [ -e "$OUT" ]; then echo "bench-pace: $OUT exists; give another OUT" >&2; exit 2; fi
mkdir -p "$OUT"

for round in $(seq "$ROUNDS"); do
  for mode in $MODES; do
    for which in old new; do
      bin=$OLD; [ "$which" = new ] && bin=$NEW
      run="$OUT/$mode-$which-$round"
      "$bin" train --relabel "$mode" --steps "$STEPS" --seed "$SEED" --out "$run" >/dev/null 2>&1
      /usr/bin/python3 - "$run" "$mode" "$which" "$round" >>"$OUT/runs.jsonl" <<'EOF'
import json, sys
run, mode, which, round_ = sys.argv[1:]
last = json.loads(open(run + "/metrics.jsonl").read().splitlines()[-1])
print(json.dumps({"mode": mode, "binary": which, "round": int(round_), "wall_s": round(last["wall_s"], 1),
                  "success_heldout_relation": last["success_heldout_by_kind"]["relation"], "time_s": last["time_s"]}))
EOF
      tail -1 "$OUT/runs.jsonl"
    done
  done
done

/usr/bin/python3 - "$OUT/runs.jsonl" <<'EOF'
import json, statistics, sys
runs = [json.loads(line) for line in open(sys.argv[1])]
summary = {}
for mode in sorted({r["mode"] for r in runs}):
    walls = {w: [r["wall_s"] for r in runs if r["mode"] == mode and r["binary"] == w] for w in ("old", "new")}
    medians = {w: statistics.median(v) for w, v in walls.items()}
    summary[mode] = {"old_wall_s": walls["old"], "new_wall_s": walls["new"], "old_median_s": medians["old"],
                     "new_median_s": medians["new"], "speedup": round(medians["old"] / medians["new"], 3)}
print(json.dumps(summary))
EOF
