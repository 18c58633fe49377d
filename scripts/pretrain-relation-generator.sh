#!/usr/bin/env bash
# Rebuilds models/relation_generator, the generator `higher train --relabel higher` starts from
# (generator.start_from), on scenes of BLOCKS blocks (default 3; "2-5": each episode draws its
# count, as in a mixed world's training): 20,000 random-policy episodes whose pair records name a
# relation when the episode made one (else "near", else any achieved goal), from each episode's
# start to its end, and 80,000 more from a random span of each episode (a state and a later one,
# with an empty instruction when nothing was achieved over it: HIGhER describes from every
# transition's start, generator.describe_from, and says nothing where nothing was achieved); the
# goal decoder trained 60 epochs, reported on VALIDATION_EPISODES (2,000) other episodes' pairs
# (with several counts, per count in the report's by_blocks). Records that name a held-out goal are dropped from both.
# pairs.bin, what online rehearsal draws from, keeps 32,673 of the training pairs (spread
# evenly), so the directory stays small. The oracle labels this dataset (an instruction dataset,
# as a human annotator would write one); during training the generator then relabels without
# it. The default config otherwise (CONFIG, with SET's space-separated section.key=VALUE
# overrides, VALUE in JSON); the datasets are made two at a time. About 25 minutes here.
# models/relation_generator_text, the text decoder the ladder's pretrained rung starts from
# (docs/higher.md), is: OUT=models/relation_generator_text SET='generator.decoder="text"
# generator.input_feeding=false generator.colour_keys=false generator.pair_geometry=false'
# bash scripts/pretrain-relation-generator.sh
set -euo pipefail
cd "$(dirname "$0")/.."
higher=${HIGHER:-./build/higher}
data=${DATA:-runs/relation_generator}
out=${OUT:-models/relation_generator}
blocks=${BLOCKS:-3}
validation=${VALIDATION_EPISODES:-2000}
mkdir -p "$data"
config="$data/config.json"
/usr/bin/python3 - "${CONFIG:-configs/default.json}" "$blocks" "$config" "${SET:-}" <<'PY'
import json, sys
config = json.load(open(sys.argv[1]))
config["env"]["num_blocks"] = int(sys.argv[2]) if sys.argv[2].isdigit() else sys.argv[2]
for setting in sys.argv[4].split():
    path, _, value = setting.partition("=")
    section, _, key = path.partition(".")
    try:
        if not key or key not in config.get(section, {}):
            raise ValueError
        config[section][key] = json.loads(value)
    except ValueError:
        sys.exit(f"pretrain-relation-generator.sh: SET {setting!r}: expected section.key=VALUE, a key of the config and a JSON value")
json.dump(config, open(sys.argv[3], "w"), indent=2)
PY
"$higher" data generate --config "$config" --episodes 20000 --pairs --prefer relation,near --seed 11 --out "$data/train.jsonl" --json 2>/dev/null &
"$higher" data generate --config "$config" --episodes 20000 --pairs --spans --prefer relation,near --seed 13 --out "$data/train_spans.jsonl" --json 2>/dev/null
wait $!
"$higher" data generate --config "$config" --episodes 30000 --pairs --spans --prefer relation,near --seed 14 --out "$data/train_spans_14.jsonl" --json 2>/dev/null &
"$higher" data generate --config "$config" --episodes 30000 --pairs --spans --prefer relation,near --seed 15 --out "$data/train_spans_15.jsonl" --json 2>/dev/null
wait $!
"$higher" data generate --config "$config" --episodes "$validation" --pairs --prefer relation,near --seed 12 --out "$data/validation.jsonl" --json 2>/dev/null
training="$data/train.jsonl,$data/train_spans.jsonl,$data/train_spans_14.jsonl,$data/train_spans_15.jsonl"
"$higher" train-generator --config "$config" --data "$training" --validation "$data/validation.jsonl" --epochs 60 --rehearsal-pairs 32673 \
  --out "$out" --json 2>/dev/null
cat > "$out/COMMAND" <<DONE
# $out was made by scripts/pretrain-relation-generator.sh (BLOCKS=$blocks); its report is in generator.json.
# $config is ${CONFIG:-configs/default.json} with env.num_blocks "$blocks"${SET:+ and $SET}.
$higher data generate --config $config --episodes 20000 --pairs --prefer relation,near --seed 11 --out $data/train.jsonl
$higher data generate --config $config --episodes 20000 --pairs --spans --prefer relation,near --seed 13 --out $data/train_spans.jsonl
$higher data generate --config $config --episodes 30000 --pairs --spans --prefer relation,near --seed 14 --out $data/train_spans_14.jsonl
$higher data generate --config $config --episodes 30000 --pairs --spans --prefer relation,near --seed 15 --out $data/train_spans_15.jsonl
$higher data generate --config $config --episodes $validation --pairs --prefer relation,near --seed 12 --out $data/validation.jsonl
$higher train-generator --config $config --data $training --validation $data/validation.jsonl --epochs 60 --rehearsal-pairs 32673 --out $out
DONE
