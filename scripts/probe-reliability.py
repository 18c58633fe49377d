#!/usr/bin/python3
"""A scripted probe of every boundary where a user's path, bytes or signal enters (docs/
reliability.md, "Probe"): hostile inputs to each command, in a scratch folder beside a victim
file. Each case passes when the command ends within its timeout, by exit code rather than a
signal (a stop by SIGINT or SIGTERM exits 130), says what is wrong in one line when it refuses,
and leaves the victim file and every file it was not asked to write as they were. Prints one
JSON object per boundary, then the totals.

    /usr/bin/python3 scripts/probe-reliability.py [--higher build/higher] [--only BOUNDARY]
"""
import argparse
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SMALL = ["--set", "agent.eval_every=200", "--set", "agent.eval_episodes=4", "--set", "agent.learning_starts=100",
         "--set", "agent.num_envs=4", "--set", "env.num_blocks=2"]


def digest(folder):
    """Every file under folder with its bytes' hash (links as their target text)."""
    out = {}
    for base, _, files in os.walk(folder):
        for name in files:
            path = os.path.join(base, name)
            if os.path.islink(path):
                out[path] = "link:" + os.readlink(path)
            else:
                with open(path, "rb") as f:
                    out[path] = hashlib.sha256(f.read()).hexdigest()
    return out


class Probe:
    def __init__(self, higher, scratch):
        self.higher, self.scratch = higher, scratch
        self.results = {}
        self.victim = os.path.join(scratch, "keep", "victim.txt")
        os.makedirs(os.path.dirname(self.victim))
        with open(self.victim, "w") as f:
            f.write("the user's file\n")

    def case(self, boundary, name, args, refuse=True, timeout=120, stdin=None, writes=(), stop=None):
        """Runs `higher args`; refuse: a one-line error and a non-zero exit are expected (else exit
        0); writes: the paths it may create or change; stop: a signal sent after that many seconds."""
        before = digest(self.scratch)
        start = time.time()
        process = subprocess.Popen([self.higher] + args, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                   stderr=subprocess.PIPE, cwd=self.scratch)
        if stop is not None:
            time.sleep(stop[1])
            process.send_signal(stop[0])
        try:
            out, err = process.communicate(stdin.encode() if isinstance(stdin, str) else stdin, timeout=timeout)
            hung = False
        except subprocess.TimeoutExpired:
            process.kill()
            out, err = process.communicate()
            hung = True
        code = process.returncode
        errors = [line for line in err.decode("utf-8", "replace").splitlines()
                  if line.strip() and "%" not in line and not line.startswith(("note:", "eval:", "train:"))]
        after = digest(self.scratch)
        allowed = [os.path.join(self.scratch, w) for w in writes]
        touched = [p for p in set(before) | set(after) if before.get(p) != after.get(p)
                   and not any(p == a or p.startswith(a.rstrip("/") + "/") for a in allowed)]
        problems = []
        if hung:
            problems.append("hang")
        elif code < 0 or (code >= 128 and code != 130):
            problems.append(f"signal exit {code}")
        elif refuse and code == 0:
            problems.append("accepted")
        elif not refuse and code not in (0, 130):
            problems.append(f"exit {code}: {errors[-1] if errors else ''}")
        if refuse and not hung and len(errors) != 1:
            problems.append(f"{len(errors)} error lines")
        if touched:
            problems.append("touched " + ", ".join(os.path.relpath(p, self.scratch) for p in sorted(touched)))
        row = self.results.setdefault(boundary, {"cases": 0, "passed": 0, "failures": []})
        row["cases"] += 1
        if problems:
            row["failures"].append({"case": name, "problems": problems, "seconds": round(time.time() - start, 1)})
        else:
            row["passed"] += 1


