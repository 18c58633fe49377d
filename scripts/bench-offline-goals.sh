#!/usr/bin/env bash
# The offline goals of docs/agent.md ("Learning from datasets"), on SEEDS (default
# 0,1,2,20,21,22), each figure with no oracle in training (the oracle only evaluates):
#   expert500: behaviour cloning on data/datasets/expert_episodes_500.jsonl, hindsight labels by
#              the shipped generator, EXPERT_UPDATES updates (default 6000);
#   play20k:   LEARNER (default dqn) on 20,000 unlabelled random-policy episodes
#              (scripts/bench-offline.sh's play data), labels by the shipped generator,
#              PLAY_UPDATES updates (default 40000);
#   online:    on ONLINE_SEEDS (default 0,1,2), online HIGhER for 80k env steps from scratch and
#              from the play20k agent (train --from): with the default learner (dqn), with
#              LEARNER's loss, and with LEARNER's loss and the play data kept in its replay buffer
#              (--dataset); evaluated every 5k env steps, with the first evaluation at which
#              held-out relation success reaches 0.9.
# OUT (default runs/bench-offline) holds the runs (its data/ the datasets); JSON is printed.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${OUT:-runs/bench-offline}
seeds=${SEEDS:-0,1,2,20,21,22}
online_seeds=${ONLINE_SEEDS:-0,1,2}
learner=${LEARNER:-dqn}
expert_updates=${EXPERT_UPDATES:-6000}
play_updates=${PLAY_UPDATES:-40000}
jobs=${JOBS:-2}
mkdir -p "$out/goals" "$out/data"
[ -f "$out/data/play_20000.jsonl" ] || ./build/higher data generate --episodes 20000 --unlabelled --seed 5 --out "$out/data/play_20000.jsonl" > /dev/null

# One run per line: NAME then the train arguments; runs already done are skipped.
run_all() {
  grep . | xargs -P "$jobs" -L 1 bash -c '
    name=$0
    [ -f "'"$out"'/goals/$name/metrics.jsonl" ] && exit 0
    rm -rf "'"$out"'/goals/$name"
    ./build/higher train "$@" --out "'"$out"'/goals/$name" > "'"$out"'/goals/$name.log" 2>&1 ||
      echo "$name failed: see '"$out"'/goals/$name.log" >&2
  ' || true
}
for seed in ${seeds//,/ }; do
  echo "expert500_bc_seed$seed --offline --dataset data/datasets/expert_episodes_500.jsonl --relabel higher --set agent.loss=bc --steps $expert_updates --set agent.eval_every=$expert_updates --seed $seed"
  echo "play20k_${learner}_seed$seed --offline --dataset $out/data/play_20000.jsonl --relabel higher --set agent.loss=$learner --steps $play_updates --set agent.eval_every=$play_updates --seed $seed"
done | run_all
for seed in ${online_seeds//,/ }; do
  online="--relabel higher --steps 80000 --set agent.eval_every=5000 --set agent.eval_episodes=200 --seed $seed"
  echo "online_scratch_seed$seed $online"
  echo "online_from_play20k_seed$seed $online --from $out/goals/play20k_${learner}_seed$seed"
  echo "online_from_play20k_same_loss_seed$seed $online --from $out/goals/play20k_${learner}_seed$seed --set agent.loss=$learner"
  echo "online_from_play20k_with_data_seed$seed $online --from $out/goals/play20k_${learner}_seed$seed --set agent.loss=$learner --dataset $out/data/play_20000.jsonl"
done | run_all

/usr/bin/python3 - "$out/goals" <<'PY'
import json, pathlib, sys
root = pathlib.Path(sys.argv[1])
for metrics in sorted(root.glob("*/metrics.jsonl")):
    lines = [json.loads(l) for l in metrics.read_text().splitlines() if l.strip()]
    last = lines[-1]
    run = {"run": metrics.parent.name, "updates": last["updates"], "env_steps": last["env_steps"],
           "heldout": round(last["success_heldout"], 3),
           "heldout_relation": round(last["success_heldout_by_kind"].get("relation", 0.0), 3),
           "learn_s": round(last["time_s"]["learn"], 1), "wall_s": round(last["wall_s"], 1)}
    if metrics.parent.name.startswith("online"):
        reached = [l["env_steps"] for l in lines if l["success_heldout_by_kind"].get("relation", 0.0) >= 0.9]
        run["env_steps_to_relation_0.9"] = reached[0] if reached else None
        run["relation_curve"] = [[l["env_steps"], round(l["success_heldout_by_kind"].get("relation", 0.0), 3)] for l in lines]
    judged = [l for l in lines if l.get("generator_labels", 0) > 0]
    if judged and not metrics.parent.name.startswith("online"):  # offline, the labels are made at load
        run["labels"] = judged[0]["generator_labels"]
        run["label_precision"] = round(judged[0]["generator_precision"], 3)
        run["label_precision_by_kind"] = {k: round(v, 3) for k, v in judged[0]["generator_precision_by_kind"].items()}
    print(json.dumps(run))
PY
