#!/usr/bin/env bash
# The ladder from the HIGhER paper's recipe to the default, and the default's ablations
# (docs/higher.md, "The ladder"): each `bench compare` variant of VARIANTS (default: the ladder's
# rungs, with `higher` for ladder-8-paraphrase, which has the same config; the grammar-free
# variant; and oracle HER) trained on SEEDS (default 0,1,2) for STEPS env steps (default 80000),
# JOBS runs at once (default 2); a finished run in OUT (default runs/ladder) is reused. Each run
# is then evaluated greedily on the parse-only forms (EPISODES, default 300). Prints one JSON
# summary, a row per variant in VARIANTS' order: held-out relation success, held-out success,
# held-out phrasings and parse-only success over the seeds (mean, 95% Student-t interval,
# median), the ratio of its relation mean to oracle's, the relabels' precision per kind and the
# wall time. HIGHER (default ./build/higher) trains.
set -euo pipefail
cd "$(dirname "$0")/.."
variants=${VARIANTS:-higher-paper,ladder-1-all-states,ladder-2-colour-augment,ladder-3-parse,ladder-4-consistent-reward,ladder-5-pretrained,ladder-6-goal-decoder,ladder-7-transition-start,higher,higher-no-grammar,oracle}
seeds=${SEEDS:-0,1,2}
steps=${STEPS:-80000}
jobs=${JOBS:-2}
episodes=${EPISODES:-300}
out=${OUT:-runs/ladder}
higher=${HIGHER:-./build/higher}
mkdir -p "$out"

# One task per (variant, seed): bench compare trains what is missing and reuses what is finished,
# so each run is trained once; then its parse-only evaluation, unless it is there already.
tasks=()
for variant in ${variants//,/ }; do
  for seed in ${seeds//,/ }; do tasks+=("$variant $seed"); done
done
printf '%s\n' "${tasks[@]}" | xargs -P "$jobs" -I{} bash -c '
  set -- {}
  variant=$1 seed=$2 run='"$out"'/$1/seed$2
  log=$run.log
  mkdir -p "$(dirname "$run")"
  '"$higher"' bench compare --variants "$variant" --seeds "$seed" --steps '"$steps"' \
    --out '"$out"' --report "$run.compare.json" --json > /dev/null 2> "$log" \
    || { echo "bench-ladder: $variant seed $seed failed (see $log)" >&2; exit 255; }
  if [ ! -f "$run/eval-parse-only/eval.json" ] || [ "$run/checkpoint.bin" -nt "$run/eval-parse-only/eval.json" ]; then
    '"$higher"' eval --run "$run" --split parse-only --episodes '"$episodes"' --out "$run/eval-parse-only" --json > /dev/null 2>> "$log" \
      || { echo "bench-ladder: eval of $run failed (see $log)" >&2; exit 255; }
  fi'

/usr/bin/python3 - "$out" "$variants" "$seeds" "$steps" <<'PY'
import importlib.util, json, pathlib, sys
spec = importlib.util.spec_from_file_location("summarize_evals", "scripts/summarize-evals.py")
summarize_evals = importlib.util.module_from_spec(spec)
spec.loader.exec_module(summarize_evals)
out, variants = pathlib.Path(sys.argv[1]), sys.argv[2].split(",")
seeds, steps = [int(s) for s in sys.argv[3].split(",")], int(sys.argv[4])

def run_figures(variant, seed):
    run = out / variant / f"seed{seed}"
    lines = [json.loads(l) for l in (run / "metrics.jsonl").read_text().splitlines() if l.strip()]
    parse_only = json.loads((run / "eval-parse-only" / "eval.json").read_text())["splits"]["parse-only"]
    compare = json.loads((out / variant / f"seed{seed}.compare.json").read_text())["variants"][variant]
    return lines[-1], parse_only, compare

rows = {}
for variant in variants:
    runs = [run_figures(variant, seed) for seed in seeds]
    row = {
        "heldout_relation": summarize_evals.summary([last["success_heldout_by_kind"]["relation"] for last, _, _ in runs]),
        "relation_by_seed": {str(s): round(last["success_heldout_by_kind"]["relation"], 3) for s, (last, _, _) in zip(seeds, runs)},
        "heldout": summarize_evals.summary([last["success_heldout"] for last, _, _ in runs]),
        "heldout_phrasings": summarize_evals.summary([last["success_heldout_phrasings"] for last, _, _ in runs]),
        "parse_only": summarize_evals.summary([parse_only["success"] for _, parse_only, _ in runs]),
        "parse_only_relation": summarize_evals.summary([parse_only["by_kind"]["relation"] for _, parse_only, _ in runs]),
        "wall_s": summarize_evals.summary([last["wall_s"] for last, _, _ in runs]),
    }
    # The relabels' precision per kind, pooled over the seeds' labels (the oracle's are exact).
    pooled = {}
    for _, _, compare in runs:
        for kind, figures in compare.get("relabel_precision_by_kind", {}).items():
            correct, labels = pooled.get(kind, (0.0, 0.0))
            pooled[kind] = (correct + figures["precision"] * figures["labels"], labels + figures["labels"])
    if pooled:
        correct = sum(c for c, _ in pooled.values())
        labels = sum(l for _, l in pooled.values())
        row["relabel_precision"] = round(correct / labels, 3)
        row["relabel_precision_by_kind"] = {k: {"precision": round(c / l, 3), "labels": int(l)} for k, (c, l) in pooled.items() if l > 0}
    rows[variant] = row
if "oracle" in rows:
    oracle = rows["oracle"]["heldout_relation"]["mean"]
    for row in rows.values():
        row["ratio_to_oracle"] = round(row["heldout_relation"]["mean"] / oracle, 3) if oracle > 0 else None
print(json.dumps({"env_steps": steps, "seeds": seeds, "variants": rows}, indent=1))
PY
