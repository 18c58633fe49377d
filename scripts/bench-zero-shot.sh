#!/usr/bin/env bash
# Zero-shot block counts (docs/agent.md, "Any number of blocks"): on SEEDS (default
# 0,1,2,20,21,22), the default config trained with 3 blocks for STEPS env steps (default 80000),
# then evaluated on EPISODES (default 300) held-out-goal episodes in scenes of 3, 4 and 5 blocks
# (eval --blocks N). Checkpoints and reports already in OUT (default runs/zero-shot) are reused:
# remove RUN/blocks-N to evaluate again with other EPISODES. Prints one JSON object a run, then
# the summary: each count's held-out success over the seeds, and its
# ratio to the 3-block success (mean, 95% Student-t interval, median).
set -euo pipefail
cd "$(dirname "$0")/.."
out=${OUT:-runs/zero-shot}
seeds=${SEEDS:-0,1,2,20,21,22}
steps=${STEPS:-80000}
episodes=${EPISODES:-300}
jobs=${JOBS:-2}
mkdir -p "$out"

source scripts/bench-blocks-runs.sh
train_seeds "$out" "$seeds" "$jobs" --relabel higher --steps "$steps"
eval_counts "$out" "$seeds" 3,4,5 "$episodes" "$jobs"  # 3: the agent's own count

/usr/bin/python3 - "$out" "$seeds" "$episodes" "$steps" <<'PY'
import importlib.util, json, pathlib, sys
spec = importlib.util.spec_from_file_location("summarize_evals", "scripts/summarize-evals.py")
summarize_evals = importlib.util.module_from_spec(spec)
spec.loader.exec_module(summarize_evals)
out, seeds = pathlib.Path(sys.argv[1]), [int(s) for s in sys.argv[2].split(",")]
interval = summarize_evals.summary

per_count = {b: {"success": [], "relation": [], "ratio": [], "relation_ratio": []} for b in (3, 4, 5)}
for seed in seeds:
    run = {"seed": seed}
    for blocks in (3, 4, 5):
        report = json.loads((out / f"seed{seed}" / f"blocks-{blocks}" / "eval.json").read_text())
        assert report["blocks"] == blocks and report["trained_blocks"] == 3
        split = report["splits"]["heldout-goals"]
        run[f"blocks{blocks}"] = {"success": round(split["success"], 3),
                                  "by_kind": {k: round(v, 3) for k, v in split["by_kind"].items()}}
        per_count[blocks]["success"].append(split["success"])
        per_count[blocks]["relation"].append(split["by_kind"].get("relation", 0.0))
    for blocks in (3, 4, 5):
        per_count[blocks]["ratio"].append(per_count[blocks]["success"][-1] / per_count[3]["success"][-1])
        per_count[blocks]["relation_ratio"].append(per_count[blocks]["relation"][-1] / per_count[3]["relation"][-1])
    print(json.dumps(run))
summary = {"trained_blocks": 3, "train_env_steps": int(sys.argv[4]), "episodes_per_count": int(sys.argv[3]),
           "seeds": seeds}
for blocks in (3, 4, 5):
    summary[f"blocks{blocks}"] = {name: interval(values) for name, values in per_count[blocks].items()}
print(json.dumps({"summary": summary}))
PY
