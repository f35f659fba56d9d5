#!/usr/bin/env bash
# Heap allocations per request (issue 6: "no per-request allocation beyond the response").
#
#   bench/allocs.sh            # servopath and the ceiling, /collineation-path and /feature-trajectories
#
# Counts calls of glibc's malloc/realloc/calloc in the server process with perf uprobes
# while oha sends N requests over 4 kept-alive connections (so connection setup is
# amortised away). Needs root and `perf` (Debian: apt-get install linux-perf).
set -euo pipefail
cd "$(dirname "$0")/.."
N=${N:-2000}
PORT=${PORT:-18191}
CEILING_PORT=${CEILING_PORT:-18192}
LIBC=$(ldconfig -p | awk '/libc.so.6 .*x86-64/ {print $NF; exit}')
command -v oha >/dev/null || cargo install oha --locked
cargo build --release --quiet --bin servopath --example ceiling
for f in malloc realloc calloc; do perf probe -q -x "$LIBC" "$f" 2>/dev/null || true; done

./target/release/servopath --bind "127.0.0.1:$PORT" >/dev/null 2>&1 &
SERVO=$!
./target/release/examples/ceiling "127.0.0.1:$CEILING_PORT" >/dev/null 2>&1 &
CEIL=$!
trap 'kill $SERVO $CEIL 2>/dev/null || true' EXIT
sleep 0.5

count() { # who pid port path body
  local out
  out=$(mktemp)
  perf stat -x, -e probe_libc:malloc,probe_libc:realloc,probe_libc:calloc -p "$2" -o "$out" -- sleep 5 &
  local stat=$!
  sleep 0.5
  oha -n "$N" -c 4 -m POST -H 'content-type: application/json' -D "$5" --no-tui \
    "http://127.0.0.1:$3$4" >/dev/null
  wait $stat
  awk -F, -v n="$N" -v who="$1" -v path="$4" \
    '/probe_libc/ {split($3, e, ":"); c[e[2]] = $1 / n}
     END {printf "%-10s %-22s malloc %6.1f  realloc %5.1f  calloc %4.1f  per request\n", who, path, c["malloc"], c["realloc"], c["calloc"]}' "$out"
}
for case in collineation-path:load_collineation feature-trajectories:load_features; do
  path=/${case%%:*}; body=bench/requests/${case#*:}.json
  count servopath $SERVO "$PORT" "$path" "$body"
  count ceiling $CEIL "$CEILING_PORT" "$path" "$body"
done
