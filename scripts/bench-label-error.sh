#!/usr/bin/env bash
# How wrong may the labels be (docs/higher.md): agents trained with SOURCE's relabels (oracle,
# default; or higher) of which a share p is made wrong (agent.relabel_error, for each p of
# SHARES, default 0,0.1,0.2,0.4,0.6,0.8) in each way of KINDS (default false_goal,wrong_attribute),
# on SEEDS (default 0,1,2) for STEPS env steps (default 80000), beside the no-relabelling
# baseline (`none`). JOBS runs (default 2) train at once; a finished run in OUT (default
# runs/label-error-SOURCE) is reused. Prints one JSON summary: per kind and p the held-out and
# held-out relation success over the seeds (mean, 95% Student-t interval, median), the share made
# wrong and the wall time; the p at which held-out relation success halves; and where it falls
# to the baseline's. Draws relation success against p into OUT/label_error.png (gnuplot).
# HIGHER (default ./build/higher) is the program that trains.
set -euo pipefail
cd "$(dirname "$0")/.."
source_name=${SOURCE:-oracle}
shares=${SHARES:-0,0.1,0.2,0.4,0.6,0.8}
kinds=${KINDS:-false_goal,wrong_attribute}
seeds=${SEEDS:-0,1,2}
steps=${STEPS:-80000}
jobs=${JOBS:-2}
out=${OUT:-runs/label-error-$source_name}
higher=${HIGHER:-./build/higher}
mkdir -p "$out"

# One line per run: its bench compare folder, variant, seed and the --set overrides.
tasks=()
for seed in ${seeds//,/ }; do
  tasks+=("$out/none none $seed")
  for share in ${shares//,/ }; do
    if [ "$share" = 0 ]; then
      tasks+=("$out/p0 $source_name $seed")
      continue
    fi
    for kind in ${kinds//,/ }; do
      tasks+=("$out/$kind-p$share $source_name $seed --set agent.relabel_error=$share --set agent.relabel_error_kind=\"$kind\"")
    done
  done
done
# bench compare trains what is missing and reuses what is finished, so each run is trained once;
# the report each call writes is left in the run's own folder.
printf '%s\n' "${tasks[@]}" | xargs -P "$jobs" -I{} bash -c '
  set -- {}
  folder=$1 variant=$2 seed=$3
  shift 3
  '"$higher"' bench compare --variants "$variant" --seeds "$seed" --steps '"$steps"' "$@" \
    --out "$folder" --report "$folder/$variant/seed$seed.compare.json" --json > /dev/null \
    2> "$folder.seed$seed.log" || { echo "bench-label-error: $folder seed $seed failed (see $folder.seed$seed.log)" >&2; exit 255; }'

/usr/bin/python3 - "$out" "$source_name" "$seeds" "$shares" "$kinds" "$steps" <<'PY'
import importlib.util, json, pathlib, subprocess, sys
spec = importlib.util.spec_from_file_location("summarize_evals", "scripts/summarize-evals.py")
summarize_evals = importlib.util.module_from_spec(spec)
spec.loader.exec_module(summarize_evals)
out, source = pathlib.Path(sys.argv[1]), sys.argv[2]
seeds = [int(s) for s in sys.argv[3].split(",")]
shares = [float(p) for p in sys.argv[4].split(",")]
kinds, steps = sys.argv[5].split(","), int(sys.argv[6])

def last_line(folder, variant, seed):
    lines = (out / folder / variant / f"seed{seed}" / "metrics.jsonl").read_text().splitlines()
    return json.loads([l for l in lines if l.strip()][-1])

def summarize(folder, variant):
    runs = [last_line(folder, variant, seed) for seed in seeds]
    return {
        "heldout": summarize_evals.summary([r["success_heldout"] for r in runs]),
        "heldout_relation": summarize_evals.summary([r["success_heldout_by_kind"]["relation"] for r in runs]),
        "relation_by_seed": {str(s): round(r["success_heldout_by_kind"]["relation"], 3) for s, r in zip(seeds, runs)},
        "share_made_wrong": round(sum(r.get("relabel_error_share", 0.0) for r in runs) / len(runs), 4),
        "generator_precision": round(sum(r.get("generator_precision", 0.0) for r in runs) / len(runs), 3) if source == "higher" else None,
        "wall_s": summarize_evals.summary([r["wall_s"] for r in runs]),
    }

def folder(kind, p):
    return "p0" if p == 0 else f"{kind}-p{p:g}"

baseline = summarize("none", "none")
result = {"source": source, "env_steps": steps, "seeds": seeds, "none": baseline, "kinds": {}}
for kind in kinds:
    rows = [{"p": p, **summarize(folder(kind, p), source)} for p in shares]
    relation = [(r["p"], r["heldout_relation"]["mean"]) for r in rows]
    def crossing(level):
        # The first p, linearly between grid points, at which the mean falls to `level`.
        for (p0, v0), (p1, v1) in zip(relation, relation[1:]):
            if v0 > level >= v1:
                return round(p0 + (v0 - level) / (v0 - v1) * (p1 - p0), 3)
        return None
    result["kinds"][kind] = {
        "rows": rows,
        "p_at_half_relation": crossing(relation[0][1] / 2),
        # Where it falls to the baseline's interval's top: no better than no relabelling.
        "p_at_baseline": crossing(baseline["heldout_relation"]["ci95"][1]),
    }
print(json.dumps(result, indent=1))

# The figure: held-out relation success against p, one line per kind, the baseline beside them.
data = out / "label_error.dat"
with data.open("w") as f:
    for kind in kinds:
        f.write(f'"{kind}"\n')
        for r in result["kinds"][kind]["rows"]:
            low, high = r["heldout_relation"]["ci95"]
            f.write(f'{r["p"]} {r["heldout_relation"]["mean"]} {max(low, 0)} {min(high, 1)}\n')
        f.write("\n\n")
none_mean = baseline["heldout_relation"]["mean"]
script = f"""
set terminal pngcairo size 720,440 font ',11' noenhanced
set output '{out}/label_error.png'
set title '{source} relabels made wrong, {steps // 1000}k env steps, {len(seeds)} seeds (95% intervals)'
set xlabel 'share of relabels made wrong (agent.relabel_error)'
set ylabel 'held-out relation success'
set yrange [0:1.05]
set xrange [-0.02:{max(shares) + 0.02}]
set key bottom left
set grid
plot for [i=0:{len(kinds) - 1}] '{data}' index i using 1:2:3:4 with yerrorlines lw 2 title columnheader(1), \\
     {none_mean} with lines dt 2 lc rgb 'gray40' title 'no relabelling (none)'
"""
subprocess.run(["gnuplot"], input=script, text=True, check=True)
print(f"wrote {out}/label_error.png", file=sys.stderr)
PY
