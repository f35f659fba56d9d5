#!/usr/bin/env bash
# CPU per request of the requests a small body can make expensive, measured on the
# server's own clock (its CPU ticks before and after, /proc/PID/stat), in one run:
#   - `uncertainty: true` on 40 noisy points with 4 mismatches (8n = 320 replans);
#   - the same with `robust: {}` (the noise model and MSAC once, the replans holding
#     their inliers; before, every replan ran both again).
#
#   bench/cost.sh                 # 3 alternating rounds of 10 requests per case
#   ROUNDS=5 REQUESTS=20 bench/cost.sh
#
# The server runs alone on CPU $SERVER_CPU, curl on the others. Prints the median CPU
# seconds per request of each case and their ratio. Stays on 127.0.0.1, stops by itself.
set -euo pipefail
cd "$(dirname "$0")/.."
. bench/lib.sh
ROUNDS=${ROUNDS:-3}
REQUESTS=${REQUESTS:-10}
PORT=${PORT:-18183}
SERVER_CPU=${SERVER_CPU:-0}
LOAD_CPUS=${LOAD_CPUS:-1-$(( $(nproc) - 1 ))}
OUT=$(mktemp -d)

cargo build --release --quiet --bin servopath
taskset -c "$SERVER_CPU" ./target/release/servopath --bind "127.0.0.1:$PORT" > "$OUT/servopath.log" 2>&1 &
SERVO=$!
trap 'kill $SERVO 2>/dev/null || true' EXIT
wait_up "$PORT"
still_running $SERVO

# 40 points of a non-planar target seen from two poses, 0.5 px of noise, 4 mismatches.
python3 - "$OUT" <<'PY'
import json, math, random, sys
out = sys.argv[1]
rng = random.Random(40)
K = [[800.0, 0.0, 320.0], [0.0, 800.0, 240.0], [0.0, 0.0, 1.0]]
def rot(r):
    th = math.sqrt(sum(c * c for c in r)); x, y, z = (c / th for c in r)
    c, s, C = math.cos(th), math.sin(th), 1 - math.cos(th)
    return [[c + x*x*C, x*y*C - z*s, x*z*C + y*s], [y*x*C + z*s, c + y*y*C, y*z*C - x*s],
            [z*x*C - y*s, z*y*C + x*s, c + z*z*C]]
R, t = rot((0.05, -0.1, 0.08)), (0.1, 0.05, 0.02)
def project(p):
    return [800.0 * p[0] / p[2] + 320.0, 800.0 * p[1] / p[2] + 240.0]
points = []
for j in range(40):
    x = (rng.uniform(-0.5, 0.5), rng.uniform(-0.4, 0.4), 2.0 + rng.uniform(0.0, 1.0))
    y = tuple(sum(R[i][k] * x[k] for k in range(3)) + t[i] for i in range(3))
    d, i0 = project(x), project(y)
    i0 = [i0[0] + rng.gauss(0, 0.5) + (40.0 if j % 10 == 3 else 0.0), i0[1] + rng.gauss(0, 0.5)]
    d = [d[0] + rng.gauss(0, 0.5), d[1] + rng.gauss(0, 0.5)]
    points.append({"initial": i0, "desired": d})
base = {"points": points, "k": K, "samples": 11, "uncertainty": True}
json.dump(base, open(f"{out}/uncertainty.json", "w"))
json.dump(dict(base, robust={}), open(f"{out}/robust_uncertainty.json", "w"))
PY

for case in uncertainty robust_uncertainty; do
  code=$(curl -s -o /dev/null -w '%{http_code}' -X POST -H 'content-type: application/json' \
    --data-binary "@$OUT/$case.json" "http://127.0.0.1:$PORT/feature-trajectories")
  [ "$code" = 200 ] || { echo "$case: HTTP $code" >&2; exit 1; }
done

hz=$(getconf CLK_TCK)
for r in $(seq "$ROUNDS"); do
  for case in uncertainty robust_uncertainty; do
    still_running $SERVO
    before=$(cpu_ticks $SERVO)
    for _ in $(seq "$REQUESTS"); do
      taskset -c "$LOAD_CPUS" curl -s -o /dev/null -X POST -H 'content-type: application/json' \
        --data-binary "@$OUT/$case.json" "http://127.0.0.1:$PORT/feature-trajectories"
    done
    echo "$(( $(cpu_ticks $SERVO) - before ))" >> "$OUT/$case.ticks"
  done
done

python3 - "$OUT" "$REQUESTS" "$hz" <<'PY'
import statistics, sys
out, n, hz = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
med = {}
for case in ["uncertainty", "robust_uncertainty"]:
    ticks = [int(l) for l in open(f"{out}/{case}.ticks")]
    med[case] = statistics.median(ticks) / hz / n
    print(f"{case:20s} CPU s/request, median of {len(ticks)} rounds: {med[case]:.4f}")
print(f"robust + uncertainty / uncertainty alone: {med['robust_uncertainty'] / med['uncertainty']:.2f}")
PY
