#!/usr/bin/env bash
# User-space instructions per /feature-trajectories request of two servopath binaries on
# the requests `bench/sift.py --dump DIR` wrote: a count that, unlike time on a shared
# 2-core machine, reads the same on every run. Each binary runs under callgrind, is
# warmed up with one request, its counters zeroed, then sent every request of the row.
#
#   bench/sift_instructions.sh OLD_BIN NEW_BIN 'DIR/one-*[0-9].json'
#
# Needs valgrind and curl.
set -euo pipefail
PORT=${PORT:-18350}
OUT=$(mktemp -d)
i=0
for bin in "$1" "$2"; do
  # Numbered: two binaries of one name (two target directories) must not share a file.
  i=$((i + 1))
  name="$i-$(basename "$bin")"
  valgrind --tool=callgrind --callgrind-out-file="$OUT/$name.%p" "$bin" --bind "127.0.0.1:$PORT" >/dev/null 2>&1 &
  pid=$!
  for _ in $(seq 100); do curl -sf -o /dev/null "http://127.0.0.1:$PORT/healthz" && break; sleep 0.3; done
  post() { curl -s -o /dev/null -XPOST -H 'content-type: application/json' --data @"$1" "http://127.0.0.1:$PORT/feature-trajectories"; }
  files=($3)
  post "${files[0]}"
  callgrind_control -z "$pid" >/dev/null 2>&1
  for f in "${files[@]}"; do post "$f"; done
  callgrind_control -d "$pid" >/dev/null 2>&1
  sleep 1
  total=$(for f in "$OUT/$name".*; do callgrind_annotate "$f" 2>/dev/null | grep -m1 "PROGRAM TOTALS" | awk '{gsub(",", "", $1); print $1}'; done | sort -n | tail -1)
  python3 -c "print(f'$name: {$total / ${#files[@]} / 1e6:.2f} M instructions/request (${#files[@]} requests)')"
  kill "$pid"; wait "$pid" 2>/dev/null || true
done
rm -rf "$OUT"
