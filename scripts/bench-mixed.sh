#!/usr/bin/env bash
# Mixed block counts (docs/agent.md, "Any number of blocks"): on SEEDS (default 0,1,2), the
# default config trained in a world of COUNTS blocks (default 2-5: each episode draws its count)
# with --relabel RELABEL (default oracle) for STEPS env steps (default 160000), then evaluated on
# EPISODES (default 300) held-out-goal episodes in scenes of each count from 2 to 5 (eval
# --blocks N). Checkpoints and reports already in OUT (default runs/mixed-RELABEL) are reused.
# Prints one JSON object a run, then the summary: each count's held-out success and relation
# success over the seeds (mean, 95% Student-t interval, median) and the runs' wall time.
set -euo pipefail
cd "$(dirname "$0")/.."
relabel=${RELABEL:-oracle}
counts=${COUNTS:-2-5}
out=${OUT:-runs/mixed-$relabel}
seeds=${SEEDS:-0,1,2}
steps=${STEPS:-160000}
episodes=${EPISODES:-300}
jobs=${JOBS:-2}
mkdir -p "$out"

source scripts/bench-blocks-runs.sh
train_seeds "$out" "$seeds" "$jobs" --relabel "$relabel" --steps "$steps" --set env.num_blocks="$counts"
eval_counts "$out" "$seeds" 2,3,4,5 "$episodes" "$jobs"

/usr/bin/python3 - "$out" "$seeds" "$episodes" "$steps" "$counts" "$relabel" <<'PY'
import importlib.util, json, pathlib, sys
spec = importlib.util.spec_from_file_location("summarize_evals", "scripts/summarize-evals.py")
summarize_evals = importlib.util.module_from_spec(spec)
spec.loader.exec_module(summarize_evals)
out, seeds = pathlib.Path(sys.argv[1]), [int(s) for s in sys.argv[2].split(",")]
interval = summarize_evals.summary

per_count = {b: {"success": [], "relation": []} for b in (2, 3, 4, 5)}
wall = []
for seed in seeds:
    lines = [json.loads(l) for l in (out / f"seed{seed}" / "metrics.jsonl").read_text().splitlines() if l.strip()]
    wall.append(lines[-1]["wall_s"])
    run = {"seed": seed, "wall_s": round(lines[-1]["wall_s"], 1)}
    for blocks in (2, 3, 4, 5):
        report = json.loads((out / f"seed{seed}" / f"blocks-{blocks}" / "eval.json").read_text())
        assert report["blocks"] == blocks
        split = report["splits"]["heldout-goals"]
        run[f"blocks{blocks}"] = {"success": round(split["success"], 3),
                                  "by_kind": {k: round(v, 3) for k, v in split["by_kind"].items()}}
        per_count[blocks]["success"].append(split["success"])
        per_count[blocks]["relation"].append(split["by_kind"].get("relation", 0.0))
    print(json.dumps(run))
summary = {"relabel": sys.argv[6], "trained_blocks": sys.argv[5], "train_env_steps": int(sys.argv[4]),
           "episodes_per_count": int(sys.argv[3]), "seeds": seeds, "wall_s": interval(wall)}
for blocks in (2, 3, 4, 5):
    summary[f"blocks{blocks}"] = {name: interval(values) for name, values in per_count[blocks].items()}
print(json.dumps({"summary": summary}))
PY
