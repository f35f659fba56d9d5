#!/usr/bin/env python3
"""Write readme_lines.json: a box's 12 edges as lines, its 8 corners and the centres of
its 6 faces as points (the corners alone leave F undetermined).

The desired camera looks at a 0.4 x 0.3 x 0.25 m box from 1.2 m; the initial camera is
turned by exp([0.10, -0.30, 0.25]) and moved by b0 = (0.15, 0.10, 0.25) m (x0 ~ K (R0 X + b0)).
Each edge is given in the desired image by the two corners it joins, and in the initial
image by two other points of it (0.2 and 0.85 of the way): lines, not matched points.

    python3 bench/requests/make_readme_lines.py > bench/requests/readme_lines.json
"""
import itertools
import json

import numpy as np

K = np.array([[800.0, 0.0, 320.0], [0.0, 800.0, 240.0], [0.0, 0.0, 1.0]])


def rotation(r):
    theta = np.linalg.norm(r)
    k = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]]) / theta
    return np.eye(3) + np.sin(theta) * k + (1 - np.cos(theta)) * k @ k


R0, B0 = rotation(np.array([0.10, -0.30, 0.25])), np.array([0.15, 0.10, 0.25])
# The box in the desired camera's frame: a corner near the axis, faces tilted to it.
TILT = rotation(np.array([0.5, 0.6, 0.1]))
CORNERS = [TILT @ (np.array(c) * [0.4, 0.3, 0.25] - [0.2, 0.15, 0.125]) + [0, 0, 1.2]
           for c in itertools.product([0, 1], repeat=3)]
CENTRES = [TILT @ (np.array(c) * [0.4, 0.3, 0.25] - [0.2, 0.15, 0.125]) + [0, 0, 1.2]
           for c in [[0.5, 0.5, 0], [0.5, 0.5, 1], [0.5, 0, 0.5], [0.5, 1, 0.5],
                     [0, 0.5, 0.5], [1, 0.5, 0.5]]]
EDGES = [(a, b) for a, b in itertools.combinations(range(8), 2)
         if bin(a ^ b).count("1") == 1]


def image(x, initial):
    p = K @ (R0 @ x + B0 if initial else x)
    return [round(p[0] / p[2], 9), round(p[1] / p[2], 9)]


def along(a, b, s):
    return CORNERS[a] + s * (CORNERS[b] - CORNERS[a])


request = {
    "points": [{"initial": image(x, True), "desired": image(x, False)} for x in CORNERS + CENTRES],
    "lines": [{"initial": [image(along(a, b, 0.2), True), image(along(a, b, 0.85), True)],
               "desired": [image(CORNERS[a], False), image(CORNERS[b], False)]}
              for a, b in EDGES],
    "k": K.tolist(),
    "samples": 21,
    "image_size": [640, 480],
}
print(json.dumps(request))
