#!/usr/bin/env bash
# Load test: servopath against its serving ceiling (bench/ceiling.rs: the same stack and
# layers, JSON answers of the same shape and size, no geometry), in one run.
#
#   bench/load.sh                       # 3 alternating rounds of 5 s per figure
#   DURATION=10s ROUNDS=5 bench/load.sh
#
# Each server runs alone on CPU $SERVER_CPU (as the deployment's `cpu: "1"`), oha on
# the other CPUs ($LOAD_CPUS). For each endpoint and server it measures, round after
# round, alternating the servers:
#   - requests/s at 64 connections (saturated);
#   - p50 at one connection;
#   - p99 at a fixed offered rate below saturation (oha -q with latency correction):
#     $RATE_COLLINEATION req/s on /collineation-path, $RATE_FEATURES on
#     /feature-trajectories;
#   - servopath's requests/s at 64 connections answering CBOR (Accept: application/cbor);
# and prints the medians, the server's CPU time per request, peak RSS, and the ratios
# servopath / ceiling against the targets (≥ 0.85 of the requests/s, ≤ 1.5 × the p99,
# ≤ 1.2 × the p50) and CBOR / JSON (≥ 3 × the requests/s). /validate has no ceiling and
# gets its own rows. Everything stays on 127.0.0.1 and stops by itself.
set -euo pipefail
cd "$(dirname "$0")/.."
. bench/lib.sh
DURATION=${DURATION:-5s}
ROUNDS=${ROUNDS:-3}
PORT=${PORT:-18181}
CEILING_PORT=${CEILING_PORT:-18182}
SERVER_CPU=${SERVER_CPU:-0}
LOAD_CPUS=${LOAD_CPUS:-1-$(( $(nproc) - 1 ))}
RATE_COLLINEATION=${RATE_COLLINEATION:-3000}
RATE_FEATURES=${RATE_FEATURES:-300}
OUT=$(mktemp -d)

need_oha
cargo build --release --quiet --bin servopath --example ceiling

# The defaults (log level info, concurrency limit 256 > 64 connections), as deployed.
taskset -c "$SERVER_CPU" ./target/release/servopath --bind "127.0.0.1:$PORT" > "$OUT/servopath.log" 2>&1 &
SERVO=$!
taskset -c "$SERVER_CPU" ./target/release/examples/ceiling "127.0.0.1:$CEILING_PORT" > "$OUT/ceiling.log" 2>&1 &
CEIL=$!
trap 'kill $SERVO $CEIL 2>/dev/null || true' EXIT
wait_up "$PORT" "$CEILING_PORT"
still_running $SERVO $CEIL

