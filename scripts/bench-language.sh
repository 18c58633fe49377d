#!/usr/bin/env bash
# The wider language's learning figures: oracle HER and the default HIGhER at 80k env steps on
# SEEDS (default 0,1,2,20,21,22), each agent then evaluated on every split (300 episodes), and
# per seed set the mean and 95% interval of each split with the held-out splits' ratios to
# training phrasings. OUT (default runs/words80k) holds the runs; the summaries are printed as
# JSON, one object per variant and seed set.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${OUT:-runs/words80k}
seeds=${SEEDS:-0,1,2,20,21,22}
./build/higher bench compare --steps 80000 --seeds "$seeds" --variants oracle,higher --out "$out" --json > /dev/null
for variant in oracle higher; do
  for seed in ${seeds//,/ }; do
    ./build/higher eval --run "$out/$variant/seed$seed" --episodes 300 --split all --json --out "$out/$variant/seed$seed/eval" > /dev/null
  done
done
for variant in oracle higher; do
  for set in "0 1 2" "20 21 22"; do
    files=()
    for seed in $set; do [ -f "$out/$variant/seed$seed/eval/eval.json" ] && files+=("$out/$variant/seed$seed/eval/eval.json"); done
    [ ${#files[@]} -gt 0 ] || continue
    /usr/bin/python3 scripts/summarize-evals.py "${files[@]}" --ratio heldout-combinations/train --ratio heldout-phrasings/train
  done
done
