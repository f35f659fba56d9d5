#!/usr/bin/env python3
"""Real detector matches: photographs rendered as textured planes, matched with SIFT,
sent to servopath as they come (duplicates included), against OpenCV on the same matches.

    bench/sift.sh                     # installs, builds, starts a pinned server, runs this
    python3 bench/sift.py --url http://127.0.0.1:8080 --scenes 40

Scenes (seeded): K (f 600–900 px, 640 × 480). One plane: a photograph bundled with
scikit-image on a plane tilted up to 25° from the desired view. Two planes: two
photographs on the faces of a convex corner of 90–120°, its edge near the image centre,
turned so that one face is often larger. The initial camera is rotated by 0.1–0.45 rad
and moved by 0.1–0.3 d*. Each view is rendered with cv2.warpPerspective, blurred
(Gaussian, σ 0.7 px) and given sensor noise (σ 2 grey levels). Matches: OpenCV SIFT, the
two nearest desired→initial neighbours and Lowe's ratio 0.8, sent as they come.

Truth: each desired keypoint's ray meets the true surface at X; a match is a true inlier
when its initial keypoint lies within 3 px of X's projection in the initial view. The
error is that of s*(0.5) against X's projection from the true optimal camera path at
t = 0.5, pooled over the true inliers of every scene.

servopath: `robust: {}`, K and `normal_hint`, with and without `plane_points` (three true
inliers far apart; on the smaller face for two planes). Peers, on the same matches: one
plane — cv2.findHomography(USAC_MAGSAC) as G0, planned by /collineation-path; two planes
— cv2.findEssentialMat(USAC_MAGSAC) + cv2.recoverPose, that pose planned by
/feature-trajectories (G0 = K(R + t nᵀ/d)K⁻¹ of the plane that holds most of its
triangulated inliers, epipole K t). Recall: the share of the true inliers each marks as inliers. Time:
servopath's whole request (HTTP, and the server's JSON parse and encoding) until the answer's
bytes are read, against OpenCV's estimation alone (findHomography, or findEssentialMat +
recoverPose), each scene's the median of `--rounds` (3) rounds alternating the two, and
their medians over the scenes of one run; beside it the server's own share (its
latency histogram on /metrics), the client's json.loads of the answer (not counted), and
the floor: the same body sent with `samples: 1`, refused once read and parsed, which is
HTTP and the request's JSON without the work; and the same request as CBOR both ways
(fewer bytes, binary floats: `cbor2`). One plane also prints servopath's time
against OpenCV's findHomography + findEssentialMat on the same matches: servopath tries
E on all of them to decide plane or parallax, which findHomography alone does not.
"""
import argparse
import json
import math
import os
import time
import urllib.error
import urllib.request

import cbor2
import cv2
import numpy as np
import skimage

# The scene conventions and the statistics of the noise benchmark, beside this file.
from noise import project, rodrigues, stats

W, H = 640, 480
PHOTOS = ["astronaut.png", "camera.png", "chelsea.png", "coffee.png", "rocket.jpg",
          "motorcycle_left.png", "coins.png", "hubble_deep_field.jpg", "page.png", "retina.jpg"]


def photo(name):
    path = os.path.join(os.path.dirname(skimage.__file__), "data", name)
    g = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
    scale = 900.0 / max(g.shape)
    return cv2.resize(g, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)


