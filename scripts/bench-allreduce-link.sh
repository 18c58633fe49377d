#!/usr/bin/env bash
# The gradient sum across two hosts on a link of limited rate (docs/distributed.md, "A slower
# link"): two network namespaces joined by a veth pair, each end shaped by `tc ... tbf` to each
# rate of RATES (default none,1gbit,100mbit; none: the veth unshaped), and bench_allreduce's
# rank 0 and rank 1 one on each host, summing FLOATS (default 62473,250000,1000000; 62,473 is the
# default network's gradient) ROUNDS times (default 30; the median is printed). Prints one JSON
# line per rate and size. Needs root; removes its namespaces on any exit.
set -euo pipefail
cd "$(dirname "$0")/.."
rates=${RATES:-none,1gbit,100mbit}
floats=${FLOATS:-62473,250000,1000000}
rounds=${ROUNDS:-30}
bench=${BENCH:-./build/bench_allreduce}
[ "$(id -u)" = 0 ] || { echo "bench-allreduce-link: network namespaces need root" >&2; exit 2; }
prefix=higher-link-$$
a=$prefix-a b=$prefix-b
trap 'ip netns del $a 2>/dev/null || true; ip netns del $b 2>/dev/null || true' EXIT

ip netns add "$a"
ip netns add "$b"
ip link add eth0 netns "$a" type veth peer name eth0 netns "$b"
ip -n "$a" addr add 10.232.0.1/24 dev eth0
ip -n "$b" addr add 10.232.0.2/24 dev eth0
for host in "$a" "$b"; do ip -n "$host" link set eth0 up; ip -n "$host" link set lo up; done

port=29600
for rate in ${rates//,/ }; do
  for host in "$a" "$b"; do
    tc -n "$host" qdisc del dev eth0 root 2>/dev/null || true
    # The bucket (BURST, default 128 KB: about 1 ms at 1 Gbit/s) small enough that a sum waits for the
    # link as on a real one; at 32 KB this VM's timers let 1gbit pass only a third of its rate.
    [ "$rate" = none ] || tc -n "$host" qdisc add dev eth0 root tbf rate "$rate" burst "${BURST:-128kb}" latency 400ms
  done
  port=$((port + 1))
  ip netns exec "$b" env GLOO_SOCKET_IFNAME=eth0 "$bench" --rank 1 --world-size 2 --master 10.232.0.1:$port \
    --floats "$floats" --rounds "$rounds" > /dev/null &
  ip netns exec "$a" env GLOO_SOCKET_IFNAME=eth0 "$bench" --rank 0 --world-size 2 --master 10.232.0.1:$port \
    --floats "$floats" --rounds "$rounds" | RATE=$rate /usr/bin/python3 -c '
import json, os, sys
for line in sys.stdin:
    row = json.loads(line)
    row["rate"] = os.environ["RATE"]
    print(json.dumps(row))'
  wait
done
