#!/usr/bin/env bash
# Two servopath binaries against each other, alternating in one run: requests/s at 64
# connections on /collineation-path (JSON and CBOR answers) and /feature-trajectories
# (JSON), each server alone on CPU $SERVER_CPU, oha on $LOAD_CPUS.
#
#   git checkout OLD && cargo build --release && cp target/release/servopath /tmp/old
#   git checkout NEW && cargo build --release && cp target/release/servopath /tmp/new
#   bench/ab.sh /tmp/old /tmp/new            # ROUNDS=5 rounds of DURATION=4s per case
#
# Prints each round and the medians, NEW / OLD per case, and CBOR / JSON for each.
# Everything stays on 127.0.0.1 and stops by itself.
set -euo pipefail
cd "$(dirname "$0")/.."
. bench/lib.sh
OLD=${1:?usage: bench/ab.sh OLD-BINARY NEW-BINARY}
NEW=${2:?usage: bench/ab.sh OLD-BINARY NEW-BINARY}
ROUNDS=${ROUNDS:-5}
DURATION=${DURATION:-4s}
PORT=${PORT:-18190}
SERVER_CPU=${SERVER_CPU:-0}
LOAD_CPUS=${LOAD_CPUS:-1-$(( $(nproc) - 1 ))}
OUT=$(mktemp -d)
need_oha

cases="collineation-path:load_collineation:application/json"
cases="$cases collineation-path:load_collineation:application/cbor"
cases="$cases feature-trajectories:load_features:application/json"
for r in $(seq "$ROUNDS"); do
  for who in old new; do
    bin=$OLD; [ "$who" = new ] && bin=$NEW
    taskset -c "$SERVER_CPU" "$bin" --bind "127.0.0.1:$PORT" > "$OUT/$who.log" 2>&1 &
    pid=$!
    wait_up "$PORT"
    still_running "$pid"
    for entry in $cases; do
      IFS=: read -r path body accept <<< "$entry"
      taskset -c "$LOAD_CPUS" oha -z "$DURATION" -c 64 -m POST -H 'content-type: application/json' \
        -H "accept: $accept" -D "bench/requests/$body.json" --no-tui --output-format json \
        "http://127.0.0.1:$PORT/$path" > "$OUT/oha.json"
      rps=$(python3 -c 'import json,sys; print(round(json.load(open(sys.argv[1]))["summary"]["requestsPerSec"]))' "$OUT/oha.json")
      echo "$r $who $path $accept $rps" | tee -a "$OUT/rounds"
    done
    kill "$pid"; wait "$pid" 2>/dev/null || true
  done
done

python3 - "$OUT/rounds" <<'PY'
import collections, statistics, sys
runs = collections.defaultdict(list)
for line in open(sys.argv[1]):
    _, who, path, accept, rps = line.split()
    runs[(who, path, accept)].append(int(rps))
med = {k: statistics.median(v) for k, v in runs.items()}
for path, accept in sorted({(p, a) for _, p, a in med}):
    old, new = med[("old", path, accept)], med[("new", path, accept)]
    print(f"{path} {accept}: old {old:.0f}, new {new:.0f} req/s, new / old {new / old:.2f}")
for who in ["old", "new"]:
    c, j = med[(who, "collineation-path", "application/cbor")], med[(who, "collineation-path", "application/json")]
    print(f"{who}: /collineation-path CBOR / JSON {c / j:.2f}")
PY
