# Helpers shared by the bench scripts; each sources this after `cd` to the repository.
# (Not a script of its own.)

# oha, from crates.io when it is missing. Pinned: the newest release's locked
# dependencies include one that is no longer in the registry.
OHA_VERSION=1.14.0
need_oha() { command -v oha >/dev/null || cargo install oha --version "$OHA_VERSION" --locked; }

# A process's CPU time, user + system, in clock ticks (`getconf CLK_TCK` a second).
cpu_ticks() { awk '{print $14 + $15}' "/proc/$1/stat"; }

# Wait until every port given accepts HTTP on 127.0.0.1 (any status), at most TRIES × 0.1 s
# each (TRIES=50 by default).
wait_up() {
  local port
  for port in "$@"; do
    for _ in $(seq "${TRIES:-50}"); do
      curl -s -o /dev/null "http://127.0.0.1:$port/" && break
      sleep 0.1
    done
  done
}

# Stop the script when a server it started has exited: then what answers on its port is
# some other process (or nothing), and the figures would not be the server's.
still_running() {
  local pid
  for pid in "$@"; do
    kill -0 "$pid" 2>/dev/null || {
      echo "$(basename "$0"): the server with pid $pid has exited (is its port in use?)" >&2
      exit 1
    }
  done
}
