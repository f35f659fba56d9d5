#!/usr/bin/env bash
# Load test (issue 6): servopath against a serving ceiling on the same stack, in one run.
#
#   bench/load.sh                      # 3 rounds of 5 s per case (about 4 minutes)
#   DURATION=10s ROUNDS=5 bench/load.sh
#
# Builds the release binary and the `ceiling` example, starts both on loopback, drives
# each endpoint with real requests (bench/requests/load_*.json) at 1 and 64 connections
# with oha (installed from crates.io when missing), and prints requests/s, mean, p50, p99,
# the server's CPU time per request (user + system, from /proc: steadier than req/s),
# the share of the machine's time the hypervisor stole during each run (from /proc/stat:
# what makes req/s and p99 drift), how much of the p99 fell in moments when the
# connections were served unevenly (bench/tail.py), peak RSS and the ratio servopath /
# ceiling. Everything stays on 127.0.0.1 and stops by itself.
#
# A third server, `prerendered` (examples/prerendered.rs), is the ceiling without its
# serialization: it parses each request as the ceiling does and answers a body rendered
# once at startup. Its rows show what the rest of the stack can serve once the JSON is
# written: the difference to the ceiling is what writing it costs.
set -euo pipefail
cd "$(dirname "$0")/.."
. bench/lib.sh
DURATION=${DURATION:-5s}
ROUNDS=${ROUNDS:-3}
PORT=${PORT:-18181}
CEILING_PORT=${CEILING_PORT:-18182}
PRERENDERED_PORT=${PRERENDERED_PORT:-18183}
OUT=$(mktemp -d)

need_oha
cargo build --release --quiet --bin servopath --example ceiling --example prerendered

# The defaults (log level info, concurrency limit 256 > 64 connections), as deployed.
./target/release/servopath --bind "127.0.0.1:$PORT" > "$OUT/servopath.log" 2>&1 &
SERVO=$!
./target/release/examples/ceiling "127.0.0.1:$CEILING_PORT" > "$OUT/ceiling.log" 2>&1 &
CEIL=$!
./target/release/examples/prerendered "127.0.0.1:$PRERENDERED_PORT" > "$OUT/prerendered.log" 2>&1 &
PRE=$!
trap 'kill $SERVO $CEIL $PRE 2>/dev/null || true' EXIT
wait_up "$PORT" "$CEILING_PORT" "$PRERENDERED_PORT"
still_running $SERVO $CEIL $PRE

