#!/usr/bin/env python3
"""Can anything relate two fragments of a walk? Checks outside the pipeline, scored against
the ground truth.

    python3 tools/eval/cross_fragment.py --scene DIR [--pairs N] [--features sift,asift]
                                         [--fpfh VOXEL_M,...] [--seeds K] [--bev] [--json]

The scene (`frames/`, `depth/`, `camera.json`, `gt/poses.json`) is split into fragments
where consecutive `timestamp_s` jump by more than 0.5 s; the first two are compared.

1. Overlap: for every cross pair of frames (every third frame of each fragment), the share
   of the second frame's depth points (every 8th pixel) that the true relative pose puts on
   the first frame's surface (within 5 % of its depth). The N pairs that overlap most are
   kept.
2. Local features on those pairs (OpenCV): SIFT (4000 keypoints) or ASIFT
   (`cv2.AffineFeature` over SIFT, for wide changes of view), Lowe's ratio test at 0.8,
   matches lifted to 3D through the sensor depth, RANSAC over 3-point rigid fits (2000
   samples, 5 cm inlier distance). Reported per pair: the matches, the best hypothesis's
   inliers and its error against the true relative pose, and how many of the matches the
   true pose itself supports (the share a matcher would have to find).
3. `--fpfh`: each fragment fused from every third frame with the *true* poses (the best
   fragment clouds there can be), FPFH features and RANSAC global registration, then
   point-to-plane ICP (Open3D), once per seed; the error of each result against the truth.

4. `--bev`: each fragment fused as in 3, levelled on its own floor (the lowest large plane
   within 30 degrees of the first frame's up, Open3D RANSAC) and rasterised top down (5 cm
   cells, points 0.15-2 m above the floor, counts capped at 5); the second fragment's
   raster is turned in 2-degree steps and cross-correlated with the first's (FFT). With both
   floors known the relative pose has four degrees of freedom: the best yaw and shift, and
   the truth's, are reported, and point-to-plane ICP started from the best is scored
   against the truth: between the fused fragments (5 cm), and between the two depth maps of
   each of the 5 cross pairs that overlap most (1 cm points, 10, 5 and 2.5 cm rounds).

A result within 5 degrees and 10 cm of the true relative pose counts as right.

Requires numpy, opencv-python-headless (tested 5.1.0) and, for --fpfh, open3d (0.20.0).
Bad input (missing directory, file or field) prints a message naming it and exits with 2.
"""
import argparse
import json
import math
import os
import sys


def fail(msg):
    print(f"error: {msg}", file=sys.stderr)
    sys.exit(2)


def load_scene(scene):
    def read(rel):
        path = os.path.join(scene, rel)
        try:
            with open(path) as f:
                return json.load(f)
        except OSError as e:
            fail(f"{path}: {e.strerror}")
        except json.JSONDecodeError as e:
            fail(f"{path}:{e.lineno}:{e.colno}: not JSON: {e.msg}")

    cam = read("camera.json")
    for k in ("fx", "fy", "cx", "cy", "width", "height"):
        if not isinstance(cam.get(k), (int, float)):
            fail(f"{scene}/camera.json: field `{k}` must be a number")
    frames = read("gt/poses.json").get("frames")
    if not isinstance(frames, list) or not frames:
        fail(f"{scene}/gt/poses.json: field `frames` must be a non-empty list")
    return cam, frames


def fragments(frames):
    out = [[0]]
    for k in range(1, len(frames)):
        dt = frames[k]["timestamp_s"] - frames[k - 1]["timestamp_s"]
        if dt > 0.5 or dt < 0:
            out.append([])
        out[-1].append(k)
    return out


def pose_error(np, got, truth):
    e = np.linalg.inv(truth) @ got
    angle = math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(e[:3, :3]) - 1) / 2))))
    return angle, float(np.linalg.norm(e[:3, 3]))


