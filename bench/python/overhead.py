"""The Python module's per-step overhead against the C++ it wraps, measured side by side
(docs/python.md): BlockWorld.step against `higher bench env`'s agent steps, and
VecBlockWorld(8).step on 0, 1 and 2 worker threads against `higher bench all`'s vec_env (the
project's VecEnv of 8 worlds). Random pushes, episodes reset as they end. Prints JSON.

    PYTHONPATH=build/python /usr/bin/python3 bench/python/overhead.py [--seconds 2] [--rounds 3]
"""
import argparse
import json
import os
import statistics
import subprocess
import time

import numpy as np

import higher

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def single_steps_per_s(seconds):
    env = higher.BlockWorld(seed=0)
    env.reset()
    rng = np.random.default_rng(0)
    actions = rng.integers(0, env.action_space.n, size=1_000_000)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        _, _, terminated, truncated, _ = env.step(int(actions[steps % len(actions)]))
        steps += 1
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def vec_steps_per_s(seconds, threads, n=8):
    vec = higher.VecBlockWorld(n, seed=0, threads=threads)
    rng = np.random.default_rng(0)
    actions = rng.integers(0, vec.single_action_space.n, size=(4096, n))
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        vec.step(actions[steps % len(actions)])
        steps += 1
    return steps * n / (time.perf_counter() - start)


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--seconds", type=float, default=2)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--higher", default=os.path.join(ROOT, "build", "higher"))
    args = parser.parse_args()
    python_single, cpp_single = [], []
    python_vec = {0: [], 1: [], 2: []}
    cpp_vec = {0: [], 1: [], 2: []}
    keys = {0: "env_steps_per_s_caller", 1: "env_steps_per_s_1_thread", 2: "env_steps_per_s_2_threads"}
    for _ in range(args.rounds):
        # Alternating: each round measures the C++ and the Python side back to back.
        env = json.loads(subprocess.run([args.higher, "bench", "env", "--json", "--rounds", "1", "--seconds", str(args.seconds)],
                                        capture_output=True, text=True, check=True).stdout)
        cpp_single.append(env["agent_steps_per_s"])
        python_single.append(single_steps_per_s(args.seconds))
        everything = json.loads(subprocess.run([args.higher, "bench", "all", "--json", "--rounds", "1", "--seconds",
                                                str(args.seconds), "--train-steps", "100"],
                                               capture_output=True, text=True, check=True).stdout)
        for threads in (0, 1, 2):
            cpp_vec[threads].append(everything["vec_env"][keys[threads]])
            python_vec[threads].append(vec_steps_per_s(args.seconds, threads))
    median = statistics.median
    out = {"rounds": args.rounds, "seconds": args.seconds,
           "single": {"python_steps_per_s": median(python_single), "cpp_steps_per_s": median(cpp_single),
                      "python_us_per_step": 1e6 / median(python_single), "cpp_us_per_step": 1e6 / median(cpp_single),
                      "overhead_us": 1e6 / median(python_single) - 1e6 / median(cpp_single)},
           "vec8": {}}
    for threads in (0, 1, 2):
        out["vec8"][f"threads_{threads}"] = {"python_env_steps_per_s": median(python_vec[threads]),
                                             "cpp_env_steps_per_s": median(cpp_vec[threads]),
                                             "ratio": median(python_vec[threads]) / median(cpp_vec[threads])}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
