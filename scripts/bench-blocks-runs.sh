# Sourced by the block-count benchmarks (bench-zero-shot.sh, bench-mixed.sh): training one run
# per seed and evaluating each run on block counts, both reusing what OUT already holds.

# train_seeds OUT SEEDS JOBS TRAIN_ARGS...: `higher train TRAIN_ARGS --seed S --out OUT/seedS`
# for each seed, JOBS at a time; a run with a checkpoint is kept, a failed one named.
train_seeds() {
  local out=$1 seeds=$2 jobs=$3
  shift 3
  echo "${seeds//,/ }" | tr ' ' '\n' | grep . | xargs -P "$jobs" -I{} bash -c '
    run="$1/seed{}"
    [ -f "$run/checkpoint.bin" ] && exit 0
    rm -rf "$run"
    ./build/higher train "${@:2}" --seed {} --out "$run" > "$run.log" 2>&1 ||
      { echo "seed {} failed: see $run.log" >&2; exit 1; }
  ' _ "$out" "$@"
}

# eval_counts OUT SEEDS COUNTS EPISODES JOBS: EPISODES held-out-goal episodes of each run on each
# count (eval --blocks N), into OUT/seedS/blocks-N/eval.json; reports already there are kept.
eval_counts() {
  local out=$1 seeds=$2 counts=$3 episodes=$4 jobs=$5
  for seed in ${seeds//,/ }; do
    for blocks in ${counts//,/ }; do echo "$seed $blocks"; done
  done | xargs -P "$jobs" -L 1 bash -c '
    [ -f "$1/seed$3/blocks-$4/eval.json" ] && exit 0
    ./build/higher eval --run "$1/seed$3" --blocks "$4" --split heldout-goals --episodes "$2" \
      --out "$1/seed$3/blocks-$4" --json > /dev/null
  ' _ "$out" "$episodes"
}
