#!/usr/bin/env python3
"""Closed-loop image-based visual servoing of a simulated eye-in-hand camera, plain and
tracking a servopath plan, on a 170° turn about the optical axis.

Plain IBVS drives each point straight at its goal in the image; for a large rotation about
the optical axis those straight lines pass near the centre, the target looks smaller, and
the camera backs away along its axis. Tracking the planned s*(t) (feed-forward of its
velocity, and the interaction matrix built from s*(t) and the depths the plan implies)
turns the camera in place.

    python3 examples/python/ibvs_closed_loop.py [BASE] [--plot docs/ibvs.svg]

Needs numpy and requests (and matplotlib for --plot). Exits 1 unless plain IBVS retreats
or loses the target and the tracked plan turns in place without an image exit.
"""
import argparse
import math

import numpy as np
import requests

K = np.array([[800.0, 0.0, 320.0], [0.0, 800.0, 240.0], [0.0, 0.0, 1.0]])
K_INV = np.linalg.inv(K)
WIDTH, HEIGHT = 640.0, 480.0
# The target: a square of 20 cm, 1 m in front of the desired camera (the world frame).
TARGET = np.array([[-0.1, -0.1, 1.0], [0.1, -0.1, 1.0], [0.1, 0.1, 1.0], [-0.1, 0.1, 1.0]])
Z_DESIRED = TARGET[:, 2]
TURN = math.radians(170.0)
DT = 0.01  # a 100 Hz controller
PLAN_S = 8.0  # the plan's duration
RUN_S = 12.0
GAIN = 1.0


def rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def exp_so3(w):
    th = np.linalg.norm(w)
    if th < 1e-12:
        return np.eye(3)
    k = w / th
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(th) * kx + (1 - math.cos(th)) * kx @ kx


def project(r_wc, t_wc):
    """Pixels and depths of the target seen from the camera at (r_wc, t_wc)."""
    cam = (TARGET - t_wc) @ r_wc  # r_wcᵀ (P − t), row by row
    pix = (K @ (cam / cam[:, 2:3]).T).T[:, :2]
    return pix, cam[:, 2]


def interaction(pixels, depths):
    """The stacked interaction matrix of points, in normalized coordinates."""
    rows = []
    for (u, v), z in zip(pixels, depths):
        x, y, _ = K_INV @ np.array([u, v, 1.0])
        rows.append([-1 / z, 0, x / z, x * y, -(1 + x * x), y])
        rows.append([0, -1 / z, y / z, 1 + y * y, -x * y, -x])
    return np.array(rows)


def normalized(pixels):
    return ((K_INV @ np.c_[pixels, np.ones(len(pixels))].T).T)[:, :2].reshape(-1)


def normalized_rate(rates):
    return (rates / np.array([K[0, 0], K[1, 1]])).reshape(-1)


def inside(pixels):
    return bool(np.all((pixels >= 0) & (pixels <= [WIDTH, HEIGHT])))


def plan(base, initial, desired):
    """s*(t), ṡ*(t) at the controller's rate, and the depths along the path:
    Zᵢ(t) = Z*ᵢ hᵢ,₃(t), hᵢ(t) = G(t) x*ᵢ + βᵢ e(t), in the scale where G(1) = I."""
    samples = int(round(PLAN_S / DT)) + 1
    body = {
        "points": [{"initial": list(a), "desired": list(b)} for a, b in zip(initial, desired)],
        "k": K.tolist(),
        "samples": samples,
        "duration_s": PLAN_S,
        "image_size": [WIDTH, HEIGHT],
    }
    features = requests.post(base + "/feature-trajectories", json=body, timeout=30).json()
    assert "samples" in features, features
    path = requests.post(
        base + "/collineation-path",
        json={"g0": features["g0"], "k": K.tolist(), "samples": samples, "duration_s": PLAN_S},
        timeout=30,
    ).json()
    assert "samples" in path, path
    beta = np.array(features["beta"])
    e0 = np.array(features["epipole"] or [0.0, 0.0, 0.0])
    desired_h = np.c_[desired, np.ones(len(desired))]
    s_star, s_dot, depths = [], [], []
    for f, p in zip(features["samples"], path["samples"]):
        s_star.append(np.array(f["points"]))
        s_dot.append(np.array(f["velocities"]))
        h3 = desired_h @ np.array(p["g"])[2] + beta * (1 - p["q"]) * e0[2]
        depths.append(Z_DESIRED * h3)
    return features, s_star, s_dot, depths


