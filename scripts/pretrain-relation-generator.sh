#!/usr/bin/env bash
# The pretrained generator of HIGhER's best variant (docs/higher.md): 20,000 random-policy
# episodes whose pair records name a relation when the episode made one (else "near", else any
# achieved goal), 15 epochs, reported on 2,000 other episodes' pairs. The oracle labels this
# dataset (an instruction dataset, as a human annotator would write one); during training the
# generator then relabels without it. About 10 minutes on 2 cores.
# Then: higher bench compare --variants higher-pretrained --generator "$OUT/generator"
set -euo pipefail
cd "$(dirname "$0")/.."
higher=${HIGHER:-./build/higher}
out=${OUT:-runs/relation_generator}
mkdir -p "$out"
"$higher" data generate --episodes 20000 --pairs --prefer relation,near --seed 11 --out "$out/train.jsonl" --json 2>/dev/null
"$higher" data generate --episodes 2000 --pairs --prefer relation,near --seed 12 --out "$out/validation.jsonl" --json 2>/dev/null
"$higher" train-generator --data "$out/train.jsonl" --validation "$out/validation.jsonl" --epochs 15 \
  --set generator.pair_codes=true \
  --out "$out/generator" --json 2>/dev/null
