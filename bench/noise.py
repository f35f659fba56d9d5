#!/usr/bin/env python3
"""How far s*(0.5) lands from the noise-free truth when the tracked points are noisy:
servopath with default settings against an OpenCV pipeline, on the same seeded scenes.

    bench/noise.sh                    # builds, starts a server, runs this, stops it
    python3 bench/noise.py --url http://127.0.0.1:8080 --scenes 100

Scenes: K (f 600–1000 px, 640 × 480), a plane facing the desired camera, a random
rotation of 0.1–0.8 rad and translation of 0.1–0.4 d*. Targets: coplanar (20 points on
the plane) and non-coplanar (4 on the plane, 12 off it by up to ±30 % of their depth,
`plane_points` = the first three). Gaussian noise of σ px on both images. The truth is
the projection of the 3-D points from the true optimal camera path at t = 0.5.

OpenCV pipeline: coplanar — cv2.findHomography(desired, initial, 0) (least squares and
Levenberg–Marquardt) as G0, planned by /collineation-path, s*(0.5) = G(0.5) x*;
non-coplanar — cv2.findFundamentalMat (8-point) for the epipole and
cv2.findHomography of the four plane points as G0, both given to /feature-trajectories;
and, as a second peer that uses K as servopath does, OpenCV's calibrated pipeline:
cv2.findEssentialMat (5-point, LMedS), cv2.recoverPose, cv2.triangulatePoints, the points
moved along the same optimal camera path and projected. Errors are pooled over every point of every scene: median, 95th percentile, worst.
"""
import argparse
import json
import math
import urllib.error
import urllib.request

import cv2
import numpy as np

W, H = 640.0, 480.0


def rodrigues(r):
    m, _ = cv2.Rodrigues(np.asarray(r, dtype=float).reshape(3, 1))
    return m


def scene(rng, coplanar):
    """A scene and its points: (K, n, d, r0, b0, X) with every point in front of every
    camera of the true path and inside both images."""
    return scene_of(rng, 20, 0) if coplanar else scene_of(rng, 4, 12)


def scene_of(rng, on_plane, off_plane, rotation=False):
    """scene() with `on_plane` points on the plane and `off_plane` off it; a pure
    rotation (b0 = 0) when asked."""
    while True:
        f = rng.uniform(600, 1000)
        k = np.array([[f, 0, W / 2], [0, f, H / 2], [0, 0, 1.0]])
        n = rng.normal(size=3)
        n[2] = abs(n[2]) + 2.0
        n /= np.linalg.norm(n)
        d = rng.uniform(0.8, 2.0)
        axis = rng.normal(size=3)
        r0 = axis / np.linalg.norm(axis) * rng.uniform(0.1, 0.8)
        t = rng.normal(size=3)
        b0 = t / np.linalg.norm(t) * rng.uniform(0.1, 0.4) * d * (0.0 if rotation else 1.0)
        k_inv = np.linalg.inv(k)
        pts = []
        for i in range(on_plane + off_plane):
            u = np.array([rng.uniform(0.1, 0.9) * W, rng.uniform(0.1, 0.9) * H, 1.0])
            ray = k_inv @ u
            depth = d / (n @ ray)
            if i >= on_plane:
                depth *= rng.uniform(0.7, 1.3)
            pts.append(ray * depth)
        x = np.array(pts)
        ok = True
        for s in np.linspace(0, 1, 21):
            q = 3 * s * s - 2 * s ** 3
            cam = (rodrigues((1 - q) * r0) @ x.T).T + (1 - q) * b0
            if np.any(cam[:, 2] <= 0.05 * d):
                ok = False
                break
        if ok:
            p0 = project(k, r0, b0, x, 0.0)
            ok = np.all((p0[:, 0] > 0) & (p0[:, 0] < W) & (p0[:, 1] > 0) & (p0[:, 1] < H))
        if ok:
            return k, n, d, r0, b0, x


