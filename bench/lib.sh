# Helpers shared by the bench scripts; each sources this after `cd` to the repository.
# (Not a script of its own.)

# oha, from crates.io when it is missing.
need_oha() { command -v oha >/dev/null || cargo install oha --locked; }

# A process's CPU time, user + system, in clock ticks (`getconf CLK_TCK` a second).
cpu_ticks() { awk '{print $14 + $15}' "/proc/$1/stat"; }

# The machine's own counters (first line of /proc/stat): "steal total", in clock ticks.
# Steal is the time the hypervisor ran something else while this machine had work.
machine_ticks() { awk '/^cpu / {print $9, $2 + $3 + $4 + $5 + $6 + $7 + $8 + $9}' /proc/stat; }

# One oha run of DURATION with CONNECTIONS posting BODY (a file) to URL, and what the
# server PID and the machine did meanwhile: PREFIX.json (oha's report), PREFIX.cpu (the
# server's CPU ticks), PREFIX.steal ("stolen total", the machine's ticks), PREFIX.tail
# (bench/tail.py's line: how much of the p99 fell where the connections were served
# unevenly; from oha's record of every request, written after the run and then deleted).
oha_run() { # prefix pid connections body url
  local before steal0 total0 steal1 total1
  before=$(cpu_ticks "$2")
  read -r steal0 total0 < <(machine_ticks)
  oha -z "$DURATION" -c "$3" -m POST -H 'content-type: application/json' -D "$4" \
    --no-tui --output-format json --db-url "$1.db" "$5" > "$1.json" 2> "$1.oha-stderr"
  echo $(( $(cpu_ticks "$2") - before )) > "$1.cpu"
  read -r steal1 total1 < <(machine_ticks)
  echo "$(( steal1 - steal0 )) $(( total1 - total0 ))" > "$1.steal"
  python3 bench/tail.py "$1.db" > "$1.tail"
  rm -f "$1.db"
}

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
