#!/usr/bin/env python3
"""Plan a path through the client that openapi-python-client generates from
openapi/openapi.json: typed requests and answers, the README's requests.

    pip install openapi-python-client
    openapi-python-client generate --path openapi/openapi.json --meta none \
        --output-path /tmp/client/servopath_client
    PYTHONPATH=/tmp/client python3 examples/python/plan_with_generated_client.py [BASE]
"""
import json
import pathlib
import sys

from servopath_client import Client
from servopath_client.api.planning import (
    post_collineation_path,
    post_feature_trajectories,
    post_validate,
)
from servopath_client.models import (
    CollineationPathRequest,
    CollineationPathResponse,
    FeatureTrajectoriesRequest,
    FeatureTrajectoriesResponse,
    ValidateRequest,
    ValidateResponse,
)

BASE = sys.argv[1] if len(sys.argv) > 1 else "http://127.0.0.1:8080"
REQUESTS = pathlib.Path(__file__).resolve().parents[2] / "bench" / "requests"


def load(name):
    return json.loads((REQUESTS / f"{name}.json").read_text())


client = Client(base_url=BASE, raise_on_unexpected_status=True)

path = post_collineation_path.sync(
    client=client, body=CollineationPathRequest.from_dict(load("readme_collineation"))
)
assert isinstance(path, CollineationPathResponse), path
print("motion", path.motion.value, "decomposition", path.decomposition.reason.value)
for s in path.samples[:2]:
    print(f"  t = {s.t}: G = {s.g}")

features = post_feature_trajectories.sync(
    client=client, body=FeatureTrajectoriesRequest.from_dict(load("readme_features"))
)
assert isinstance(features, FeatureTrajectoriesResponse), features
print("plane", features.plane.value, "epipole from", features.epipole_source.value)
for s in features.samples[:2]:
    print(f"  t = {s.t}: s*(t) of point 0 = {s.points[0]}")

report = post_validate.sync(client=client, body=ValidateRequest.from_dict(load("readme_validate")))
assert isinstance(report, ValidateResponse), report
print("probe", report.probe.value, "invariant", report.invariant)