class Face:
    """A photograph on the rectangle origin + u·a + v·b (u, v in [0, 1]) of a plane."""

    def __init__(self, texture, origin, a, b):
        self.texture, self.origin, self.a, self.b = texture, origin, a, b
        n = np.cross(a, b)
        # Oriented as servopath's normals: n·X = d > 0 on the plane, seen from the desired camera.
        self.n = n / np.linalg.norm(n) * (1 if np.cross(a, b) @ origin > 0 else -1)

    def homography(self, k, r, t):
        """Texture pixel → image pixel for the camera x = K(R X + t)."""
        th, tw = self.texture.shape
        s = np.diag([1.0 / tw, 1.0 / th, 1.0])
        return k @ np.c_[r @ self.a, r @ self.b, r @ self.origin + t] @ s

    def hit(self, ray):
        """Where the desired camera's ray (through the origin) meets the face, or None."""
        den = self.n @ ray
        if abs(den) < 1e-9:
            return None
        lam = (self.n @ self.origin) / den
        if lam <= 0:
            return None
        x = lam * ray
        rel = x - self.origin
        m = np.c_[self.a, self.b]
        uv = np.linalg.lstsq(m, rel, rcond=None)[0]
        return x if np.all((uv >= 0) & (uv <= 1)) else None

    def faces(self, center):
        """Whether the face turns its textured side to a camera at `center`, steeply."""
        mid = self.origin + 0.5 * (self.a + self.b)
        view = center - mid
        return abs(self.n @ view) / np.linalg.norm(view) > math.cos(math.radians(70))


