#!/usr/bin/env python3
"""Write request bodies for the README examples and the load test from a known scene.

A camera with intrinsics K sees a plane (n*, d*) from the desired pose; the initial pose
is (R0, b0). Points are projected in both images, so the bodies describe a physically
consistent two-view geometry (general motion). Deterministic: no randomness.

    python3 bench/make_requests.py        # writes bench/requests/*.json
"""
import json
import math
import os

K = [[800.0, 0.0, 320.0], [0.0, 800.0, 240.0], [0.0, 0.0, 1.0]]
NORMAL = (0.1, -0.15, 0.98)
DISTANCE = 1.0
R0_VECTOR = (0.15, -0.35, 0.4)  # rotation vector of R0 (rad)
B0 = (0.1, 0.2, 0.3)  # b0 in units of d*


def norm(v):
    return math.sqrt(sum(x * x for x in v))


def unit(v):
    n = norm(v)
    return tuple(x / n for x in v)


def matmul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def matvec(a, v):
    return tuple(sum(a[i][k] * v[k] for k in range(3)) for i in range(3))


def rodrigues(r):
    th = norm(r)
    if th == 0:
        return [[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]]
    x, y, z = (c / th for c in r)
    c, s, C = math.cos(th), math.sin(th), 1 - math.cos(th)
    return [
        [c + x * x * C, x * y * C - z * s, x * z * C + y * s],
        [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
        [z * x * C - y * s, z * y * C + x * s, c + z * z * C],
    ]


def k_inverse(k):
    fx, s, u0 = k[0]
    _, fy, v0 = k[1]
    return [[1 / fx, -s / (fx * fy), (s * v0 - u0 * fy) / (fx * fy)], [0, 1 / fy, -v0 / fy], [0, 0, 1.0]]


n = unit(NORMAL)
R0 = rodrigues(R0_VECTOR)
b0 = tuple(x * DISTANCE for x in B0)
Ki = k_inverse(K)
H = [[R0[i][j] + b0[i] * n[j] / DISTANCE for j in range(3)] for i in range(3)]
G0 = matmul(matmul(K, H), Ki)


def project(X, initial):
    P = tuple(sum(R0[i][k] * X[k] for k in range(3)) + b0[i] for i in range(3)) if initial else X
    p = matvec(K, P)
    return [round(p[0] / p[2], 6), round(p[1] / p[2], 6)]


def plane_point(u, v, depth_scale=1.0):
    ray = matvec(Ki, (u, v, 1.0))
    z = DISTANCE / sum(n[i] * ray[i] for i in range(3)) * depth_scale
    return tuple(r * z for r in ray)


def points(count, off_plane=False):
    out = []
    cols = max(2, int(math.ceil(math.sqrt(count))))
    for i in range(count):
        u = 160 + 320 * (i % cols) / (cols - 1)
        v = 120 + 240 * (i // cols) / max(1, (count - 1) // cols)
        scale = 1.0 + (0.15 * math.sin(3.1 * i) if off_plane else 0.0)
        X = plane_point(u, v, scale)
        out.append({"initial": project(X, True), "desired": project(X, False)})
    return out


def g0_rounded():
    return [[float("%.12g" % x) for x in row] for row in G0]


def orbit_body():
    """The keep-in-view example: the initial camera 1.1 rad round an orbit about the
    target's centre (an axis in the image plane), still looking at it; the target's
    plane faces both cameras; its points spread over the desired image. The optimal path
    swings the target towards a border on the way."""
    target = (0.0, 0.0, 1.5)
    r0 = rodrigues((0.15, 1.0, 0.0))
    b = tuple(target[i] - matvec(r0, target)[i] for i in range(3))
    axis0 = tuple(r0[2][i] for i in range(3))  # the initial optical axis in F* (row 3 of R0)
    nrm = unit(tuple(axis0[i] + (0.0, 0.0, 1.0)[i] + (0.05, -0.1, 0.0)[i] for i in range(3)))
    dist = sum(nrm[i] * target[i] for i in range(3))
    pts = []
    for i, (u, v) in enumerate([(140, 100), (500, 110), (510, 380), (130, 370), (320, 60), (330, 420), (60, 240), (530, 250)]):
        ray = matvec(Ki, (u, v, 1.0))
        z = dist / sum(nrm[j] * ray[j] for j in range(3))
        X = tuple(r * z for r in ray)
        P = tuple(sum(r0[a][c] * X[c] for c in range(3)) + b[a] for a in range(3))
        p0 = matvec(K, P)
        pts.append({"initial": [round(p0[0] / p0[2], 6), round(p0[1] / p0[2], 6)], "desired": [float(u), float(v)]})
    return {
        "points": pts,
        "k": K,
        "motion": "general",
        "normal_hint": [round(x, 6) for x in nrm],
        "samples": 41,
        "image_size": [640, 480],
        "keep_in_view": {"margin_px": 20},
    }


bodies = {
    # README examples (small).
    "readme_collineation.json": {"g0": g0_rounded(), "k": K, "normal_hint": [0, 0, 1], "samples": 3},
    "readme_features.json": {
        "points": points(6),
        "k": K,
        "normal_hint": [0, 0, 1],
        "samples": 3,
        "image_size": [640, 480],
    },
    "readme_camera.json": {"g0": g0_rounded(), "k": K, "normal_hint": [0, 0, 1], "samples": 21},
    "readme_validate.json": {"g0": g0_rounded(), "k_hat": K, "samples": 11},
    "readme_picture.json": {
        "points": points(12, off_plane=True),
        "k": K,
        "samples": 41,
        "image_size": [640, 480],
    },
    "readme_in_view.json": orbit_body(),
    # Load test.
    "load_collineation.json": {"g0": g0_rounded(), "k": K, "motion": "general", "normal_hint": [0, 0, 1], "samples": 101},
    "load_features.json": {"points": points(50), "k": K, "normal_hint": [0, 0, 1], "samples": 101},
    "load_validate.json": {"g0": g0_rounded(), "k_hat": K, "samples": 11},
}

here = os.path.join(os.path.dirname(os.path.abspath(__file__)), "requests")
os.makedirs(here, exist_ok=True)
for name, body in bodies.items():
    with open(os.path.join(here, name), "w") as f:
        json.dump(body, f, separators=(",", ":"))
        f.write("\n")
print("wrote", len(bodies), "request bodies to", here)
