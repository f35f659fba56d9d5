#!/usr/bin/env python3
"""Sequential /feature-trajectories latency of two running servers (say, a change and the
commit before it), alternating batches of 10 requests, 20 rounds, medians; noisy scenes
of bench/noise.py (σ = 0.5 px, K and normal_hint given, 101 samples).

    taskset -c 0 OLD/servopath --bind 127.0.0.1:18192 &
    taskset -c 0 NEW/servopath --bind 127.0.0.1:18190 &
    cd bench && taskset -c 1 python3 request_ab.py http://127.0.0.1:18192 http://127.0.0.1:18190

Python's client costs about a millisecond a request, the same for both: compare the
ratio, not the times.
"""
import json
import sys
import time
import urllib.request

import numpy as np

import noise


def once(url, data):
    req = urllib.request.Request(url + "/feature-trajectories", data=data,
                                 headers={"content-type": "application/json"})
    start = time.perf_counter()
    urllib.request.urlopen(req).read()
    return time.perf_counter() - start


def main():
    old, new = sys.argv[1], sys.argv[2]
    rng = np.random.default_rng(7)
    for name, on, off in (("4 + 12 off the plane", 4, 12), ("3 + 5 off the plane", 3, 5),
                          ("coplanar 20", 20, 0), ("4 + 96 off the plane", 4, 96)):
        k, n, d, r0, b0, x = noise.scene_of(rng, on, off)
        _, _, _, points = noise.views(rng, k, r0, b0, x, 0.5)
        body = {"points": points, "k": k.tolist(), "normal_hint": n.tolist(), "samples": 101}
        if off:
            body["plane_points"] = [0, 1, 2]
        data = json.dumps(body).encode()
        times = {old: [], new: []}
        for _ in range(20):
            for url in (old, new):
                times[url].append(np.median([once(url, data) for _ in range(10)]))
        a, b = np.median(times[old]) * 1e6, np.median(times[new]) * 1e6
        print(f"{name}: old {a:.0f} µs, new {b:.0f} µs, new / old {b / a:.2f}")


if __name__ == "__main__":
    main()