def project(k, r0, b0, x, t):
    q = 3 * t * t - 2 * t ** 3
    cam = (rodrigues((1 - q) * r0) @ x.T).T + (1 - q) * b0
    p = (k @ cam.T).T
    return p[:, :2] / p[:, 2:3]


def post(url, path, body):
    req = urllib.request.Request(
        url + path, data=json.dumps(body).encode(), headers={"content-type": "application/json"}
    )
    try:
        with urllib.request.urlopen(req) as r:
            return json.load(r)
    except urllib.error.HTTPError as e:
        return {"refused": e.code, "detail": json.load(e).get("detail")}


def essential_pipeline(k, desired, initial):
    """s*(0.5) by OpenCV's calibrated two-view geometry: (R, t) of the essential matrix,
    the points triangulated in the desired camera's frame, moved along the optimal path
    (geodesic rotation, straight translation, the timing q) and projected."""
    e, _ = cv2.findEssentialMat(desired, initial, k, method=cv2.LMEDS)
    _, r, t, _ = cv2.recoverPose(e[:3], desired, initial, k)
    p_desired = k @ np.c_[np.eye(3), np.zeros(3)]
    x = cv2.triangulatePoints(p_desired, k @ np.c_[r, t], desired.T, initial.T)
    x = (x[:3] / x[3]).T
    r0, _ = cv2.Rodrigues(r)
    return project(k, r0.ravel(), t.ravel(), x, 0.5)


def views(rng, k, r0, b0, x, sigma):
    """The two images with Gaussian noise of σ px, the truth at t = 0.5, and the points
    of a request."""
    initial = project(k, r0, b0, x, 0.0) + rng.normal(scale=sigma, size=(len(x), 2))
    desired = project(k, r0, b0, x, 1.0) + rng.normal(scale=sigma, size=(len(x), 2))
    truth = project(k, r0, b0, x, 0.5)
    points = [{"initial": a.tolist(), "desired": b.tolist()} for a, b in zip(initial, desired)]
    return initial, desired, truth, points


def homography_peer(url, k, n, desired, initial):
    """s*(0.5) = G(0.5) x* with G0 = cv2.findHomography(desired, initial, 0) (least
    squares and Levenberg–Marquardt) planned by /collineation-path; None if refused."""
    g0, _ = cv2.findHomography(desired, initial, 0)
    c = post(url, "/collineation-path", {"g0": g0.tolist(), "k": k.tolist(),
                                         "normal_hint": n.tolist(), "samples": 3})
    if "refused" in c:
        return None
    g = np.array(c["samples"][1]["g"])
    h = (g @ np.c_[desired, np.ones(len(desired))].T).T
    return h[:, :2] / h[:, 2:3]


def maximum_likelihood(k, desired, initial):
    """s*(0.5) by the maximum-likelihood two-view estimate: OpenCV's five-point E
    (RANSAC) with recoverPose and triangulation as the start, then bundle adjustment
    (scipy least_squares) of the reprojection error in both images over the pose and the
    points, |t| held at 1; the points moved along the optimal path and projected."""
    from scipy.optimize import least_squares

    e, _ = cv2.findEssentialMat(desired, initial, k, method=cv2.RANSAC, threshold=3.0)
    if e is None:
        return None
    _, r, t, _ = cv2.recoverPose(e[:3], desired, initial, k)
    p_desired = k @ np.c_[np.eye(3), np.zeros(3)]
    x = cv2.triangulatePoints(p_desired, k @ np.c_[r, t], desired.T, initial.T)
    x = (x[:3] / x[3]).T
    r0, _ = cv2.Rodrigues(r)
    n = len(x)

    def residuals(p):
        rv, tv, xs = p[:3], p[3:6], p[6:].reshape(n, 3)
        a = (k @ xs.T).T
        cam = (rodrigues(rv) @ xs.T).T + tv
        b = (k @ cam.T).T
        return np.concatenate([
            (a[:, :2] / a[:, 2:3] - desired).ravel(),
            (b[:, :2] / b[:, 2:3] - initial).ravel(),
            [1e3 * (np.linalg.norm(tv) - 1.0)],
        ])

    fit = least_squares(residuals, np.concatenate([r0.ravel(), t.ravel(), x.ravel()]),
                        method="lm", max_nfev=2000)
    p = fit.x
    return project(k, p[:3], p[3:6], p[6:].reshape(n, 3), 0.5)


