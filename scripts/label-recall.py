#!/usr/bin/env python3
"""How many of the goals a random policy achieved does a generator name?

For each scene seed, `higher describe --json` rolls out 10 random pushes and lists the
generator's beam descriptions (with probabilities, each marked by the oracle) beside the
oracle's achieved goals. This counts, per goal kind, the achieved facts (a relation or "near"
said either way round is one fact) and those the generator names with probability at least
--min-probability (the relabel filter, generator.min_probability): recall, and the precision
of what it names. Usage:
  scripts/label-recall.py [--run models/relation_generator] [--seeds 100:300] [--min-probability 0.15]
"""
import argparse
import json
import re
import subprocess
import sys

COLOURS = ["red", "green", "blue", "yellow", "purple"]
NEAR = re.compile(r"\b(near|next to|close to|beside|by|touching)\b")


def kind(text):
    # Two colours name a relation or "near"; one a region.
    if sum(word in COLOURS for word in text.split()) < 2:
        return "region"
    return "near" if NEAR.search(text) else "relation"


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--higher", default="./build/higher")
    parser.add_argument("--run", default="models/relation_generator")
    parser.add_argument("--seeds", default="100:300")
    parser.add_argument("--min-probability", type=float, default=0.15)
    args = parser.parse_args()
    first, last = (int(x) for x in args.seeds.split(":"))
    achieved, named, right = {}, {}, {}
    for seed in range(first, last):
        out = subprocess.run([args.higher, "describe", "--run", args.run, "--seed", str(seed), "--top", "8", "--json"],
                             capture_output=True, text=True, check=True).stdout
        scene = json.loads(out)
        for text in scene["oracle_achieved"]:
            k = kind(text)
            achieved[k] = achieved.get(k, 0) + (1.0 if k == "region" else 0.5)  # both ways: one fact
        for d in scene["descriptions"]:
            if d["text"] and d["probability"] >= args.min_probability:
                k = kind(d["text"])
                named[k] = named.get(k, 0) + 1
                right[k] = right.get(k, 0) + int(d["oracle_achieved"])
    report = {"run": args.run, "seeds": args.seeds, "min_probability": args.min_probability, "by_kind": {}}
    for k in sorted(achieved):
        report["by_kind"][k] = {"achieved_facts": achieved[k], "named": named.get(k, 0),
                                "recall": right.get(k, 0) / achieved[k],
                                "precision": right.get(k, 0) / max(1, named.get(k, 0))}
    json.dump(report, sys.stdout, indent=1)
    print()


if __name__ == "__main__":
    main()
