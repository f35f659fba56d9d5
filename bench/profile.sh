#!/usr/bin/env bash
# Where the time goes (issue 6: "say what dominates"): a perf profile of servopath and of
# the ceiling, each live under the 64-connection load of bench/load.sh, side by side.
#
#   bench/profile.sh                 # /collineation-path
#   CASE=features bench/profile.sh   # /feature-trajectories
#
# Builds both with line tables (into target/profile, so the release binary is left
# alone), samples each server with `perf record` while oha drives it for DURATION, and
# prints the top symbols by self time. Needs `perf` (Debian: apt-get install linux-perf)
# and the right to profile (root, or kernel.perf_event_paranoid <= 1).
set -euo pipefail
cd "$(dirname "$0")/.."
. bench/lib.sh
DURATION=${DURATION:-5}
CASE=${CASE:-collineation}
TOP=${TOP:-20}
PORT=${PORT:-18194}
case "$CASE" in
  collineation) path=/collineation-path; body=bench/requests/load_collineation.json ;;
  features) path=/feature-trajectories; body=bench/requests/load_features.json ;;
  *) echo "CASE is collineation or features"; exit 2 ;;
esac
need_oha
command -v perf >/dev/null || { echo "needs perf (apt-get install linux-perf)"; exit 1; }
CARGO_PROFILE_RELEASE_DEBUG=line-tables-only CARGO_TARGET_DIR=target/profile \
  cargo build --release --quiet --bin servopath --example ceiling
OUT=$(mktemp -d)

for who in servopath ceiling; do
  if [ "$who" = servopath ]; then
    target/profile/release/servopath --bind "127.0.0.1:$PORT" >/dev/null 2>&1 &
  else
    target/profile/release/examples/ceiling "127.0.0.1:$PORT" >/dev/null 2>&1 &
  fi
  pid=$!
  wait_up "$PORT"
  still_running "$pid"
  perf record -q -F 1999 -p "$pid" -o "$OUT/$who.data" -- sleep $((DURATION + 1)) >/dev/null 2>&1 &
  rec=$!
  sleep 0.5
  oha -z "${DURATION}s" -c 64 -m POST -H 'content-type: application/json' -D "$body" --no-tui \
    "http://127.0.0.1:$PORT$path" >/dev/null
  wait "$rec"
  kill "$pid"; wait "$pid" 2>/dev/null || true
  echo "== $who $path, 64 connections: self time by symbol"
  perf report -q -i "$OUT/$who.data" --no-children --sort dso,symbol 2>/dev/null \
    | awk -v top="$TOP" '/%/ && n++ < top {print substr($0, 1, 140)}'
  echo
done
