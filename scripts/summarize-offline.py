#!/usr/bin/env python3
"""The runs of scripts/bench-offline.sh as one JSON object each, then a table: held-out success
(and held-out relation success) per kind, size, learner and label source; with several seeds,
the mean and a 95% t interval of held-out success."""
import json
import math
import pathlib
import sys
from statistics import mean, stdev

T95 = {1: 12.71, 2: 4.30, 3: 3.18, 4: 2.78, 5: 2.57, 6: 2.45, 7: 2.36, 8: 2.31, 9: 2.26}


def interval(values):
    if len(values) < 2:
        return None
    half = T95.get(len(values) - 1, 1.96) * stdev(values) / math.sqrt(len(values))
    return [round(mean(values) - half, 3), round(mean(values) + half, 3)]


def main(root):
    groups = {}
    for metrics in sorted(pathlib.Path(root).glob("*/metrics.jsonl")):
        lines = [json.loads(line) for line in metrics.read_text().splitlines() if line.strip()]
        if not lines:
            continue
        kind, size, learner, label, seed = metrics.parent.name.split("_")
        last = lines[-1]
        run = {"run": metrics.parent.name, "kind": kind, "episodes": int(size), "learner": learner, "labels": label,
               "seed": int(seed.removeprefix("seed")), "updates": last["updates"],
               "heldout": round(last["success_heldout"], 3),
               "heldout_relation": round(last["success_heldout_by_kind"].get("relation", 0.0), 3),
               "train": round(last["success_train"], 3), "mean_q": round(last["mean_q"], 3),
               "learn_s": round(last["time_s"]["learn"], 1), "peak_rss_mb": round(last["peak_rss_mb"])}
        print(json.dumps(run))
        groups.setdefault((kind, int(size), learner, label), []).append(run)
    print("\n| data | episodes | learner | labels | held-out | held-out relation | seeds |")
    print("|---|---|---|---|---|---|---|")
    for (kind, size, learner, label), runs in sorted(groups.items()):
        heldout = [r["heldout"] for r in runs]
        relation = [r["heldout_relation"] for r in runs]
        ci = interval(heldout)
        print(f"| {kind} | {size:,} | {learner} | {label} | {mean(heldout):.3f}" + (f" [{ci[0]:.2f}, {ci[1]:.2f}]" if ci else "") +
              f" | {mean(relation):.3f} | {','.join(str(r['seed']) for r in runs)} |")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "runs/bench-offline/runs")
