#!/usr/bin/env python3
"""Two running servers alternating on the requests `bench/sift.py --dump DIR` wrote
(the first 20 of each row), sequential /feature-trajectories latency, 3 rounds with
the order swapped each round: the medians per row and new / old. Start both servers
with `taskset -c 0` and run this with `taskset -c 1`.

    python3 bench/sift_ab.py http://127.0.0.1:18301 http://127.0.0.1:18302 DIR
"""
import glob
import statistics
import sys
import time
import urllib.request


def post(url, body):
    req = urllib.request.Request(f"{url}/feature-trajectories", data=body,
                                 headers={"content-type": "application/json"})
    started = time.perf_counter()
    urllib.request.urlopen(req).read()
    return time.perf_counter() - started


def main():
    old, new, folder = sys.argv[1:4]
    rows = {"one": sorted(glob.glob(f"{folder}/one-*[0-9].json"))[:20],
            "two": sorted(glob.glob(f"{folder}/two-*[0-9].json"))[:20]}
    for row, files in rows.items():
        bodies = [open(f, "rb").read() for f in files]
        times = {old: [], new: []}
        for rnd in range(3):
            for body in bodies:
                for url in ((old, new) if rnd % 2 == 0 else (new, old)):
                    times[url].append(post(url, body))
        o, n = statistics.median(times[old]), statistics.median(times[new])
        print(f"{row} plane{'s' if row == 'two' else ''}: old {o * 1e3:.2f} ms, "
              f"new {n * 1e3:.2f} ms, new / old {n / o:.2f}")


if __name__ == "__main__":
    main()
