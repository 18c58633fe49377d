#!/usr/bin/python3
"""Mean and Student's t 95% interval, over runs, of each split's success in eval.json files.

Usage: /usr/bin/python3 scripts/summarize-evals.py RUN_EVAL_JSON... [--ratio SPLIT/BASE ...]
Prints one JSON object: per split, overall and per kind, the mean, the interval and the runs'
values; each --ratio A/B adds the ratio of split A's mean to split B's (overall and per kind).
"""
import json
import math
import statistics
import sys

# Two-sided 95% critical values of Student's t by degrees of freedom (1..30).
T95 = [12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
       2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
       2.052, 2.048, 2.045, 2.042]


def interval(values):
    n = len(values)
    mean = sum(values) / n
    if n < 2:
        return mean, [mean, mean]
    sd = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1))
    half = T95[min(n - 1, len(T95)) - 1] * sd / math.sqrt(n)
    return mean, [mean - half, mean + half]


def summary(values):
    """The mean, its interval and the median, rounded to 3 places (the benchmarks' summaries)."""
    mean, (low, high) = interval(values)
    return {"mean": round(mean, 3), "ci95": [round(low, 3), round(high, 3)], "median": round(statistics.median(values), 3)}


def main(argv):
    files, ratios = [], []
    args = iter(argv)
    for arg in args:
        if arg == "--ratio":
            ratios.append(next(args).split("/"))
        else:
            files.append(arg)
    if not files:
        sys.exit("usage: summarize-evals.py EVAL_JSON... [--ratio SPLIT/BASE ...]")
    values = {}  # split -> key ("all" or a kind) -> [values]
    for path in files:
        with open(path, encoding="utf-8") as f:
            report = json.load(f)
        for split, figures in report["splits"].items():
            values.setdefault(split, {}).setdefault("all", []).append(figures["success"])
            for kind, value in figures.get("by_kind", {}).items():
                values[split].setdefault(kind, []).append(value)
    out = {"runs": len(files), "splits": {}}
    for split, keys in values.items():
        out["splits"][split] = {}
        for key, runs in keys.items():
            mean, ci = interval(runs)
            out["splits"][split][key] = {"mean": round(mean, 4), "ci95": [round(c, 4) for c in ci],
                                         "runs": [round(v, 4) for v in runs]}
    for split, base in ratios:
        out.setdefault("ratios", {})[split + "/" + base] = {
            key: round(out["splits"][split][key]["mean"] / out["splits"][base][key]["mean"], 4)
            for key in out["splits"][split] if key in out["splits"][base] and out["splits"][base][key]["mean"] > 0}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main(sys.argv[1:])
