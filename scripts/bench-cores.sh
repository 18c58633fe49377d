#!/usr/bin/env bash
# Do this machine's two vCPUs share one physical core? (docs/performance.md, "What bounds a
# run"). One single-threaded 512x512 float product in a loop (numpy over OpenBLAS) for SECONDS
# (default 5) on CPU 0 alone, on CPU 1 alone, then on both at once; prints GFLOP/s as JSON. Two
# hyperthreads of one core would each fall to about half when both run; two cores keep their own.
set -euo pipefail
seconds=${SECONDS_EACH:-5}
export OPENBLAS_NUM_THREADS=1
product='
import sys, time
import numpy as np
n = 512
a = np.random.rand(n, n).astype(np.float32)
b = np.random.rand(n, n).astype(np.float32)
for _ in range(20): a @ b
start, products = time.time(), 0
while time.time() - start < float(sys.argv[1]):
    a @ b
    products += 1
print("%.1f" % (2 * n ** 3 * products / (time.time() - start) / 1e9))'
alone0=$(taskset -c 0 /usr/bin/python3 -c "$product" "$seconds")
alone1=$(taskset -c 1 /usr/bin/python3 -c "$product" "$seconds")
both0_file=$(mktemp)
trap 'rm -f "$both0_file"' EXIT
taskset -c 0 /usr/bin/python3 -c "$product" "$seconds" > "$both0_file" &
both1=$(taskset -c 1 /usr/bin/python3 -c "$product" "$seconds")
wait
both0=$(cat "$both0_file")
echo "{\"alone_gflops\": [$alone0, $alone1], \"together_gflops\": [$both0, $both1]}"