class Scene:
    def __init__(self, np, cv2, path, cam, frames):
        self.np, self.cv2, self.path, self.cam = np, cv2, path, cam
        self.world_from_camera = [np.array(f["world_from_camera"], dtype=float) for f in frames]
        self.scale = float(cam.get("depth_scale", 1000.0))

    def depth(self, i):
        path = os.path.join(self.path, "depth", f"{i:06d}.png")
        d = self.cv2.imread(path, self.cv2.IMREAD_UNCHANGED)
        if d is None:
            fail(f"{path}: cannot read the depth image")
        return d.astype(float) / self.scale

    def grey(self, i):
        for ext in ("jpg", "png"):
            path = os.path.join(self.path, "frames", f"{i:06d}.{ext}")
            if os.path.exists(path):
                return self.cv2.imread(path, self.cv2.IMREAD_GRAYSCALE)
        fail(f"{self.path}/frames: no frame {i:06d}.jpg or .png")

    def a_from_b(self, a, b):
        return self.np.linalg.inv(self.world_from_camera[a]) @ self.world_from_camera[b]

    def lift(self, uv, depth):
        np, c = self.np, self.cam
        u = np.clip(np.round(uv[:, 0]).astype(int), 0, depth.shape[1] - 1)
        v = np.clip(np.round(uv[:, 1]).astype(int), 0, depth.shape[0] - 1)
        z = depth[v, u]
        pts = np.stack([(uv[:, 0] - c["cx"]) / c["fx"] * z, (uv[:, 1] - c["cy"]) / c["fy"] * z, z], 1)
        return pts, z > 0.2

    def overlap(self, a, b):
        np = self.np
        db = self.depth(b)[::8, ::8]
        v, u = np.nonzero(db > 0.2)
        pts, _ = self.lift(np.stack([u * 8.0, v * 8.0], 1), self.depth(b))
        q = (self.a_from_b(a, b)[:3, :3] @ pts.T).T + self.a_from_b(a, b)[:3, 3]
        c, da = self.cam, self.depth(a)
        front = q[:, 2] > 0.2
        x = np.where(front, q[:, 0] / np.where(front, q[:, 2], 1) * c["fx"] + c["cx"], -1)
        y = np.where(front, q[:, 1] / np.where(front, q[:, 2], 1) * c["fy"] + c["cy"], -1)
        inside = front & (x >= 0) & (x < da.shape[1]) & (y >= 0) & (y < da.shape[0])
        za = np.zeros(len(q))
        za[inside] = da[y[inside].astype(int), x[inside].astype(int)]
        agree = inside & (np.abs(za - q[:, 2]) < 0.05 * q[:, 2])
        return float(agree.mean()) if len(q) else 0.0


def kabsch(np, p, q):
    mp, mq = p.mean(0), q.mean(0)
    u, _, vt = np.linalg.svd((p - mp).T @ (q - mq))
    d = np.eye(3)
    d[2, 2] = np.sign(np.linalg.det(vt.T @ u.T))
    r = vt.T @ d @ u.T
    t = np.eye(4)
    t[:3, :3], t[:3, 3] = r, mq - r @ mp
    return t