def render(faces, k, r, t, rng):
    img = np.zeros((H, W), np.float64)
    for f in faces:
        h = f.homography(k, r, t)
        img += cv2.warpPerspective(f.texture.astype(np.float64), h, (W, H),
                                   flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    img = cv2.GaussianBlur(img, (0, 0), 0.7) + rng.normal(scale=2.0, size=img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


def random_scene(rng, two_planes, textures):
    """K, the faces (desired frame), the initial pose (r0, b0) and the scene depth d."""
    while True:
        f = rng.uniform(600, 900)
        k = np.array([[f, 0, W / 2], [0, f, H / 2], [0, 0, 1.0]])
        d = rng.uniform(1.0, 2.0)
        half_w, half_h = 0.5 * d * W / f, 0.5 * d * H / f
        if not two_planes:
            tilt = rodrigues(_unit(rng) * rng.uniform(0, 0.44))
            a, b = tilt @ np.array([2.4 * half_w, 0, 0]), tilt @ np.array([0, 2.4 * half_h, 0])
            origin = np.array([0, 0, d]) - 0.5 * (a + b)
            tex = textures[rng.integers(len(textures))]
            faces = [Face(tex, origin, a, b)]
        else:
            gamma = math.radians(rng.uniform(90, 120))
            turn = rodrigues([0, rng.uniform(-0.3, 0.3), 0])
            edge = np.array([rng.uniform(-0.2, 0.2) * half_w, 0, d])
            up = turn @ np.array([0, 2.4 * half_h, 0])
            left = turn @ np.array([-math.sin(gamma / 2), 0, math.cos(gamma / 2)]) * 1.6 * half_w
            right = turn @ np.array([math.sin(gamma / 2), 0, math.cos(gamma / 2)]) * 1.6 * half_w
            bottom = edge - 0.5 * up
            i, j = rng.choice(len(textures), 2, replace=False)
            faces = [Face(textures[i], bottom + left, -left, up), Face(textures[j], bottom, right, up)]
        r0 = _unit(rng) * rng.uniform(0.1, 0.45)
        b0 = _unit(rng) * rng.uniform(0.1, 0.3) * d
        # The initial camera keeps looking at the target: turn back towards it.
        r_init = rodrigues(r0)
        centre_init = -r_init.T @ b0
        if all(fc.faces(np.zeros(3)) and fc.faces(centre_init) for fc in faces):
            target = (r_init @ np.array([0, 0, d]) + b0)
            if target[2] > 0 and abs(target[0] / target[2]) * f < 0.3 * W \
                    and abs(target[1] / target[2]) * f < 0.3 * H:
                return k, faces, r0, b0, d


def _unit(rng):
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def sift_matches(sift, desired_img, initial_img):
    kd, dd = sift.detectAndCompute(desired_img, None)
    ki, di = sift.detectAndCompute(initial_img, None)
    if dd is None or di is None or len(ki) < 2:
        return np.zeros((0, 2)), np.zeros((0, 2))
    pairs = cv2.BFMatcher(cv2.NORM_L2).knnMatch(dd, di, k=2)
    good = [p[0] for p in pairs if len(p) == 2 and p[0].distance < 0.8 * p[1].distance]
    desired = np.array([kd[m.queryIdx].pt for m in good], dtype=float).reshape(-1, 2)
    initial = np.array([ki[m.trainIdx].pt for m in good], dtype=float).reshape(-1, 2)
    return desired, initial


def truth(k, faces, r0, b0, desired, initial):
    """Per match: the 3-D point of its desired keypoint (NaN where the ray meets nothing),
    which face, and whether it is a true inlier."""
    k_inv = np.linalg.inv(k)
    xs, face_of = np.full((len(desired), 3), np.nan), np.full(len(desired), -1)
    for i, u in enumerate(desired):
        ray = k_inv @ np.array([u[0], u[1], 1.0])
        hits = [(fi, x) for fi, f in enumerate(faces) if (x := f.hit(ray)) is not None]
        if hits:
            fi, x = min(hits, key=lambda h: h[1][2])
            xs[i], face_of[i] = x, fi
    ok = face_of >= 0
    p0 = np.full((len(desired), 2), np.nan)
    p0[ok] = project(k, r0, b0, xs[ok], 0.0)
    inlier = ok & (np.linalg.norm(np.nan_to_num(p0, nan=1e9) - initial, axis=1) < 3.0)
    return xs, face_of, inlier


def spread(indices, desired, count=3):
    """`count` of `indices` far apart in the desired image (farthest-point order)."""
    chosen = [indices[np.argmin(desired[indices, 0])]]
    while len(chosen) < count:
        dist = np.min(np.linalg.norm(desired[indices][:, None] - desired[chosen][None], axis=2),
                      axis=1)
        chosen.append(indices[int(np.argmax(dist))])
    return [int(i) for i in chosen]


def send(url, path, body, cbor=False):
    """The answer's bytes (None on an error status, then with the error's JSON) and the
    wall time of the request: HTTP, the server's work, reading the body. The body is
    encoded beforehand: as JSON, or with `cbor` as CBOR both ways (fewer bytes, binary
    floats)."""
    if cbor:
        data, headers = cbor2.dumps(body), {"content-type": "application/cbor",
                                            "accept": "application/cbor"}
    else:
        data, headers = json.dumps(body).encode(), {"content-type": "application/json"}
    req = urllib.request.Request(url + path, data=data, headers=headers)
    start = time.perf_counter()
    try:
        with urllib.request.urlopen(req) as r:
            raw = r.read()
        return raw, None, time.perf_counter() - start
    except urllib.error.HTTPError as e:
        return None, (e.code, json.load(e)), time.perf_counter() - start


def post(url, path, body):
    """The answer, {"refused": status} on an error status, and the request's wall time
    (`send`)."""
    raw, error, elapsed = send(url, path, body)
    if raw is None:
        return {"refused": error[0], "detail": error[1].get("detail")}, elapsed
    return json.loads(raw), elapsed


def server_seconds(url, route="/feature-trajectories"):
    """The server's own time on `route` so far: the sum of its latency histogram (from
    the body's first byte read to the answer encoded) over /metrics."""
    text = urllib.request.urlopen(url + "/metrics").read().decode()
    prefix = f'servopath_http_request_duration_seconds_sum{{route="{route}"'
    return sum(float(line.split()[-1]) for line in text.splitlines() if line.startswith(prefix))


def homography_peer(url, k, n, desired, initial):
    g0, mask = cv2.findHomography(desired, initial, cv2.USAC_MAGSAC)
    if g0 is None:
        return None, None
    c, _ = post(url, "/collineation-path", {"g0": g0.tolist(), "k": k.tolist(),
                                            "normal_hint": n.tolist(), "samples": 3})
    if "refused" in c:
        return None, None
    g = np.array(c["samples"][1]["g"])
    h = (g @ np.c_[desired, np.ones(len(desired))].T).T
    return h[:, :2] / h[:, 2:3], mask.ravel().astype(bool)


def dominant_plane(x, iterations=200, seed=7):
    """The plane (n, d), n·X = d > 0, that holds the most of the points `x` within 0.5 %
    of their median depth (a face of the target: a plane fitted to all of a corner's points
    can pass near the camera), refitted to them by least squares."""
    rng = np.random.default_rng(seed)
    tol = 0.005 * np.median(x[:, 2])
    best = None
    for _ in range(iterations):
        a, b, c = x[rng.choice(len(x), 3, replace=False)]
        n = np.cross(b - a, c - a)
        if np.linalg.norm(n) == 0:
            continue
        n /= np.linalg.norm(n)
        held = np.abs(x @ n - n @ a) < tol
        if best is None or held.sum() > best.sum():
            best = held
    centre = x[best].mean(axis=0)
    n = np.linalg.svd(x[best] - centre)[2][-1]
    if n @ centre < 0:
        n = -n
    return n, n @ centre


def essential_peer(url, k, desired, initial):
    """OpenCV's calibrated pose, planned by servopath through a G0 and an epipole of it."""
    e, mask = cv2.findEssentialMat(desired, initial, k, method=cv2.USAC_MAGSAC)
    if e is None:
        return None, None
    _, r, t, pose_mask = cv2.recoverPose(e[:3], desired, initial, k, mask=mask.copy())
    inl = mask.ravel().astype(bool)
    p_desired = k @ np.c_[np.eye(3), np.zeros(3)]
    x = cv2.triangulatePoints(p_desired, k @ np.c_[r, t], desired[inl].T, initial[inl].T)
    x = (x[:3] / x[3]).T
    n, dist = dominant_plane(x)
    k_inv = np.linalg.inv(k)
    g0 = k @ (r + np.outer(t.ravel(), n) / dist) @ k_inv
    e0 = k @ t.ravel()
    points = [{"initial": a.tolist(), "desired": b.tolist()} for a, b in zip(initial, desired)]
    c, _ = post(url, "/feature-trajectories", {
        "points": points, "k": k.tolist(), "g0": g0.tolist(),
        "epipole": (e0 / np.abs(e0).max()).tolist(), "normal_hint": n.tolist(),
        "samples": 3, "robust": {}})
    if "refused" in c:
        return None, None
    return np.array(c["samples"][1]["points"]), inl


def timing(url, body, k, desired, initial, two_planes, rounds):
    """One scene's times, medians of `rounds` alternating rounds: servopath's request
    (`ours`), the server's own share of it (`server`), the client's json.loads of the
    answer (`parse`, not counted), the floor (`floor`: the same body with `samples: 1`,
    refused once read and parsed), the request as CBOR both ways (`cbor`), OpenCV's
    estimation (`peer`: findHomography, or findEssentialMat + recoverPose) and, for one
    plane, OpenCV's findHomography + findEssentialMat (`decide`: like for like, the
    plane-or-parallax decision servopath also makes by trying E on every match)."""
    def homography():
        cv2.findHomography(desired, initial, cv2.USAC_MAGSAC)

    def essential():
        e, mask = cv2.findEssentialMat(desired, initial, k, method=cv2.USAC_MAGSAC)
        return e, mask

    def pose():
        e, mask = essential()
        if e is not None:
            cv2.recoverPose(e[:3], desired, initial, k, mask=mask.copy())

    def both():
        homography()
        essential()

    peers = {"peer": pose} if two_planes else {"peer": homography, "decide": both}
    t = {key: [] for key in ["ours", "server", "parse", "floor", "cbor", *peers]}
    for _ in range(rounds):
        before = server_seconds(url)
        raw, _, elapsed = send(url, "/feature-trajectories", body)
        t["server"].append(server_seconds(url) - before)
        t["ours"].append(elapsed)
        start = time.perf_counter()
        json.loads(raw or b"{}")
        t["parse"].append(time.perf_counter() - start)
        t["floor"].append(post(url, "/feature-trajectories", dict(body, samples=1))[1])
        t["cbor"].append(send(url, "/feature-trajectories", body, cbor=True)[2])
        for key, peer in peers.items():
            start = time.perf_counter()
            peer()
            t[key].append(time.perf_counter() - start)
    return {key: float(np.median(v)) for key, v in t.items()}


def run(url, scenes, seed, two_planes, log=None, dump=None, rounds=3):
    rng = np.random.default_rng(seed + (1 if two_planes else 0))
    textures = [photo(p) for p in PHOTOS]
    sift = cv2.SIFT_create()
    out = {"ours": [], "ours_pp": [], "peer": [], "recall": [], "recall_pp": [], "recall_peer": [],
           "t_ours": [], "t_server": [], "t_parse": [], "t_floor": [], "t_peer": [],
           "t_decide": [], "t_cbor": [],
           "refused": 0, "refused_pp": 0, "refused_peer": 0,
           "matches": [], "duplicates": [], "wrong": []}
    for s in range(scenes):
        k, faces, r0, b0, d = random_scene(rng, two_planes, textures)
        desired_img = render(faces, k, np.eye(3), np.zeros(3), rng)
        initial_img = render(faces, k, rodrigues(r0), b0, rng)
        desired, initial = sift_matches(sift, desired_img, initial_img)
        xs, face_of, inlier = truth(k, faces, r0, b0, desired, initial)
        sizes = [np.sum(inlier & (face_of == fi)) for fi in range(len(faces))]
        if min(sizes) < 12:
            continue  # too few matches on a face for the scene to be what its row says
        out["matches"].append(len(desired))
        out["wrong"].append(1 - inlier.mean())
        out["duplicates"].append(len(desired) - len(np.unique(desired, axis=0)))
        target = project(k, r0, b0, xs[inlier], 0.5)
        small = int(np.argmin(sizes)) if two_planes else 0
        large = int(np.argmax(sizes))
        n = faces[large].n
        points = [{"initial": a.tolist(), "desired": b.tolist()} for a, b in zip(initial, desired)]
        base = {"points": points, "k": k.tolist(), "normal_hint": n.tolist(), "samples": 3,
                "robust": {}}
        pp = spread(np.flatnonzero(inlier & (face_of == small)), desired)
        if dump:
            with open(f"{dump}/{'two' if two_planes else 'one'}-{s}.json", "w") as fh:
                json.dump(base, fh)
        with_pp = dict(base, plane_points=pp, normal_hint=faces[small].n.tolist())
        if dump:
            with open(f"{dump}/{'two' if two_planes else 'one'}-{s}-pp.json", "w") as fh:
                json.dump(with_pp, fh)
        answered = True
        for key, body in (("", base), ("_pp", with_pp)):
            a, _ = post(url, "/feature-trajectories", body)
            if "refused" in a:
                if key == "":
                    answered = False
                out["refused" + key] += 1
                if log:
                    print(f"scene {s}{key}: refused {a}", file=log)
                continue
            got = np.array(a["samples"][1]["points"])[inlier]
            out["ours" + key].extend(np.linalg.norm(got - target, axis=1))
            if log:
                print(f"scene {s}{key}: worst {np.linalg.norm(got - target, axis=1).max():.3g} px, "
                      f"plane {a['plane']}, test {a['plane_evidence']['statistic']:.3g}, "
                      f"robust {a['robust']}", file=log)
            marked = np.array(a["inliers"], dtype=bool)
            out["recall" + key].append((marked & inlier).sum() / inlier.sum())
        if two_planes:
            got, mask = essential_peer(url, k, desired, initial)
        else:
            got, mask = homography_peer(url, k, n, desired, initial)
        if answered:  # times of answers only: a refusal is the floor
            for key, t in timing(url, base, k, desired, initial, two_planes, rounds).items():
                out["t_" + key].append(t)
        if got is None:
            out["refused_peer"] += 1
            continue
        out["peer"].extend(np.linalg.norm(got[inlier] - target, axis=1))
        out["recall_peer"].append((mask & inlier).sum() / inlier.sum())
        if log:
            print(f"scene {s}: {len(desired)} matches, faces {sizes}, peer worst "
                  f"{max(np.linalg.norm(got[inlier] - target, axis=1)):.3g} px", file=log)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--url", default="http://127.0.0.1:8080")
    ap.add_argument("--scenes", type=int, default=40)
    ap.add_argument("--seed", type=int, default=2001)
    ap.add_argument("--verbose", action="store_true")
    ap.add_argument("--dump", help="a directory to write each scene's request into")
    ap.add_argument("--rounds", type=int, default=3,
                    help="alternating timing rounds a scene (its times are their medians)")
    args = ap.parse_args()
    import sys
    fmt = lambda s: " / ".join(f"{v:.3g}" for v in s)
    print(f"SIFT matches, {args.scenes} scenes per row (seed {args.seed}); s*(0.5) error of the "
          "true inliers, px: median / 95th / worst")
    for two in (False, True):
        o = run(args.url, args.scenes, args.seed, two, sys.stderr if args.verbose else None,
                args.dump, args.rounds)
        name = "two planes" if two else "one plane"
        peer = "findEssentialMat(USAC_MAGSAC)" if two else "findHomography(USAC_MAGSAC)"
        print(f"{name}: {len(o['matches'])} scenes, matches median {np.median(o['matches']):.0f} "
              f"(min {min(o['matches'])}, max {max(o['matches'])}), repeated positions "
              f"{np.median(np.array(o['duplicates']) / np.array(o['matches'])):.1%}, "
              f"wrong {np.median(o['wrong']):.1%}")
        peer_s = stats(o["peer"])
        for label, key in (("servopath", ""), ("+ plane_points", "_pp")):
            ours = stats(o["ours" + key])
            ratio = " ".join(f"{a / b:.2f}" for a, b in zip(ours, peer_s))
            print(f"  {label:<15} {fmt(ours):>24}  ratios {ratio:<15} recall "
                  f"{np.mean(o['recall' + key]):.3f}  refused {o['refused' + key]}")
        print(f"  {peer:<15} {fmt(peer_s):>24}  {'':<22} recall {np.mean(o['recall_peer']):.3f}"
              f"  refused {o['refused_peer']}")
        t_ours, t_peer = np.median(o["t_ours"]), np.median(o["t_peer"])
        print(f"  time: servopath's request / OpenCV's estimation, medians "
              f"{t_ours * 1e3:.1f} ms / {t_peer * 1e3:.1f} ms = {t_ours / t_peer:.2f}; of the "
              f"request, the server's own {np.median(o['t_server']) * 1e3:.1f} ms "
              f"(= {np.median(o['t_server']) / t_peer:.2f} × OpenCV's); the client's "
              f"json.loads of the answer, not counted, {np.median(o['t_parse']) * 1e3:.1f} ms; "
              f"the floor (the same body refused once parsed) {np.median(o['t_floor']) * 1e3:.1f} ms "
              f"(= {np.median(o['t_floor']) / t_peer:.2f} × OpenCV's)")
        t_cbor = np.median(o["t_cbor"])
        print(f"  the same request as CBOR, both ways: {t_cbor * 1e3:.1f} ms = "
              f"{t_cbor / t_peer:.2f} × OpenCV's ({t_cbor / t_ours:.2f} × the JSON request)")
        if o["t_decide"]:
            t_decide = np.median(o["t_decide"])
            print(f"  like for like (not the target): OpenCV's findHomography + "
                  f"findEssentialMat, the plane-or-parallax decision servopath also makes, "
                  f"{t_decide * 1e3:.1f} ms; servopath's request / it {t_ours / t_decide:.2f}, "
                  f"the server's own / it {np.median(o['t_server']) / t_decide:.2f}")
    print("targets: ratios ≤ 1.1 / 1.25 / 2; recall ≥ 0.95 × the peer's; no more refusals; "
          "time ≤ 1.5 ×")


if __name__ == "__main__":
    main()
