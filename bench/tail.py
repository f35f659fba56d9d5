#!/usr/bin/env python3
"""Where a run's p99 comes from (issue 6): how many of the requests at or over the p99
fell in moments when the connections were served unevenly.

    python3 bench/tail.py RUN.db          # an `oha --db-url RUN.db` record of one run

Prints one line: the number of requests, the p99 (ms), the share (%) of the requests at
or over the p99 that ended in an uneven window, and the uneven windows' start times (s).

oha records each request's start and end, but not its connection. One connection's
requests follow each other (the next starts as the last ends), so each request is given
to the chain whose last request ended last before it started (within 1 ms). A window of
100 ms is uneven when the median latency of the slower half of the chains in it is over
1.25 times that of the faster half (windows with fewer than two answers a chain, such as
the run's last moment, are not judged).

Why it matters: servopath serves each connection on one worker for the connection's
whole life (`src/server/connections.rs`). When the load generator's threads crowd one
core, the worker on that core gets about half of it and the other a whole one: half the
connections then wait about twice as long as the other half (`bench/README.md`, "The
rest of the tail: the load generator's threads on one core"). With the load spread
evenly, the chains of a window have the same median within a few per cent.
"""
import bisect
import sqlite3
import statistics
import sys

WINDOW_S = 0.1
UNEVEN = 1.25
FOLLOWS_WITHIN_S = 0.001


def chains(rows):
    """The chain (connection) of each request; `rows` are (start, end, duration) sorted by
    start."""
    ends = sorted((e, i) for i, (_, e, _) in enumerate(rows))
    end_times = [e for e, _ in ends]
    taken = set()
    chain = [0] * len(rows)
    count = 0
    for i, (s, _, _) in enumerate(rows):
        j = bisect.bisect_right(end_times, s) - 1
        while j >= 0 and ends[j][1] in taken:
            j -= 1
        if j >= 0 and s - end_times[j] < FOLLOWS_WITHIN_S:
            taken.add(ends[j][1])
            chain[i] = chain[ends[j][1]]
        else:
            chain[i] = count
            count += 1
    return chain


def main(path):
    db = sqlite3.connect(path)
    rows = db.execute("SELECT start, end, duration FROM oha ORDER BY start").fetchall()
    if not rows:
        print("0 nan nan -")
        return
    durations = sorted(d for _, _, d in rows)
    p99 = durations[int(0.99 * (len(durations) - 1))]
    chain = chains(rows)
    windows = {}
    for i, (_, e, d) in enumerate(rows):
        windows.setdefault(int(e / WINDOW_S), {}).setdefault(chain[i], []).append(d)
    slow_uneven = 0
    slow = sum(1 for d in durations if d >= p99)
    uneven = []
    chain_count = max(chain) + 1
    for k, per_chain in sorted(windows.items()):
        if sum(map(len, per_chain.values())) < 2 * chain_count:
            continue  # the run's first or last moments: too few answers to tell
        medians = sorted(statistics.median(v) for v in per_chain.values())
        half = len(medians) // 2
        is_uneven = half > 0 and (
            statistics.median(medians[half:]) > UNEVEN * statistics.median(medians[:half])
        )
        if is_uneven:
            uneven.append(f"{k * WINDOW_S:.1f}")
            slow_uneven += sum(1 for v in per_chain.values() for d in v if d >= p99)
    share = 100 * slow_uneven / slow if slow else float("nan")
    print(f"{len(rows)} {p99 * 1e3:.2f} {share:.0f} {','.join(uneven) or '-'}")


if __name__ == "__main__":
    main(sys.argv[1])