def match_pair(s, detector, cache, a, b, rng):
    np, cv2 = s.np, s.cv2
    for i in (a, b):
        if i not in cache:
            keys, desc = detector.detectAndCompute(s.grey(i), None)
            cache[i] = (np.array([k.pt for k in keys]).reshape(-1, 2), desc, s.depth(i))
    (ua, fa, da), (ub, fb, db) = cache[a], cache[b]
    row = {"a": a, "b": b, "matches": 0, "best_inliers": 0, "truth_supports": 0}
    if fa is None or fb is None or len(fa) < 2 or len(fb) < 2:
        return row
    good = [m for m, n in cv2.BFMatcher().knnMatch(fb, fa, k=2) if m.distance < 0.8 * n.distance]
    pb, okb = s.lift(ub[[m.queryIdx for m in good]].reshape(-1, 2), db)
    pa, oka = s.lift(ua[[m.trainIdx for m in good]].reshape(-1, 2), da)
    pa, pb = pa[oka & okb], pb[oka & okb]
    truth = s.a_from_b(a, b)
    row["matches"] = len(pa)
    if len(pa) < 3:
        return row
    moved = lambda t: np.linalg.norm((t[:3, :3] @ pb.T).T + t[:3, 3] - pa, axis=1) < 0.05
    row["truth_supports"] = int(moved(truth).sum())
    best = None
    for _ in range(2000):
        pick = rng.choice(len(pa), 3, replace=False)
        inl = moved(kabsch(np, pb[pick], pa[pick]))
        if best is None or inl.sum() > best.sum():
            best = inl
    row["best_inliers"] = int(best.sum())
    if best.sum() >= 3:
        rot, trans = pose_error(np, kabsch(np, pb[best], pa[best]), truth)
        row.update(rot_err_deg=round(rot, 1), trans_err_m=round(trans, 3), right=rot < 5 and trans < 0.10)
    return row


def fpfh(s, first, second, voxel, seeds):
    import open3d as o3d

    c = s.cam
    intr = o3d.camera.PinholeCameraIntrinsic(int(c["width"]), int(c["height"]), c["fx"], c["fy"], c["cx"], c["cy"])
    reg = o3d.pipelines.registration

    def cloud(idx):
        ref = s.np.linalg.inv(s.world_from_camera[idx[0]])
        pc = o3d.geometry.PointCloud()
        for i in idx:
            d = o3d.geometry.Image(s.depth(i).astype(s.np.float32))
            p = o3d.geometry.PointCloud.create_from_depth_image(d, intr, depth_scale=1.0, depth_trunc=4.0)
            pc += p.transform(ref @ s.world_from_camera[i]).voxel_down_sample(voxel)
        pc = pc.voxel_down_sample(voxel)
        pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=voxel * 2.5, max_nn=30))
        feat = reg.compute_fpfh_feature(pc, o3d.geometry.KDTreeSearchParamHybrid(radius=voxel * 5, max_nn=100))
        return pc, feat

    (pa, fa), (pb, fb) = cloud(first), cloud(second)
    truth = s.a_from_b(first[0], second[0])
    rows = []
    for seed in range(seeds):
        o3d.utility.random.seed(seed)
        checks = [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9), reg.CorrespondenceCheckerBasedOnDistance(voxel * 1.5)]
        r = reg.registration_ransac_based_on_feature_matching(
            pb, pa, fb, fa, True, voxel * 1.5, reg.TransformationEstimationPointToPoint(False), 3, checks,
            reg.RANSACConvergenceCriteria(400000, 0.999))
        icp = reg.registration_icp(pb, pa, voxel, r.transformation, reg.TransformationEstimationPointToPlane())
        rot, trans = pose_error(s.np, s.np.asarray(icp.transformation), truth)
        rows.append({"voxel_m": voxel, "seed": seed, "fitness": round(icp.fitness, 3),
                     "rot_err_deg": round(rot, 1), "trans_err_m": round(trans, 3), "right": rot < 5 and trans < 0.10})
    truth_fit = reg.evaluate_registration(pb, pa, voxel, truth)
    return rows, round(truth_fit.fitness, 3)


