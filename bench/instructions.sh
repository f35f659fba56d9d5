#!/usr/bin/env bash
# Instructions per request, servopath against the ceiling: a measure that,
# unlike requests/s on a shared 2-core machine, reads the same on every run.
#
#   bench/instructions.sh        # N=500 requests per case, one connection
#
# Runs each server under valgrind's callgrind, warms it up, zeroes the counters, sends N
# requests with oha over one kept-alive connection, and dumps the count: user-space
# instructions of the whole server (HTTP, middleware, parsing, geometry, JSON) per
# request. The kernel's share (socket copies) is not counted. Needs valgrind (Debian).
set -euo pipefail
cd "$(dirname "$0")/.."
. bench/lib.sh
N=${N:-500}
PORT=${PORT:-18193}
OUT=$(mktemp -d)
need_oha
command -v valgrind >/dev/null || { echo "needs valgrind (apt-get install valgrind)"; exit 1; }
cargo build --release --quiet --bin servopath --example ceiling

count() { # who path body -> instructions per request
  local who=$1 path=$2 body=$3 bin pid
  if [ "$who" = servopath ]; then bin=(./target/release/servopath --bind "127.0.0.1:$PORT"); else bin=(./target/release/examples/ceiling "127.0.0.1:$PORT"); fi
  valgrind --tool=callgrind --callgrind-out-file="$OUT/$who.%p" "${bin[@]}" >/dev/null 2>&1 &
  pid=$!
  TRIES=200 wait_up "$PORT"
  still_running "$pid"
  local load=(oha -c 1 -m POST -H 'content-type: application/json' -D "$body" --no-tui "http://127.0.0.1:$PORT$path")
  "${load[@]}" -n 50 >/dev/null
  callgrind_control -z "$pid" >/dev/null 2>&1
  "${load[@]}" -n "$N" >/dev/null
  callgrind_control -d "$pid" >/dev/null 2>&1
  kill "$pid"; wait "$pid" 2>/dev/null || true
  awk -v n="$N" '/^summary:/ {s = $2} END {printf "%.0f", s / n}' "$OUT/$who.$pid".1
}
printf '%-22s %14s %14s %7s\n' endpoint servopath ceiling ratio
for case in collineation-path:load_collineation feature-trajectories:load_features; do
  path=/${case%%:*}; body=bench/requests/${case#*:}.json
  a=$(count servopath "$path" "$body"); b=$(count ceiling "$path" "$body")
  printf '%-22s %14s %14s %7.2f   (instructions per request; ratio = ceiling / servopath)\n' "$path" "$a" "$b" "$(python3 -c "print($b/$a)")"
done