def stats(errors):
    e = np.sort(np.asarray(errors))
    if e.size == 0:
        return (math.nan, math.nan, math.nan)
    return (float(np.median(e)), float(np.percentile(e, 95)), float(e[-1]))


def run(url, scenes, seed):
    rows = []
    for coplanar in (True, False):
        for sigma in (0.25, 0.5, 1.0):
            rng = np.random.default_rng(seed)
            ours, theirs, calibrated = [], [], []
            refused = {"servopath": 0, "opencv": 0}
            for _ in range(scenes):
                k, n, d, r0, b0, x = scene(rng, coplanar)
                initial, desired, truth, points = views(rng, k, r0, b0, x, sigma)
                body = {"points": points, "k": k.tolist(), "normal_hint": n.tolist(), "samples": 3}
                if not coplanar:
                    body["plane_points"] = [0, 1, 2]
                a = post(url, "/feature-trajectories", body)
                if "refused" in a:
                    refused["servopath"] += 1
                else:
                    got = np.array(a["samples"][1]["points"])
                    ours.extend(np.linalg.norm(got - truth, axis=1))
                if coplanar:
                    got = homography_peer(url, k, n, desired, initial)
                    if got is None:
                        refused["opencv"] += 1
                        continue
                    theirs.extend(np.linalg.norm(got - truth, axis=1))
                else:
                    f, _ = cv2.findFundamentalMat(desired, initial, cv2.FM_8POINT)
                    g0, _ = cv2.findHomography(desired[:4], initial[:4], 0)
                    if f is None or g0 is None:
                        refused["opencv"] += 1
                        continue
                    # x0ᵀ F x* = 0: the epipole in the initial image is the null vector of Fᵀ.
                    e0 = np.linalg.svd(f.T)[2][-1]
                    c = post(url, "/feature-trajectories", {"points": points, "k": k.tolist(),
                             "normal_hint": n.tolist(), "samples": 3, "g0": g0.tolist(),
                             "epipole": (e0 / np.abs(e0).max()).tolist()})
                    if "refused" in c:
                        refused["opencv"] += 1
                        continue
                    got = np.array(c["samples"][1]["points"])
                    theirs.extend(np.linalg.norm(got - truth, axis=1))
                    calibrated.extend(np.linalg.norm(essential_pipeline(k, desired, initial)
                                                     - truth, axis=1))
            rows.append((coplanar, sigma, stats(ours), stats(theirs), refused,
                         stats(calibrated) if calibrated else None))
    return rows


# The few-point targets: (name, points on the plane, off it, a pure rotation, plane_points).
FEW = [(f"coplanar {n}", n, 0, False, False) for n in range(5, 10)] + [
    ("rotation 5+3", 5, 3, True, True),
    ("3 + 5 off", 3, 5, False, True),
    ("3 + 6 off", 3, 6, False, True),
    ("3 + 9 off", 3, 9, False, True),
]


def run_few(url, scenes, seeds):
    """The few-point rows: K and `normal_hint` given, default settings; the peer is
    OpenCV's findHomography + the same path for coplanar targets and rotations, the
    maximum-likelihood estimate off the plane. `scenes` of each seed in `seeds`, pooled:
    the worst of 100 scenes of 5 points is one draw, which the seed decides."""
    rows = []
    for name, on_plane, off_plane, rotation, plane_points in FEW:
        for sigma in (0.5, 1.0):
            ours, theirs = [], []
            refused = {"servopath": 0, "peer": 0}
            for seed in seeds:
                rng = np.random.default_rng(seed)
                for _ in range(scenes):
                    got = few_scene(url, rng, (on_plane, off_plane, rotation, plane_points),
                                    sigma)
                    if got[0] is None:
                        refused["servopath"] += 1
                    else:
                        ours.extend(got[0])
                    if got[1] is None:
                        refused["peer"] += 1
                    else:
                        theirs.extend(got[1])
            rows.append((name, sigma, stats(ours), stats(theirs), refused))
    return rows


