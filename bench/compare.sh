#!/usr/bin/env bash
# Side by side (issue 6): the same load against several servopath binaries or settings,
# alternating round by round in one run, so that the machine's drift falls on all alike.
#
#   bench/compare.sh ./target/release/servopath "SERVOPATH_WORKERS=1 ./target/release/servopath"
#   ROUNDS=5 CONNS=64 CASE=features bench/compare.sh /tmp/servopath-old ./target/release/servopath
#
# Each argument is a command line (environment assignments, then the binary) that takes
# `--bind`. Prints, per round and server, req/s, mean, p50, p90, p99, p99 / mean, the
# server's CPU time per request, the steal time and how much of the p99 fell where the
# connections were served unevenly (bench/tail.py), then the medians per server. Uses oha
# (installed from crates.io when missing); everything stays on 127.0.0.1.
set -euo pipefail
cd "$(dirname "$0")/.."
. bench/lib.sh
[ $# -ge 1 ] || { sed -n 2,11p "$0"; exit 2; }
ROUNDS=${ROUNDS:-5}
DURATION=${DURATION:-5s}
CONNS=${CONNS:-64}
CASE=${CASE:-collineation}
BASE_PORT=${BASE_PORT:-18240}
case "$CASE" in
  collineation) path=/collineation-path; body=bench/requests/load_collineation.json ;;
  features) path=/feature-trajectories; body=bench/requests/load_features.json ;;
  validate) path=/validate; body=bench/requests/load_validate.json ;;
  *) echo "CASE is collineation, features or validate"; exit 2 ;;
esac
need_oha
OUT=$(mktemp -d)
pids=()
trap 'kill "${pids[@]}" 2>/dev/null || true' EXIT

i=0
for spec in "$@"; do
  port=$((BASE_PORT + i))
  # shellcheck disable=SC2086 # the spec is split into assignments and the binary on purpose
  env $spec --bind "127.0.0.1:$port" > "$OUT/server-$i.log" 2>&1 &
  pids+=($!)
  i=$((i + 1))
done
wait_up $(seq "$BASE_PORT" $((BASE_PORT + $# - 1)))
still_running "${pids[@]}"

for r in $(seq "$ROUNDS"); do
  for j in $(seq 0 $(($# - 1))); do
    oha_run "$OUT/$j-$r" "${pids[$j]}" "$CONNS" "$body" "http://127.0.0.1:$((BASE_PORT + j))$path"
  done
done

python3 - "$OUT" "$ROUNDS" "$@" <<'PY'
import json, os, statistics, sys
out, rounds, specs = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
tick = os.sysconf("SC_CLK_TCK")
rows = {j: [] for j in range(len(specs))}
for r in range(1, rounds + 1):
    for j in range(len(specs)):
        d = json.load(open(f"{out}/{j}-{r}.json"))
        s, l = d["summary"], d["latencyPercentiles"]
        n = sum(d["statusCodeDistribution"].values())
        cpu = int(open(f"{out}/{j}-{r}.cpu").read()) / tick / n * 1e6
        stolen, total = (int(x) for x in open(f"{out}/{j}-{r}.steal").read().split())
        uneven = float(open(f"{out}/{j}-{r}.tail").read().split()[2])
        row = (s["requestsPerSec"], s["average"] * 1e3, l["p50"] * 1e3, l["p90"] * 1e3,
               l["p99"] * 1e3, l["p99"] / s["average"], cpu,
               100 * stolen / total if total else float("nan"), uneven)
        rows[j].append(row)
        print(f"round {r}  server {j}  " + "  ".join(
            f"{k} {v:.{p}f}" for k, v, p in zip(
                ["req/s", "mean", "p50", "p90", "p99", "p99/mean", "cpu µs", "steal %",
                 "uneven %"], row,
                [0, 2, 2, 2, 2, 2, 1, 1, 0])) + f"  {d['statusCodeDistribution']}")
print()
print(f"medians of {rounds} rounds (ms; cpu = the server's CPU time per request;"
      " steal = the machine's time taken by the hypervisor; uneven = the share of the"
      " requests at or over the p99 that ended while the connections were served"
      " unevenly, bench/tail.py)")
print(f"{'server':<7} {'req/s':>7} {'mean':>6} {'p50':>6} {'p90':>6} {'p99':>6} {'p99/mean':>8} {'cpu µs':>7} {'steal %':>7} {'uneven %':>8}  command")
for j, spec in enumerate(specs):
    m = [statistics.median(c) for c in zip(*rows[j])]
    print(f"{j:<7} {m[0]:7.0f} {m[1]:6.2f} {m[2]:6.2f} {m[3]:6.2f} {m[4]:6.2f} {m[5]:8.2f} {m[6]:7.1f} {m[7]:7.1f} {m[8]:8.0f}  {spec}")
PY