def servo(initial_pose, tracked):
    """Run the loop; the camera's track, the image track, and whether a point left."""
    r_wc, t_wc = initial_pose
    desired, _ = project(np.eye(3), np.zeros(3))
    history, images, left = [], [], False
    steps = int(round(RUN_S / DT))
    for k in range(steps):
        pixels, z = project(r_wc, t_wc)
        left |= not inside(pixels)
        images.append(pixels)
        history.append(t_wc.copy())
        if tracked is None:
            error = normalized(pixels) - normalized(desired)
            v = -GAIN * np.linalg.pinv(interaction(pixels, z)) @ error
        else:
            s_star, s_dot, depths = tracked
            j = min(k, len(s_star) - 1)
            rate = s_dot[j] if k < len(s_star) else np.zeros_like(s_dot[0])
            error = normalized(pixels) - normalized(s_star[j])
            l_plus = np.linalg.pinv(interaction(s_star[j], depths[j]))
            v = l_plus @ (normalized_rate(rate) - GAIN * error)
        t_wc = t_wc + r_wc @ v[:3] * DT
        r_wc = r_wc @ exp_so3(v[3:] * DT)
    final_error = np.abs(project(r_wc, t_wc)[0] - desired).max()
    return np.array(history), images, left, final_error


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("base", nargs="?", default="http://127.0.0.1:8080")
    parser.add_argument("--plot", help="write the figure (SVG) here")
    args = parser.parse_args()

    start = (rot_z(TURN), np.zeros(3))
    initial, _ = project(*start)
    desired, _ = project(np.eye(3), np.zeros(3))
    features, s_star, s_dot, depths = plan(args.base, initial, desired)
    print(f"plan: motion {features['motion']}, inside the image {features['visibility']['inside']}")

    plain = servo(start, None)
    tracked = servo(start, (s_star, s_dot, depths))
    results = {}
    for name, (camera, _, left, final_error) in (("plain IBVS", plain), ("tracked plan", tracked)):
        retreat = np.linalg.norm(camera, axis=1).max()
        results[name] = (retreat, left, final_error)
        print(f"{name:>13}: largest camera displacement {retreat:.3f} m, "
              f"left the image {left}, final error {final_error:.3f} px")

    if args.plot:
        import matplotlib

        matplotlib.use("svg")
        import matplotlib.pyplot as plt

        fig, (image, depth) = plt.subplots(1, 2, figsize=(10, 4))
        for (name, (_, images, _, _)), style, colour in zip(
            (("plain IBVS", plain), ("tracked plan", tracked)), ("--", "-"), ("C0", "C1")
        ):
            track = np.array(images)
            for i in range(len(TARGET)):
                image.plot(track[:, i, 0], track[:, i, 1], style, lw=1, color=colour,
                           label=name if i == 0 else None)
        image.plot(initial[:, 0], initial[:, 1], "o", color="k", label="initial")
        image.plot(desired[:, 0], desired[:, 1], "s", color="k", mfc="none", label="desired")
        image.set(xlim=(0, WIDTH), ylim=(HEIGHT, 0), aspect="equal", title="image")
        image.legend(fontsize=7, loc="lower right")
        t = np.arange(len(plain[0])) * DT
        depth.plot(t, np.linalg.norm(plain[0], axis=1), "--", color="C0", label="plain IBVS")
        depth.plot(t, np.linalg.norm(tracked[0], axis=1), "-", color="C1", label="tracked plan")
        depth.set(xlabel="time (s)", ylabel="camera displacement (m)",
                  title="170° about the optical axis")
        depth.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(args.plot, metadata={"Date": None})
        print("figure:", args.plot)

    plain_retreat, plain_left, _ = results["plain IBVS"]
    tracked_moved, tracked_left, tracked_error = results["tracked plan"]
    ok = (plain_retreat > 0.3 or plain_left) and not tracked_left
    ok = ok and tracked_moved < 0.02 and tracked_error < 0.5
    if not ok:
        raise SystemExit("the closed loop did not behave as the README says")


if __name__ == "__main__":
    main()
