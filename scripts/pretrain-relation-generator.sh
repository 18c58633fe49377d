#!/usr/bin/env bash
# Rebuilds models/relation_generator, the generator `higher train --relabel higher` starts from
# (generator.start_from): 20,000 random-policy episodes whose pair records name a relation when
# the episode made one (else "near", else any achieved goal), from each episode's start to its
# end, and 80,000 more from a random span of each episode (a state and a later one, with an empty
# instruction when nothing was achieved over it: HIGhER describes from every transition's start,
# generator.describe_from, and says nothing where nothing was achieved); the goal decoder trained 60
# epochs, reported on 2,000 other episodes' pairs. Records that name a held-out goal are dropped
# from both. pairs.bin, what online rehearsal draws from, keeps 32,673 of the training pairs
# (spread evenly), so the directory stays small. The oracle labels this dataset (an instruction
# dataset, as a human annotator would write one); during training the generator then relabels
# without it. About 20 minutes here (the datasets 12, the training 8).
set -euo pipefail
cd "$(dirname "$0")/.."
higher=${HIGHER:-./build/higher}
data=${DATA:-runs/relation_generator}
out=${OUT:-models/relation_generator}
mkdir -p "$data"
"$higher" data generate --episodes 20000 --pairs --prefer relation,near --seed 11 --out "$data/train.jsonl" --json 2>/dev/null
"$higher" data generate --episodes 20000 --pairs --spans --prefer relation,near --seed 13 --out "$data/train_spans.jsonl" --json 2>/dev/null
"$higher" data generate --episodes 30000 --pairs --spans --prefer relation,near --seed 14 --out "$data/train_spans_14.jsonl" --json 2>/dev/null
"$higher" data generate --episodes 30000 --pairs --spans --prefer relation,near --seed 15 --out "$data/train_spans_15.jsonl" --json 2>/dev/null
"$higher" data generate --episodes 2000 --pairs --prefer relation,near --seed 12 --out "$data/validation.jsonl" --json 2>/dev/null
training="$data/train.jsonl,$data/train_spans.jsonl,$data/train_spans_14.jsonl,$data/train_spans_15.jsonl"
"$higher" train-generator --data "$training" --validation "$data/validation.jsonl" --epochs 60 --rehearsal-pairs 32673 \
  --out "$out" --json 2>/dev/null
cat > "$out/COMMAND" <<DONE
# $out was made by scripts/pretrain-relation-generator.sh; its report is in generator.json.
$higher data generate --episodes 20000 --pairs --prefer relation,near --seed 11 --out $data/train.jsonl
$higher data generate --episodes 20000 --pairs --spans --prefer relation,near --seed 13 --out $data/train_spans.jsonl
$higher data generate --episodes 30000 --pairs --spans --prefer relation,near --seed 14 --out $data/train_spans_14.jsonl
$higher data generate --episodes 30000 --pairs --spans --prefer relation,near --seed 15 --out $data/train_spans_15.jsonl
$higher data generate --episodes 2000 --pairs --prefer relation,near --seed 12 --out $data/validation.jsonl
$higher train-generator --data $training --validation $data/validation.jsonl --epochs 60 --rehearsal-pairs 32673 --out $out
DONE