# The ceiling must answer a response of the same shape and size: show both sizes.
size() { # port path body
  curl -s -o /dev/null -w '%{size_download}' -X POST -H 'content-type: application/json' \
    --data-binary "@$3" "http://127.0.0.1:$1$2"
}
for case in collineation-path:load_collineation feature-trajectories:load_features; do
  path=/${case%%:*}; body=bench/requests/${case#*:}.json
  a=$(size "$PORT" "$path" "$body"); b=$(size "$CEILING_PORT" "$path" "$body")
  c=$(size "$PRERENDERED_PORT" "$path" "$body")
  echo "response size $path: servopath $a B, ceiling $b B ($(python3 -c "print(f'{$b/$a:.3f}')") of it), prerendered $c B"
done

run() { # name port path body connections round
  local pid=$SERVO
  [ "$2" = "$CEILING_PORT" ] && pid=$CEIL
  [ "$2" = "$PRERENDERED_PORT" ] && pid=$PRE
  oha_run "$OUT/$1-$5-$6" "$pid" "$5" "$4" "http://127.0.0.1:$2$3"
}

# The machine's speed drifts over a minute; servopath and the ceiling alternate, ROUNDS
# times each, and the report takes the median of each figure and the ratio of medians.
for c in 1 64; do
  for r in $(seq "$ROUNDS"); do
    run servopath-collineation "$PORT" /collineation-path bench/requests/load_collineation.json "$c" "$r"
    run ceiling-collineation "$CEILING_PORT" /collineation-path bench/requests/load_collineation.json "$c" "$r"
    run prerendered-collineation "$PRERENDERED_PORT" /collineation-path bench/requests/load_collineation.json "$c" "$r"
    run servopath-features "$PORT" /feature-trajectories bench/requests/load_features.json "$c" "$r"
    run ceiling-features "$CEILING_PORT" /feature-trajectories bench/requests/load_features.json "$c" "$r"
    run prerendered-features "$PRERENDERED_PORT" /feature-trajectories bench/requests/load_features.json "$c" "$r"
    run servopath-validate "$PORT" /validate bench/requests/load_validate.json "$c" "$r"
  done
done

rss() { awk '/VmHWM/ {printf "%.1f", $2/1024}' "/proc/$1/status"; }
echo
echo "peak RSS: servopath $(rss $SERVO) MiB, ceiling $(rss $CEIL) MiB, prerendered $(rss $PRE) MiB"
python3 - "$OUT" "$ROUNDS" "$(getconf CLK_TCK)" <<'PY'
import glob, json, os, statistics, sys
out, rounds, tick = sys.argv[1], int(sys.argv[2]), 1e6 / int(sys.argv[3])
def load(name):
    """Medians over the rounds: requests/s, mean, p50 and p99 latency (ms), the server's
    CPU time per request (µs, user + system), the share of the machine's time stolen by
    the hypervisor during the run (%), the share (%) of the requests at or over the p99
    that ended while the connections were served unevenly (bench/tail.py), and the status
    codes seen."""
    rps, mean, p50, p99, cpu, steal, uneven, codes = [], [], [], [], [], [], [], {}
    for path in sorted(glob.glob(os.path.join(out, name + "-*.json"))):
        with open(path) as f:
            d = json.load(f)
        lat = d.get("latencyPercentiles", {})
        rps.append(d["summary"]["requestsPerSec"])
        mean.append(d["summary"].get("average", float("nan")) * 1e3)
        p50.append(lat.get("p50", float("nan")) * 1e3)
        p99.append(lat.get("p99", float("nan")) * 1e3)
        n = sum(d.get("statusCodeDistribution", {}).values())
        with open(path[: -len(".json")] + ".cpu") as f:
            cpu.append(int(f.read()) * tick / n if n else float("nan"))
        with open(path[: -len(".json")] + ".steal") as f:
            stolen, total = (int(x) for x in f.read().split())
            steal.append(100 * stolen / total if total else float("nan"))
        with open(path[: -len(".json")] + ".tail") as f:
            uneven.append(float(f.read().split()[2]))
        for k, v in d.get("statusCodeDistribution", {}).items():
            codes[k] = codes.get(k, 0) + v
    med = statistics.median
    return med(rps), med(mean), med(p50), med(p99), med(cpu), med(steal), med(uneven), codes
print(f"medians of {rounds} rounds; cpu = the server's CPU time per request;"
      " steal = the machine's time taken by the hypervisor; uneven = the share of the"
      " requests at or over the p99 that ended while the connections were served unevenly"
      " (bench/tail.py)")
print(f"{'case':<34}{'conns':>6}{'req/s':>9}{'mean ms':>9}{'p50 ms':>9}{'p99 ms':>9}{'cpu µs':>9}"
      f"{'steal %':>9}{'uneven %':>9}  status codes")
for c in (1, 64):
    for case in ("collineation", "features", "validate"):
        for who in ("servopath", "ceiling", "prerendered"):
            name = f"{who}-{case}-{c}"
            if not glob.glob(os.path.join(out, name + "-*.json")):
                continue
            rps, mean, p50, p99, cpu, steal, uneven, codes = load(name)
            uneven = f"{uneven:>9.0f}" if c > 1 else f"{'-':>9}"
            print(f"{who + ' /' + case:<34}{c:>6}{rps:>9.0f}{mean:>9.3f}{p50:>9.3f}{p99:>9.3f}"
                  f"{cpu:>9.1f}{steal:>9.1f}{uneven}  {codes}")
        if glob.glob(os.path.join(out, f"ceiling-{case}-{c}-*.json")):
            a, b = load(f"servopath-{case}-{c}"), load(f"ceiling-{case}-{c}")
            print(f"{'  ratio servopath / ceiling':<34}{c:>6}{a[0] / b[0]:>9.2f}"
                  f"{'':>27}{b[4] / a[4]:>9.2f}  (cpu: ceiling / servopath)")
        if glob.glob(os.path.join(out, f"prerendered-{case}-{c}-*.json")):
            b, p = load(f"ceiling-{case}-{c}"), load(f"prerendered-{case}-{c}")
            print(f"{'  ratio prerendered / ceiling':<34}{c:>6}{p[0] / b[0]:>9.2f}"
                  f"{'':>27}{b[4] / p[4]:>9.2f}  (cpu: ceiling / prerendered)")
PY
