#!/usr/bin/env python3
"""The README's /feature-trajectories request in CBOR both ways (RFC 8949, with cbor2):
the same fields as JSON, every number the 64-bit double itself, nothing to parse.

    pip install cbor2 requests
    python3 examples/python/plan_with_cbor.py [http://127.0.0.1:8080]
"""
import json
import pathlib
import sys

import cbor2
import requests

BASE = sys.argv[1] if len(sys.argv) > 1 else "http://127.0.0.1:8080"
REQUESTS = pathlib.Path(__file__).resolve().parents[2] / "bench" / "requests"
body = json.loads((REQUESTS / "readme_features.json").read_text())

r = requests.post(
    BASE + "/feature-trajectories",
    data=cbor2.dumps(body),
    headers={"content-type": "application/cbor", "accept": "application/cbor"},
    timeout=10,
)
if r.headers["content-type"] != "application/cbor":
    raise SystemExit(f"{r.status_code}: {r.text}")  # errors stay problem+json
plan = cbor2.loads(r.content)
for s in plan["samples"][:2]:
    print(f"t = {s['t']}: s*(t) of point 0 = {s['points'][0]}, velocity {s['velocities'][0]}")

# The JSON answer holds the same numbers, to the bit.
same = requests.post(BASE + "/feature-trajectories", json=body, timeout=10).json()
assert same == plan, "the CBOR and JSON answers differ"
print(f"{len(r.content)} bytes of CBOR, {len(json.dumps(same, separators=(',', ':')))} of JSON")
