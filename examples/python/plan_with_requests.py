#!/usr/bin/env python3
"""Plan a path with plain `requests`: the README's requests, the first samples printed.

    python3 examples/python/plan_with_requests.py [http://127.0.0.1:8080]

Set SERVOPATH_TOKEN when the server has a token (--auth-token).
"""
import json
import os
import pathlib
import sys

import requests

BASE = sys.argv[1] if len(sys.argv) > 1 else "http://127.0.0.1:8080"
REQUESTS = pathlib.Path(__file__).resolve().parents[2] / "bench" / "requests"
HEADERS = {}
if os.environ.get("SERVOPATH_TOKEN"):
    HEADERS["Authorization"] = "Bearer " + os.environ["SERVOPATH_TOKEN"]


def post(path, body):
    r = requests.post(BASE + path, json=body, headers=HEADERS, timeout=10)
    if r.status_code != 200:
        problem = r.json()  # every error is application/problem+json
        raise SystemExit(f"{path}: {r.status_code} {problem['type']}: {problem['detail']}")
    return r.json()


def load(name):
    return json.loads((REQUESTS / f"{name}.json").read_text())


path = post("/collineation-path", load("readme_collineation"))
print("motion", path["motion"], "rotation angle", round(path["rotation_angle"], 6))
for s in path["samples"][:2]:
    print(f"  t = {s['t']}: G = {s['g']}")

features = post("/feature-trajectories", load("readme_features"))
print("plane", features["plane"], "g0 from", features["g0_source"])
for s in features["samples"][:2]:
    print(f"  t = {s['t']}: s*(t) of point 0 = {s['points'][0]}, velocity {s['velocities'][0]}")

box = post("/feature-trajectories", load("readme_lines"))
print("a box's edges: plane", box["plane"], "epipole from", box["epipole_source"])
for s in box["samples"][:2]:
    rho, theta = s["lines"][0]
    rho_dot, theta_dot = s["line_velocities"][0]
    print(f"  t = {s['t']}: line 0 at rho = {rho:.3f} px, theta = {theta:.5f} rad, "
          f"rate ({rho_dot:.3f} px, {theta_dot:.5f} rad) per unit t")

report = post("/validate", load("readme_validate"))
print("invariant under the reference calibrations:", report["invariant"],
      f"(largest deviation {report['max_deviation_px']:.3f} px)")
assert path["samples"][-1]["g"] == [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
