#!/usr/bin/env bash
# Offline generator precision against the number of training pairs: trains on the first N pairs
# of the shipped random-policy pairs (N = 100, 300, 1000, all 1,932) and reports on the 580
# held-out pairs, with the same number of training steps for each N (40 epochs of all pairs).
# Prints one JSON object: {"N": report, ...}. Takes a few minutes.
set -euo pipefail
cd "$(dirname "$0")/.."
higher=${HIGHER:-./build/higher}
out=${OUT:-runs/generator_pairs}
all_epochs=${EPOCHS:-40}
first=1
printf '{'
for pairs in 100 300 1000 1932; do
  epochs=$(( all_epochs * 1932 / pairs ))
  report=$("$higher" train-generator --data data/datasets/random_pairs_train.jsonl \
    --validation data/datasets/random_pairs_validation.jsonl --max-pairs "$pairs" --epochs "$epochs" \
    --out "$out/$pairs" --json 2>/dev/null)
  [[ $first == 1 ]] || printf ','
  first=0
  printf '"%s":%s' "$pairs" "$report"
done
printf '}\n'