def probe_all(p):
    s = p.scratch
    unwritable = "/proc/higher-probe"  # no folder can be made there, not even by root (CI runs as root)
    with open(os.path.join(s, "bad.jsonl"), "w") as f:
        f.write('{"scene": {"num_blocks": 9}}\n')
    with open(os.path.join(s, "dup.json"), "w") as f:
        f.write('{"agent": {"gamma": 0.5, "gamma": 0.7}}\n')
    with open(os.path.join(s, "binary.jsonl"), "wb") as f:
        f.write(os.urandom(4096))

    # Instruction text, as the commands that read it take it.
    for name, text in [("C1 control (CSI)", "push the red\x9b2J block left"), ("ESC sequence", "push \x1b[31mred left"),
                       ("10k characters", "red " * 2500), ("empty", ""), ("not UTF-8", b"push \xff\xfe red".decode("latin-1")),
                       ("only a verb", "push"), ("the same block twice", "push the red block left of the red block")]:
        p.case("instruction text", f"oracle check: {name}", ["oracle", "check", "--seed", "1", text])
        p.case("instruction text", f"run: {name}", ["run", "--run", os.path.join(ROOT, "models/default"), text])

    # Block counts and configs.
    for blocks in ["1", "9", "5-2", "abc", "2-5", "-3"]:
        p.case("block counts", f"scene --blocks {blocks}", ["scene", "--blocks", blocks])
        p.case("block counts", f"eval --blocks {blocks}", ["eval", "--run", os.path.join(ROOT, "models/default"), "--blocks",
                                                            blocks, "--episodes", "2", "--out", "evals"], writes=["evals"])
    for value in ["5-2", "2-9", "2,2", "1-5", "two"]:
        p.case("config and --set", f"env.num_blocks={value}", ["scene", "--set", f"env.num_blocks={value}"])
    for item in ["agent.gamma=2", "agent.replay_capacity=2000000000", "nosection", "agent.nokey=1", "env.max_steps=100000000"]:
        p.case("config and --set", f"--set {item}", ["train", "--steps", "100", "--set", item, "--out", "r"], writes=["r"])
    p.case("config and --set", "a duplicate key", ["scene", "--config", "dup.json"])
    p.case("config and --set", "an endless config", ["scene", "--config", "/dev/zero"])
    p.case("config and --set", "a missing config", ["scene", "--config", "missing.json"])

    # Paths the user gives: files where folders belong, read-only folders, links, the victim.
    p.case("output paths", "train --out a file", ["train", "--steps", "100", "--out", p.victim] + SMALL)
    p.case("output paths", "train --out unwritable", ["train", "--steps", "100", "--out", unwritable + "/run"] + SMALL)
    p.case("output paths", "render --out unwritable", ["render", "--seed", "1", "--out", unwritable + "/x.png"])
    p.case("output paths", "render --out a folder", ["render", "--seed", "1", "--out", "keep"])
    p.case("output paths", "export --out the victim's folder", ["export", "--run", os.path.join(ROOT, "models/default"),
                                                                 "--out", "keep"])
    p.case("output paths", "eval --out unwritable", ["eval", "--run", os.path.join(ROOT, "models/default"), "--episodes", "2",
                                                    "--out", unwritable + "/e"])
    p.case("output paths", "data generate --out unwritable", ["data", "generate", "--episodes", "2", "--out", unwritable + "/d.jsonl"])
    p.case("output paths", "run --render unwritable", ["run", "--run", os.path.join(ROOT, "models/default"), "--render",
                                                      unwritable + "/x.gif", "push the red block to the centre"])
    os.symlink(p.victim, os.path.join(s, "link.png"))
    p.case("output paths", "render --out a link to the victim", ["render", "--seed", "1", "--out", "link.png"],
           refuse=False, writes=["link.png"])
    p.case("output paths", "--size 4294967360x64", ["run", "--run", os.path.join(ROOT, "models/default"), "--render", "x.gif",
                                                    "--size", "4294967360x64", "push the red block to the centre"])

    # Files the user gives to read.
    for name, path in [("a missing file", "missing.jsonl"), ("binary garbage", "binary.jsonl"), ("a bad scene", "bad.jsonl"),
                       ("a folder", "keep"), ("/dev/zero", "/dev/zero")]:
        p.case("input files", f"data check {name}", ["data", "check", path])
        p.case("input files", f"train --dataset {name}", ["train", "--offline", "--steps", "10", "--dataset", path,
                                                          "--out", "off"])
    for name, path in [("a missing run", "missing-run"), ("a folder with no checkpoint", "keep"), ("a file", p.victim)]:
        p.case("input files", f"eval {name}", ["eval", "--run", path, "--episodes", "2"])
        p.case("input files", f"describe {name}", ["describe", "--run", path])

    # Signals during training: a checkpoint and exit 130, then a resume as typed to its end.
    for sig in (signal.SIGINT, signal.SIGTERM):
        run = f"signal-{sig.name}"
        p.case("signals", f"{sig.name} mid-run", ["train", "--steps", "1000000", "--out", run] + SMALL, refuse=False,
               writes=[run], stop=(sig, 3))
        p.case("signals", f"resume after {sig.name}", ["train", "--resume", "--steps", "3000", "--out", run], refuse=False,
               writes=[run], timeout=300)

    # The shell's input.
    p.case("shell input", "control bytes, a long line, quit-prefixed text, then quit",
           ["shell", "--run", os.path.join(ROOT, "models/default")], refuse=False,
           stdin="push the red\x9b block left\n" + "x" * 5000 + "\nquit now\nreset -1\nrender bad\x07name.png\nquit\n",
           writes=[])


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--higher", default=os.path.join(ROOT, "build", "higher"))
    args = parser.parse_args()
    scratch = tempfile.mkdtemp(prefix="higher-probe-")
    try:
        probe = Probe(os.path.abspath(args.higher), scratch)
        probe_all(probe)
        total = {"cases": 0, "passed": 0}
        for boundary, row in probe.results.items():
            print(json.dumps({"boundary": boundary, **row}))
            total["cases"] += row["cases"]
            total["passed"] += row["passed"]
        print(json.dumps({"total": total}))
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
