#!/usr/bin/env bash
# Does a large request hold up the small ones beside it? (issue 6: latency under load.)
#
#   bench/isolation.sh                                  # the release binary
#   SERVOPATH=/tmp/servopath-old bench/isolation.sh     # another one
#
# Starts servopath with one connection worker, so that every connection shares it, and
# for DURATION sends large /feature-trajectories requests one after another on one
# connection (50 points × 10,000 samples: a 40 MB answer) while oha sends the load test's
# small /collineation-path requests over 4 other connections. Prints the small requests'
# p50, p99 and slowest latency, and how many large ones were answered. A large request
# computed or written on the worker shows as small requests as slow as it.
set -euo pipefail
cd "$(dirname "$0")/.."
. bench/lib.sh
DURATION=${DURATION:-5}
PORT=${PORT:-18202}
need_oha
cargo build --release --quiet --bin servopath
OUT=$(mktemp -d)
python3 - "$OUT/large.json" <<'PY'
import json, sys
body = json.load(open("bench/requests/load_features.json"))
body["samples"] = 10_000
json.dump(body, open(sys.argv[1], "w"))
PY
${SERVOPATH:-./target/release/servopath} --bind "127.0.0.1:$PORT" --workers 1 >/dev/null 2>&1 &
SERVO=$!
trap 'kill $SERVO 2>/dev/null || true' EXIT
wait_up "$PORT"
still_running $SERVO

read -r steal0 total0 < <(machine_ticks)
end=$(( $(date +%s) + DURATION + 1 ))
(
  while [ "$(date +%s)" -lt "$end" ]; do
    curl -s -o /dev/null -w '%{http_code} %{size_download} %{time_total}\n' -X POST \
      -H 'content-type: application/json' --data-binary "@$OUT/large.json" \
      "http://127.0.0.1:$PORT/feature-trajectories"
  done
) > "$OUT/large.txt" &
LARGE=$!
sleep 0.2
oha -z "${DURATION}s" -c 4 -m POST -H 'content-type: application/json' \
  -D bench/requests/load_collineation.json --no-tui --output-format json \
  "http://127.0.0.1:$PORT/collineation-path" > "$OUT/small.json"
wait $LARGE
read -r steal1 total1 < <(machine_ticks)
python3 - "$OUT" $((steal1 - steal0)) $((total1 - total0)) <<'PY'
import json, statistics, sys
out, stolen, total = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
d = json.load(open(f"{out}/small.json"))
p, s = d["latencyPercentiles"], d["summary"]
large = [l.split() for l in open(f"{out}/large.txt") if l.strip()]
ok = [float(t) for code, size, t in large if code == "200"]
print(f"small /collineation-path, 4 connections: {sum(d['statusCodeDistribution'].values())} answered "
      f"{d['statusCodeDistribution']}, p50 {p['p50'] * 1e3:.2f} ms, p99 {p['p99'] * 1e3:.2f} ms, "
      f"slowest {s['slowest'] * 1e3:.1f} ms")
print(f"large /feature-trajectories, 1 connection: {len(ok)} of {len(large)} answered 200, "
      f"{int(large[0][1]) / 1e6:.1f} MB each, median {statistics.median(ok) * 1e3:.0f} ms" if ok else
      f"large: none answered 200: {large[:3]}")
print(f"steal {100 * stolen / total if total else float('nan'):.1f} % of the machine's time")
PY