# The ceiling must answer a response of the same shape and size: show both sizes.
size() { # port path body
  curl -s -o /dev/null -w '%{size_download}' -X POST -H 'content-type: application/json' \
    --data-binary "@$3" "http://127.0.0.1:$1$2"
}
for case in collineation-path:load_collineation feature-trajectories:load_features; do
  path=/${case%%:*}; body=bench/requests/${case#*:}.json
  a=$(size "$PORT" "$path" "$body"); b=$(size "$CEILING_PORT" "$path" "$body")
  echo "response size $path: servopath $a B, ceiling $b B"
done

# One oha run: PREFIX.json (oha's report) and PREFIX.cpu (the server's CPU ticks).
run() { # prefix pid url body oha-options...
  local prefix=$1 pid=$2 url=$3 body=$4 before
  shift 4
  still_running "$pid"
  before=$(cpu_ticks "$pid")
  taskset -c "$LOAD_CPUS" oha -z "$DURATION" -m POST -H 'content-type: application/json' \
    -D "$body" --no-tui --output-format json "$@" "$url" > "$prefix.json" 2> "$prefix.stderr"
  echo $(( $(cpu_ticks "$pid") - before )) > "$prefix.cpu"
}

cases="collineation:/collineation-path:load_collineation:$RATE_COLLINEATION"
cases="$cases features:/feature-trajectories:load_features:$RATE_FEATURES"
for r in $(seq "$ROUNDS"); do
  for entry in $cases; do
    IFS=: read -r case path body rate <<< "$entry"
    body=bench/requests/$body.json
    for who in servopath ceiling; do
      if [ "$who" = servopath ]; then pid=$SERVO; port=$PORT; else pid=$CEIL; port=$CEILING_PORT; fi
      url="http://127.0.0.1:$port$path"
      run "$OUT/$who-$case-saturated-$r" "$pid" "$url" "$body" -c 64
      run "$OUT/$who-$case-single-$r" "$pid" "$url" "$body" -c 1
      run "$OUT/$who-$case-rate-$r" "$pid" "$url" "$body" -c 64 -q "$rate" --latency-correction
    done
    run "$OUT/servopath-$case-cbor-$r" "$SERVO" "http://127.0.0.1:$PORT$path" "$body" -c 64 \
      -H 'accept: application/cbor'
  done
  url="http://127.0.0.1:$PORT/validate"
  run "$OUT/servopath-validate-saturated-$r" "$SERVO" "$url" bench/requests/load_validate.json -c 64
  run "$OUT/servopath-validate-single-$r" "$SERVO" "$url" bench/requests/load_validate.json -c 1
done

rss() { awk '/VmHWM/ {printf "%.1f", $2/1024}' "/proc/$1/status"; }
echo
echo "peak RSS: servopath $(rss $SERVO) MiB, ceiling $(rss $CEIL) MiB"
python3 - "$OUT" "$(getconf CLK_TCK)" "$RATE_COLLINEATION" "$RATE_FEATURES" <<'PY'
import glob, json, os, statistics, sys
out, tick = sys.argv[1], 1e6 / int(sys.argv[2])
rates = {"collineation": int(sys.argv[3]), "features": int(sys.argv[4])}
med = statistics.median

def runs(name):
    """Every round's report of one server, case and kind of run, with the server's CPU
    time per request (µs)."""
    found = []
    for path in sorted(glob.glob(os.path.join(out, name + "-*.json"))):
        with open(path) as f:
            d = json.load(f)
        n = sum(d.get("statusCodeDistribution", {}).values())
        with open(path[: -len(".json")] + ".cpu") as f:
            cpu = int(f.read()) * tick / n if n else float("nan")
        found.append((d, cpu))
    return found

def figure(name, key):
    got = runs(name)
    if not got:
        return None
    pick = {
        "rps": lambda d: d["summary"]["requestsPerSec"],
        "p50": lambda d: d["latencyPercentiles"]["p50"] * 1e3,
        "p99": lambda d: d["latencyPercentiles"]["p99"] * 1e3,
        "codes": lambda d: d.get("statusCodeDistribution", {}),
    }[key]
    if key == "codes":
        codes = {}
        for d, _ in got:
            for k, v in pick(d).items():
                codes[k] = codes.get(k, 0) + v
        return codes
    return med(pick(d) for d, _ in got)

def cpu(name):
    return med(c for _, c in runs(name))

print(f"medians of the rounds; cpu = the server's CPU time per request (user + system)")
print(f"{'case':<26}{'req/s @64':>11}{'p50 ms @1':>11}{'p99 ms @rate':>14}{'cpu µs':>9}  status codes")
for case in ("collineation", "features", "validate"):
    for who in ("servopath", "ceiling"):
        base = f"{who}-{case}"
        rps = figure(f"{base}-saturated", "rps")
        if rps is None:
            continue
        p50 = figure(f"{base}-single", "p50")
        p99 = figure(f"{base}-rate", "p99")
        p99 = f"{p99:>14.3f}" if p99 is not None else f"{'-':>14}"
        codes = figure(f"{base}-saturated", "codes")
        print(f"{who + ' /' + case:<26}{rps:>11.0f}{p50:>11.3f}{p99}"
              f"{cpu(base + '-saturated'):>9.1f}  {codes}")
    if case in rates:
        s, c = f"servopath-{case}", f"ceiling-{case}"
        rps = figure(f"{s}-saturated", "rps") / figure(f"{c}-saturated", "rps")
        p50 = figure(f"{s}-single", "p50") / figure(f"{c}-single", "p50")
        p99 = figure(f"{s}-rate", "p99") / figure(f"{c}-rate", "p99")
        ok = lambda good: "ok" if good else "MISSED"
        print(f"  servopath / ceiling: req/s {rps:.2f} (≥ 0.85 {ok(rps >= 0.85)}), "
              f"p50 {p50:.2f} (≤ 1.2 {ok(p50 <= 1.2)}), "
              f"p99 at {rates[case]} req/s {p99:.2f} (≤ 1.5 {ok(p99 <= 1.5)})")
        cbor = figure(f"{s}-cbor", "rps") / figure(f"{s}-saturated", "rps")
        print(f"  servopath CBOR / JSON: req/s {cbor:.2f} (≥ 3 {ok(cbor >= 3)}), "
              f"{figure(f'{s}-cbor', 'rps'):.0f} req/s, "
              f"cpu {cpu(s + '-cbor'):.1f} µs")
        saturated = figure(f"{c}-saturated", "rps")
        if rates[case] > 0.8 * saturated:
            print(f"  note: {rates[case]} req/s offered is over 0.8 × the ceiling's saturated "
                  f"{saturated:.0f} req/s: the p99 there measures the queue")
PY
