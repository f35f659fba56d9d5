#!/usr/bin/env bash
# Heap allocations per request (issue 6: "no per-request allocation beyond the response").
#
#   bench/allocs.sh            # servopath and the ceiling, /collineation-path and /feature-trajectories
#   SERVOPATH=/tmp/servopath-old bench/allocs.sh   # another servopath binary against the same ceiling
#
# Counts calls of glibc's malloc/realloc/calloc in the server process with perf uprobes
# while oha sends N, then 3N requests over 4 kept-alive connections; the difference is
# what the 2N requests cost, without connection setup or periodic work. Needs root and
# `perf` (Debian: apt-get install linux-perf).
set -euo pipefail
cd "$(dirname "$0")/.."
. bench/lib.sh
N=${N:-2000}
PORT=${PORT:-18191}
CEILING_PORT=${CEILING_PORT:-18192}
LIBC=$(ldconfig -p | awk '/libc.so.6 .*x86-64/ {print $NF; exit}')
need_oha
cargo build --release --quiet --bin servopath --example ceiling
for f in malloc realloc calloc; do perf probe -q -x "$LIBC" "$f" 2>/dev/null || true; done

${SERVOPATH:-./target/release/servopath} --bind "127.0.0.1:$PORT" >/dev/null 2>&1 &
SERVO=$!
./target/release/examples/ceiling "127.0.0.1:$CEILING_PORT" >/dev/null 2>&1 &
CEIL=$!
trap 'kill $SERVO $CEIL 2>/dev/null || true' EXIT
wait_up "$PORT" "$CEILING_PORT"
still_running $SERVO $CEIL

window() { # pid port path body requests -> "malloc realloc calloc" counted while they are served
  local out stat
  out=$(mktemp)
  perf stat -x, -e probe_libc:malloc,probe_libc:realloc,probe_libc:calloc -p "$1" -o "$out" &
  stat=$!
  sleep 0.5
  oha -n "$5" -c 4 -m POST -H 'content-type: application/json' -D "$4" --no-tui \
    "http://127.0.0.1:$2$3" >/dev/null
  kill -INT $stat
  wait $stat || true
  awk -F, '/probe_libc/ {split($3, e, ":"); c[e[2]] = $1}
     END {print c["malloc"] + 0, c["realloc"] + 0, c["calloc"] + 0}' "$out"
  rm -f "$out"
}
count() { # who pid port path body
  # Two windows, N and 3N requests: the difference over 2N is what each request costs,
  # without what a window costs whatever it serves (the 4 connections' setup, about 50
  # allocations).
  local one three
  one=$(window "$2" "$3" "$4" "$5" "$N")
  three=$(window "$2" "$3" "$4" "$5" $((3 * N)))
  echo "$one $three" | awk -v n="$N" -v who="$1" -v path="$4" \
    '{printf "%-10s %-22s malloc %6.2f  realloc %5.2f  calloc %5.2f  per request  (in %d requests: %d + %d + %d)\n",
      who, path, per($4 - $1), per($5 - $2), per($6 - $3), n, $1, $2, $3}
     function per(d) { return d < 0 && d > -n / 100 ? 0 : d / (2 * n) }'
}
for case in collineation-path:load_collineation feature-trajectories:load_features; do
  path=/${case%%:*}; body=bench/requests/${case#*:}.json
  count servopath $SERVO "$PORT" "$path" "$body"
  count ceiling $CEIL "$CEILING_PORT" "$path" "$body"
done