def bev(s, first, second, overlapping, step_deg=2, cell=0.05, extent=6.0):
    import open3d as o3d

    np, c = s.np, s.cam
    o3d.utility.random.seed(0)
    intr = o3d.camera.PinholeCameraIntrinsic(int(c["width"]), int(c["height"]), c["fx"], c["fy"], c["cx"], c["cy"])

    def levelled(idx):
        ref = np.linalg.inv(s.world_from_camera[idx[0]])
        pc = o3d.geometry.PointCloud()
        for i in idx:
            d = o3d.geometry.Image(s.depth(i).astype(np.float32))
            p = o3d.geometry.PointCloud.create_from_depth_image(d, intr, depth_scale=1.0, depth_trunc=4.0)
            pc += p.transform(ref @ s.world_from_camera[i]).voxel_down_sample(0.03)
        rest, up, floor = pc.voxel_down_sample(0.03), np.array([0.0, -1.0, 0.0]), None
        for _ in range(6):
            if len(rest.points) < 3:
                break
            plane, inl = rest.segment_plane(0.02, 3, 1000)
            n = np.array(plane[:3]) * (1 if np.dot(plane[:3], up) > 0 else -1)
            h = float((np.asarray(rest.points)[inl] @ n).mean())
            if n @ up > math.cos(math.radians(30)) and len(inl) > 2000 and (floor is None or h < floor[1]):
                floor = (n, h)
            rest = rest.select_by_index(inl, invert=True)
        if floor is None:
            fail("no floor plane found in a fragment")
        z = floor[0]
        x = np.cross([0.0, 0.0, 1.0] if abs(z[2]) < 0.9 else [1.0, 0.0, 0.0], z)
        x /= np.linalg.norm(x)
        t = np.eye(4)
        t[:3, :3], t[2, 3] = np.stack([x, np.cross(z, x), z]), -floor[1]
        pts = np.asarray(pc.points)
        return t, (t[:3, :3] @ pts.T).T + t[:3, 3], pc

    def raster(p):
        p = p[(p[:, 2] > 0.15) & (p[:, 2] < 2.0), :2]
        n = int(2 * extent / cell)
        ij = np.floor((p + extent) / cell).astype(int)
        ij = ij[(ij >= 0).all(1) & (ij < n).all(1)]
        g = np.zeros((n, n))
        np.add.at(g, (ij[:, 1], ij[:, 0]), 1)
        return np.minimum(g, 5)

    ta, pa, ca = levelled(first)
    tb, pb, cb = levelled(second)
    truth = ta @ s.a_from_b(first[0], second[0]) @ np.linalg.inv(tb)
    fa = np.fft.rfft2(raster(pa))
    n = int(2 * extent / cell)
    best = []
    for yaw in range(0, 360, step_deg):
        r = math.radians(yaw)
        q = pb.copy()
        q[:, :2] = pb[:, :2] @ np.array([[math.cos(r), math.sin(r)], [-math.sin(r), math.cos(r)]])
        corr = np.fft.irfft2(fa * np.conj(np.fft.rfft2(raster(q))), s=(n, n))
        k = np.unravel_index(np.argmax(corr), corr.shape)
        shift = [((k[1] + n // 2) % n - n // 2) * cell, ((k[0] + n // 2) % n - n // 2) * cell]
        best.append((float(corr[k]), yaw, shift))
    best.sort(key=lambda b: -b[0])
    true_yaw = math.degrees(math.atan2(truth[1, 0], truth[0, 0])) % 360
    rows = [{"score": round(sc), "yaw_deg": yaw, "shift_m": [round(v, 2) for v in sh],
             "yaw_err_deg": round((yaw - true_yaw + 180) % 360 - 180, 1),
             "shift_err_m": round(math.hypot(sh[0] - truth[0, 3], sh[1] - truth[1, 3]), 3)}
            for sc, yaw, sh in best[:5]]
    for r in rows:
        r["right"] = abs(r["yaw_err_deg"]) < 5 and r["shift_err_m"] < 0.10
    _, yaw, shift = best[0]
    start = np.eye(4)
    cy, sy = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))
    start[:2, :2], start[:2, 3] = [[cy, -sy], [sy, cy]], shift
    reg = o3d.pipelines.registration
    for pc in (ca, cb):
        pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=0.1, max_nn=30))
    icp = reg.registration_icp(cb, ca, 0.05, np.linalg.inv(ta) @ start @ tb,
                               reg.TransformationEstimationPointToPlane())
    rot, trans = pose_error(np, np.asarray(icp.transformation), s.a_from_b(first[0], second[0]))
    refined = {"rot_err_deg": round(rot, 2), "trans_err_m": round(trans, 3), "fitness": round(icp.fitness, 3),
               "right": rot < 5 and trans < 0.10}
    first_from_second = np.linalg.inv(ta) @ start @ tb

    def view(i):
        d = o3d.geometry.Image(s.depth(i).astype(np.float32))
        p = o3d.geometry.PointCloud.create_from_depth_image(d, intr, depth_scale=1.0, depth_trunc=4.0)
        p = p.voxel_down_sample(0.01)
        p.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=0.05, max_nn=30))
        return p

    pairs = []
    for a, b in overlapping[:5]:
        t = s.a_from_b(a, first[0]) @ first_from_second @ s.a_from_b(second[0], b)
        va, vb = view(a), view(b)
        for dist in (0.10, 0.05, 0.025):
            t = reg.registration_icp(vb, va, dist, t, reg.TransformationEstimationPointToPlane(),
                                     reg.ICPConvergenceCriteria(max_iteration=50)).transformation
        rot, trans = pose_error(np, np.asarray(t), s.a_from_b(a, b))
        pairs.append({"a": a, "b": b, "rot_err_deg": round(rot, 2), "trans_err_m": round(trans, 3),
                      "right": rot < 5 and trans < 0.10})
    floors = {"tilt_between_floors_deg": round(math.degrees(math.acos(min(1.0, truth[2, 2]))), 2),
              "height_between_floors_m": round(float(truth[2, 3]), 3)}
    return {"truth": {"yaw_deg": round(true_yaw, 1), "shift_m": [round(float(v), 3) for v in truth[:2, 3]], **floors},
            "best": rows, "icp_from_best": refined, "pair_icp_from_best": pairs}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", required=True)
    ap.add_argument("--pairs", type=int, default=12, help="cross pairs with the most overlap to match")
    ap.add_argument("--features", default="sift,asift", help="comma list of sift, asift (empty: none)")
    ap.add_argument("--fpfh", default="", help="comma list of voxel sizes in metres (empty: skip)")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--bev", action="store_true", help="levelled top-down correlation of the fragments")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    if not os.path.isdir(args.scene):
        fail(f"--scene {args.scene}: not a directory")
    import cv2
    import numpy as np

    cam, frames = load_scene(args.scene)
    parts = fragments(frames)
    if len(parts) < 2:
        fail(f"{args.scene}/gt/poses.json: the walk has one fragment (no timestamp jump over 0.5 s)")
    s = Scene(np, cv2, args.scene, cam, frames)
    first, second = parts[0][::3], parts[1][::3]
    ranked = sorted(((s.overlap(a, b), a, b) for a in first for b in second), reverse=True)
    out = {"fragments": [[p[0], p[-1]] for p in parts[:2]],
           "pairs": [{"a": a, "b": b, "overlap": round(o, 3)} for o, a, b in ranked[: args.pairs]]}
    rng = np.random.default_rng(0)
    for name in [f for f in args.features.split(",") if f]:
        if name == "sift":
            det = cv2.SIFT_create(4000)
        elif name == "asift":
            det = cv2.AffineFeature_create(cv2.SIFT_create(1500))
        else:
            fail(f"--features: unknown `{name}`, expected sift or asift")
        cache = {}
        out[name] = [match_pair(s, det, cache, p["a"], p["b"], rng) for p in out["pairs"]]
    if args.fpfh:
        out["fpfh"], out["fpfh_truth_fitness"] = [], {}
        for v in [float(x) for x in args.fpfh.split(",")]:
            rows, truth_fitness = fpfh(s, first, second, v, args.seeds)
            out["fpfh"] += rows
            out["fpfh_truth_fitness"][str(v)] = truth_fitness
    if args.bev:
        out["bev"] = bev(s, first, second, [(a, b) for _, a, b in ranked])
    print(json.dumps(out, indent=1 if args.json else None))


if __name__ == "__main__":
    main()
