#!/usr/bin/env bash
# One process against `train --workers 2` at the same env-step budget, back to back and one run
# at a time (docs/distributed.md): each run's wall time and held-out success, then a summary with
# means, 95% t-intervals over seeds and the ratio of median wall times. One JSON line per run.
#   STEPS (80000)  SEEDS ("0 1 2")  RELABEL (oracle)  OUT (runs/workers)  HIGHER (./build/higher)
set -euo pipefail
cd "$(dirname "$0")/.."
steps=${STEPS:-80000}
seeds=${SEEDS:-0 1 2}
relabel=${RELABEL:-oracle}
out=${OUT:-runs/workers}
higher=${HIGHER:-./build/higher}
mkdir -p "$out"
results="$out/$relabel-runs.jsonl"
: >"$results"

for seed in $seeds; do
  for mode in single workers2; do
    dir="$out/$relabel-$mode/seed$seed"
    rm -rf "$dir"
    mkdir -p "$(dirname "$dir")"
    extra=()
    [ "$mode" = workers2 ] && extra=(--workers 2)
    start=$(date +%s.%N)
    "$higher" train --relabel "$relabel" --steps "$steps" --seed "$seed" --out "$dir" "${extra[@]}" >/dev/null 2>"$dir.log"
    end=$(date +%s.%N)
    python3 - "$dir" "$mode" "$seed" "$start" "$end" >>"$results" <<'EOF'
import json, sys
run, mode, seed, start, end = sys.argv[1:]
last = [json.loads(l) for l in open(run + "/metrics.jsonl") if l.strip()][-1]
print(json.dumps({"mode": mode, "seed": int(seed), "wall_s": round(float(end) - float(start), 1),
                  "env_steps": last["env_steps"], "updates": last["updates"],
                  "success_heldout": last["success_heldout"],
                  "success_heldout_relation": last["success_heldout_by_kind"].get("relation", 0.0),
                  "success_heldout_phrasings": last["success_heldout_phrasings"],
                  "generator_precision": last.get("generator_precision")}))
EOF
    tail -1 "$results"
  done
done

python3 - "$results" "$relabel" "$steps" <<'EOF'
import json, statistics, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
T = {2: 12.706, 3: 4.303, 4: 3.182, 5: 2.776}  # t(0.975, n-1)
def summary(values):
    mean = statistics.mean(values)
    half = T.get(len(values), 2.0) * statistics.stdev(values) / len(values) ** 0.5 if len(values) > 1 else 0.0
    return {"mean": round(mean, 3), "ci95": [round(mean - half, 3), round(mean + half, 3)]}
out = {"relabel": sys.argv[2], "env_steps": int(sys.argv[3])}
for mode in ("single", "workers2"):
    mine = [r for r in rows if r["mode"] == mode]
    out[mode] = {"seeds": [r["seed"] for r in mine],
                 "wall_s_median": statistics.median(r["wall_s"] for r in mine),
                 "success_heldout": summary([r["success_heldout"] for r in mine]),
                 "success_heldout_relation": summary([r["success_heldout_relation"] for r in mine])}
out["wall_ratio_workers2_to_single"] = round(out["workers2"]["wall_s_median"] / out["single"]["wall_s_median"], 3)
print(json.dumps(out))
EOF
