#!/usr/bin/env bash
# Offline learning from datasets (docs/agent.md, "Learning from datasets"): held-out success
# after UPDATES updates (default 20000) for each learner (bc, cql, dqn), data kind (expert:
# the scripted expert on training tasks; play: unlabelled random-policy episodes), hindsight
# label source (oracle; higher: the shipped generator, no oracle in training) and dataset size
# (SIZES episodes, default "1000 5000 20000"), on SEEDS (default 0). JOBS runs at once
# (default 2). OUT (default runs/bench-offline) holds the datasets and the runs; one JSON object
# per run is printed (scripts/summarize-offline.py makes the table).
set -euo pipefail
cd "$(dirname "$0")/.."
out=${OUT:-runs/bench-offline}
sizes=${SIZES:-1000 5000 20000}
seeds=${SEEDS:-0}
updates=${UPDATES:-20000}
learners=${LEARNERS:-bc cql dqn}
kinds=${KINDS:-expert play}
labels=${LABELS:-oracle higher}
jobs=${JOBS:-2}
mkdir -p "$out/data" "$out/runs"

# The largest dataset of each kind; a smaller one is its first lines (episode i's seed depends
# only on the seed and i, so `--episodes N` writes the same lines).
largest=$(printf '%s\n' $sizes | sort -n | tail -1)
[ -f "$out/data/play_$largest.jsonl" ] || ./build/higher data generate --episodes "$largest" --unlabelled --seed 5 --out "$out/data/play_$largest.jsonl" > /dev/null
[ -f "$out/data/expert_$largest.jsonl" ] || ./build/higher data generate --episodes "$largest" --policy expert --seed 6 --out "$out/data/expert_$largest.jsonl" > /dev/null
for kind in play expert; do
  for size in $sizes; do
    [ -f "$out/data/${kind}_$size.jsonl" ] || head -n "$size" "$out/data/${kind}_$largest.jsonl" > "$out/data/${kind}_$size.jsonl"
  done
done

# One line per run: its arguments; the runs already done are skipped.
runs=()
for kind in $kinds; do for size in $sizes; do for learner in $learners; do for label in $labels; do for seed in $seeds; do
  name="${kind}_${size}_${learner}_${label}_seed$seed"
  [ -f "$out/runs/$name/metrics.jsonl" ] && continue
  runs+=("$name $kind $size $learner $label $seed")
done; done; done; done; done
printf '%s\n' "${runs[@]}" | grep . | xargs -P "$jobs" -L 1 bash -c '
  name=$0 kind=$1 size=$2 learner=$3 label=$4 seed=$5
  rm -rf "'"$out"'/runs/$name"
  ./build/higher train --offline --dataset "'"$out"'/data/${kind}_$size.jsonl" --relabel "$label" --seed "$seed" \
    --set agent.loss="$learner" --steps '"$updates"' --set agent.eval_every='"$updates"' \
    --out "'"$out"'/runs/$name" > "'"$out"'/runs/$name.log" 2>&1 || echo "$name failed: see '"$out"'/runs/$name.log" >&2
' || true
/usr/bin/python3 scripts/summarize-offline.py "$out/runs"
