#!/usr/bin/env bash
# Lock waits per request under load (issue 6: "no locks on the hot path").
#
#   bench/locks.sh             # N=10000 requests of /collineation-path and /feature-trajectories
#
# An uncontended lock is one atomic instruction, inlined where it is taken, and cannot be
# counted from outside. What a lock costs is the wait when another thread holds it, and
# every such wait goes through one of a few slow paths. This script puts perf uprobes on
# them while oha sends N requests over 64 connections, and prints how many times each ran:
# - std's `Mutex::lock_contended`, `RwLock::read_contended` and `write_contended`;
# - parking_lot's `RawMutex::lock_slow` and `RawRwLock::lock_exclusive_slow` (tokio's locks);
# - glibc's `__lll_lock_wait_private` (malloc's arena locks);
# - the `futex` system call, which any blocking wait on a lock ends in.
# A control probe on zmij's number printer, placed the same way, must count about one
# call per number in the responses (3,060 for /collineation-path): if it does, the probes
# are where they should be and a zero above is a zero.
# Needs root and `perf` (Debian: apt-get install linux-perf).
set -euo pipefail
cd "$(dirname "$0")/.."
. bench/lib.sh
N=${N:-10000}
PORT=${PORT:-18194}
LIBC=$(ldconfig -p | awk '/libc.so.6 .*x86-64/ {print $NF; exit}')
need_oha
cargo build --release --quiet --bin servopath
BIN=$(readlink -f target/release/servopath)
TRACING=/sys/kernel/tracing
[ -d "$TRACING/events" ] || TRACING=/sys/kernel/debug/tracing

# A uprobe on each slow path: its file offset is its address less its segment's
# address plus the segment's offset in the file.
SYMS=$(mktemp)
nm "$BIN" > "$SYMS"
events=()
while read -r name pattern; do
  addr=$(awk -v p="$pattern" '$3 ~ p {print $1; exit}' "$SYMS")
  [ -n "$addr" ] || { echo "no symbol for $name ($pattern): not linked in, skipped"; continue; }
  offset=
  while read -r kind off va _ _ size _; do
    if [ "$kind" = LOAD ] && (( 16#$addr >= va && 16#$addr < va + size )); then
      offset=$(printf '0x%x' $(( 16#$addr - va + off ))); break
    fi
  done < <(readelf -lW "$BIN")
  echo "-:uprobes/$name" >> "$TRACING/uprobe_events" 2>/dev/null || true
  echo "p:uprobes/$name $BIN:$offset" >> "$TRACING/uprobe_events"
  events+=("uprobes:$name")
done <<'EOF'
std_mutex_contended 5Mutex14lock_contended
std_rwlock_read_contended 6RwLock14read_contended
std_rwlock_write_contended 6RwLock15write_contended
parking_lot_mutex_slow 8RawMutex9lock_slow
parking_lot_rwlock_exclusive_slow 9RawRwLock19lock_exclusive_slow
control_zmij_write_number 20write_to_zmij_buffer
EOF
perf probe -q -x "$LIBC" __lll_lock_wait_private 2>/dev/null || true
events+=(probe_libc:__lll_lock_wait_private syscalls:sys_enter_futex)

./target/release/servopath --bind "127.0.0.1:$PORT" >/dev/null 2>&1 &
SERVO=$!
cleanup() {
  kill $SERVO 2>/dev/null || true
  for e in "${events[@]}"; do
    [[ $e == uprobes:* ]] && echo "-:uprobes/${e#uprobes:}" >> "$TRACING/uprobe_events" 2>/dev/null
  done
  true
}
trap cleanup EXIT
TRIES=100 wait_up "$PORT"
still_running $SERVO

for case in collineation-path:load_collineation feature-trajectories:load_features; do
  path=/${case%%:*}; body=bench/requests/${case#*:}.json
  load=(oha -c 64 -m POST -H 'content-type: application/json' -D "$body" --no-tui "http://127.0.0.1:$PORT$path")
  "${load[@]}" -n 1000 >/dev/null # warm: every connection open, every buffer grown
  out=$(mktemp)
  perf stat -x, -e "$(IFS=,; echo "${events[*]}")" -p "$SERVO" -o "$out" -- sleep 600 2>/dev/null &
  stat=$!
  sleep 0.5
  "${load[@]}" -n "$N" >/dev/null
  pkill -P $stat -x sleep; wait $stat 2>/dev/null || true # perf stops when its command does
  echo "$path, $N requests over 64 connections:"
  awk -F, -v n="$N" '/:/ && $1 ~ /^[0-9]+$/ {printf "  %-40s %9d  (%.2f per request)\n", $3, $1, $1 / n}' "$out"
done