def few_scene(url, rng, target, sigma):
    """One few-point scene: servopath's and the peer's s*(0.5) errors (None if refused)."""
    on_plane, off_plane, rotation, plane_points = target
    k, n, d, r0, b0, x = scene_of(rng, on_plane, off_plane, rotation)
    initial, desired, truth, points = views(rng, k, r0, b0, x, sigma)
    body = {"points": points, "k": k.tolist(), "normal_hint": n.tolist(), "samples": 3}
    if plane_points:
        body["plane_points"] = [0, 1, 2]
    a = post(url, "/feature-trajectories", body)
    ours = None if "refused" in a else np.linalg.norm(
        np.array(a["samples"][1]["points"]) - truth, axis=1)
    if off_plane == 0 or rotation:
        got = homography_peer(url, k, n, desired, initial)
    else:
        got = maximum_likelihood(k, desired, initial)
    return ours, None if got is None else np.linalg.norm(got - truth, axis=1)


def plane_point(k_inv, n, d, u):
    """The point of the plane (n, d) seen at pixel u in the desired image."""
    ray = k_inv @ np.array([u[0], u[1], 1.0])
    return ray * (d / (n @ ray))


def run_lines(url, scenes, seed):
    """A coplanar target of 4 points, planned alone and with 4 lines of the plane (each by
    two noisy points in each image, the initial ones elsewhere on the 3-D line): the
    points' s*(0.5) error, for short (40–60 px) and long (≥ 300 px) lines."""
    rows = []
    for length in ("short", "long"):
        for sigma in (0.5, 1.0):
            rng = np.random.default_rng(seed)
            alone, with_lines, refused = [], [], {"alone": 0, "with lines": 0}
            for _ in range(scenes):
                while True:
                    k, n, d, r0, b0, x = scene(rng, True)
                    x = x[:4]
                    k_inv = np.linalg.inv(k)
                    segments = []
                    for _ in range(4):
                        while True:
                            a = rng.uniform([0.1 * W, 0.1 * H], [0.9 * W, 0.9 * H])
                            b = rng.uniform([0.1 * W, 0.1 * H], [0.9 * W, 0.9 * H])
                            gap = np.linalg.norm(a - b)
                            if (length == "long" and gap >= 300) or (
                                    length == "short" and 40 <= gap <= 60):
                                break
                        segments.append((plane_point(k_inv, n, d, a), plane_point(k_inv, n, d, b)))
                    ends0 = np.array([p for a, b in segments
                                      for p in (a + 0.2 * (b - a), a + 0.85 * (b - a))])
                    p0 = project(k, r0, b0, ends0, 0.0)
                    if np.all((p0[:, 0] > 0) & (p0[:, 0] < W) & (p0[:, 1] > 0) & (p0[:, 1] < H)):
                        break
                noisy = lambda p: p + rng.normal(scale=sigma, size=p.shape)
                initial = noisy(project(k, r0, b0, x, 0.0))
                desired = noisy(project(k, r0, b0, x, 1.0))
                truth = project(k, r0, b0, x, 0.5)
                ends1 = np.array([p for a, b in segments for p in (a, b)])
                l0, l1 = noisy(p0), noisy(project(k, r0, b0, ends1, 1.0))
                points = [{"initial": a.tolist(), "desired": b.tolist()}
                          for a, b in zip(initial, desired)]
                lines = [{"initial": l0[2 * j:2 * j + 2].tolist(),
                          "desired": l1[2 * j:2 * j + 2].tolist()} for j in range(4)]
                body = {"points": points, "k": k.tolist(), "normal_hint": n.tolist(), "samples": 3}
                for out, extra, arm in ((alone, {}, "alone"),
                                        (with_lines, {"lines": lines}, "with lines")):
                    a = post(url, "/feature-trajectories", {**body, **extra})
                    if "refused" in a:
                        refused[arm] += 1
                        continue
                    got = np.array(a["samples"][1]["points"])
                    out.extend(np.linalg.norm(got - truth, axis=1))
            rows.append((length, sigma, stats(alone), stats(with_lines), refused))
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--url", default="http://127.0.0.1:8080")
    ap.add_argument("--scenes", type=int, default=100)
    ap.add_argument("--seed", type=int, default=2001)
    ap.add_argument("--few-seeds", default=None,
                    help="seeds of the few-point rows, comma-separated, pooled "
                         "(default: --seed alone)")
    args = ap.parse_args()
    rows = run(args.url, args.scenes, args.seed)
    print(f"s*(0.5) error against the noise-free truth, px, {args.scenes} scenes per row "
          f"(seed {args.seed}): median / 95th percentile / worst")
    print(f"{'target':<13}{'σ px':>6}  {'servopath':>26}  {'OpenCV':>26}  ratios      refused")
    fmt = lambda s: " / ".join(f"{v:.3g}" for v in s)
    for coplanar, sigma, ours, theirs, refused, _ in rows:
        ratio = " ".join(f"{a / b:.2f}" for a, b in zip(ours, theirs))
        print(f"{'coplanar' if coplanar else 'non-coplanar':<13}{sigma:>6}  {fmt(ours):>26}  "
              f"{fmt(theirs):>26}  {ratio:<11} {refused}")
    print("non-coplanar against OpenCV's calibrated pipeline (essential matrix, "
          "triangulation):")
    for _, sigma, ours, _, _, calibrated in rows:
        if calibrated:
            ratio = " ".join(f"{a / b:.2f}" for a, b in zip(ours, calibrated))
            print(f"{'non-coplanar':<13}{sigma:>6}  {fmt(ours):>26}  {fmt(calibrated):>26}  "
                  f"{ratio}")
    print("targets (coplanar): ratios ≤ 1.05 median, 1.1 95th, 1.5 worst; nothing refused "
          "that OpenCV answers")
    print("4 coplanar points, alone (= OpenCV's findHomography of them: 4 points are fitted "
          "exactly) and with 4 lines of the plane; the points' s*(0.5) error:")
    print(f"{'lines':<13}{'σ px':>6}  {'4 points':>26}  {'4 points + 4 lines':>26}  ratios  "
          "refused")
    for length, sigma, alone, with_lines, refused in run_lines(args.url, args.scenes, args.seed):
        ratio = " ".join(f"{a / b:.2f}" for a, b in zip(with_lines, alone))
        print(f"{length:<13}{sigma:>6}  {fmt(alone):>26}  {fmt(with_lines):>26}  {ratio:<11} "
              f"{refused}")

    print("few points (K and normal_hint given); peer: OpenCV findHomography + the same "
          "path (coplanar, rotation), maximum likelihood (off the plane); seeds "
          f"{args.few_seeds or args.seed}:")
    print(f"{'target':<13}{'σ px':>6}  {'servopath':>26}  {'peer':>26}  ratios      refused")
    seeds = [int(v) for v in args.few_seeds.split(",")] if args.few_seeds else [args.seed]
    for name, sigma, ours, theirs, refused in run_few(args.url, args.scenes, seeds):
        ratio = " ".join(f"{a / b:.2f}" for a, b in zip(ours, theirs))
        print(f"{name:<13}{sigma:>6}  {fmt(ours):>26}  {fmt(theirs):>26}  {ratio:<11} {refused}")
    print("targets: no refusals; coplanar, rotation ≤ 1.05 / 1.1 / 1.5 × the peer; off the "
          "plane ≤ 1.2 / 1.25 / 2 ×")


if __name__ == "__main__":
    main()
