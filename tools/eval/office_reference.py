#!/usr/bin/env python3
"""Reference objects for the real `office` RGB-D walk, measured from its own depth.

    python3 tools/eval/office_reference.py --scene ../shared/data/real/office \
        --out data/real-reference/office/objects.json [--views /tmp/office-views]

1. Fusion: every depth frame is back-projected with camera.json (every 2nd pixel in u and
   v, depth in (0, 4] m, pixels at depth discontinuities dropped: see edge_mask) and mapped
   into the world by gt/poses.json (world_from_camera). Each point keeps its colour, its
   frame and a normal from its grid neighbours.
2. Floor: RANSAC planes whose normal is within 20 degrees of the mean camera up (-y of the
   cameras); of the planes with at least 30 % of the best plane's support, the lowest along
   up is the floor; it is refined by least squares on its 2 cm inliers.
3. Levelled frame `reference_from_world`: z = floor normal (up), floor plane at z = 0;
   x = the dominant vertical-surface (wall / partition) direction, the peak of the
   histogram of horizontal normal angles modulo 90 degrees, taking of the four candidate
   axes the one nearest to frame 0's horizontal viewing direction; y = z cross x; origin =
   frame 0's camera centre dropped onto the floor plane.
4. Local floor: the fused floor is not exactly planar (a few cm higher far from the
   cameras), so a floor height map (median z of floor-like points per 0.2 m cell) is used
   to drop floor points, and each object's box bottom is the median floor height around it.
5. Objects: REGIONS below are chosen by hand from the views and the colour frames, each a
   polygon in the levelled x-y plane plus a z range. Per region: crop; drop points less
   than FLOOR_DROP_M above the local floor; drop 3 cm voxels with fewer than
   MIN_VOXEL_POINTS points or seen by fewer than MIN_VOXEL_FRAMES frames; keep the largest
   6-connected group of voxels (or every group above group_frac of it). Box: yaw from the
   minimum-area footprint rectangle (see min_area_yaw), extents along the box axes from
   the LOW_PCT to the HIGH_PCT percentile of the kept points, z from the local floor to the
   TOP_PCT percentile of z (desks: to the median z of their worksurface band). Box local x
   is the longer footprint side.
6. `frames_visible`: frames that contribute at least VISIBLE_MIN_POINTS kept points;
   `fragments`: 0 for frames 0-49, 1 for frames 50-99.

With --views DIR the script also writes check images (not part of the output): top-down
and side views of the levelled cloud with a grid and the boxes, one image per object
(kept points in colour, cropped-and-dropped points in red), and colour frames with the
boxes projected. The JSON is the same with or without it.
"""
import argparse
import json
import math
import os

import numpy as np
from PIL import Image, ImageDraw

PIXEL_STEP = 2
MAX_DEPTH_M = 4.0
EDGE_MIN_M = 0.03
EDGE_REL = 0.01
FRAGMENT_LEN = 50
FLOOR_DROP_M = 0.04
FLOOR_CELL_M = 0.2
FLOOR_BAND_M = 0.10
FLOOR_RING_M = 0.30
VOXEL_M = 0.03
MIN_VOXEL_POINTS = 8
MIN_VOXEL_FRAMES = 3
VISIBLE_MIN_POINTS = 50
LOW_PCT, HIGH_PCT, TOP_PCT = 0.2, 99.8, 99.8
SEED = 0

# ---------------------------------------------------------------------------------------
# Hand-chosen part: one region per object, in the levelled frame (metres).
# "poly": x-y polygon (counter-clockwise or clockwise), "z": [z_min, z_max].
# Chosen by looking at the top-down / side views (--views) and the colour frames.
# ---------------------------------------------------------------------------------------
REGIONS = [
    # Office chairs (green seat, white back). chair_1: the one in front of the cubicle
    # nearest the bins; chair_2 / chair_3: in the next two cubicles along +y.
    {"name": "chair_1", "label": "chair",
     "poly": [[1.95, -0.75], [2.8, -0.75], [2.8, 0.2], [1.95, 0.2]], "z": [0.0, 1.4]},
    {"name": "chair_2", "label": "chair", "partial": True,
     "note": "pushed in under desk_2, whose top hides its front; the footprint is a lower "
             "bound (chair_1, the same model seen all round, measures 0.66 x 0.66)",
     "poly": [[2.55, 0.35], [3.3, 0.35], [3.3, 1.22], [2.55, 1.22]], "z": [0.0, 1.4]},
    {"name": "chair_3", "label": "chair", "partial": True,
     "note": "seen from behind and one side at ~3 m; the footprint is a lower bound",
     "poly": [[2.62, 1.42], [3.3, 1.42], [3.3, 2.3], [2.62, 2.3]], "z": [0.0, 1.05]},
    # Cubicle worksurfaces. Each spans its cubicle from side panel to side panel and meets
    # the back panel. Panel faces, measured above the desks: sides at y = -0.77, 0.20 (its
    # far face unseen, taken as + 0.05), 1.31 (far face + 0.05), 2.35; backs at x = 3.79,
    # 3.90, 3.86. The polygon runs 2 cm inside those faces; over the first 0.2 m in front of
    # the front edge (x < 3.25) it keeps 6 cm from the side faces, so that the noise of the
    # panel faces (+-2-4 cm) in front of the desk does not stretch the front edge. The z
    # range is a band around the top (z ~ 0.69); the box top is the median height of the
    # kept points (the worksurface level) and the box runs down to the floor.
    {"name": "desk_1", "label": "desk", "also": ["dining table", "table"], "top": "median",
     "poly": [[3.0, -0.71], [3.25, -0.71], [3.25, -0.75], [3.77, -0.75], [3.77, 0.16],
              [3.25, 0.16], [3.25, 0.12], [3.0, 0.12]], "z": [0.62, 0.78]},
    {"name": "desk_2", "label": "desk", "also": ["dining table", "table"], "top": "median",
     "poly": [[3.0, 0.31], [3.25, 0.31], [3.25, 0.27], [3.88, 0.27], [3.88, 1.29],
              [3.25, 1.29], [3.25, 1.25], [3.0, 1.25]], "z": [0.62, 0.78]},
    # Seen only from one side, past chair_3 and the panel in front of it: mostly the part
    # near the far side panel.
    {"name": "desk_3", "label": "desk", "also": ["dining table", "table"], "top": "median",
     "partial": True,
     "note": "only the part near the far side panel is seen; width and depth are lower "
             "bounds, the top height is measured",
     "poly": [[3.2, 1.38], [3.84, 1.38], [3.84, 2.33], [3.2, 2.33]], "z": [0.62, 0.78]},
    # Brown upholstered armchair / couch next to the start of the walk, seen from behind and
    # above: the back of the backrest (y ~ 0.65) and, past the part it hides, the seat and
    # the arm at +x. Both voxel groups are kept (group_frac). Its -x end is outside the
    # views (the frustum cuts it), so the size is a lower bound.
    {"name": "couch_1", "label": "couch", "also": ["chair", "armchair", "sofa"],
     "partial": True, "group_frac": 0.2,
     "note": "seen from behind and above; its -x end is outside every frame, so the length "
             "is a lower bound",
     "poly": [[0.5, 0.5], [1.8, 0.5], [1.8, 1.5], [0.5, 1.5]], "z": [0.0, 1.2]},
    # Blue recycling bin against the wall beyond the cubicles (wall face at x ~ 3.70; the
    # polygon stops short of it). Seen from the front and above: front face and lid.
    {"name": "bin_1", "label": "bin", "also": ["trash can", "recycling bin"],
     "note": "its back against the wall is not seen; the depth comes from the lid",
     "poly": [[3.3, -1.85], [3.68, -1.85], [3.68, -1.15], [3.3, -1.15]], "z": [0.0, 1.2]},
]

# Objects seen in the colour frames but not measured (not enough depth).
NOT_MEASURED = [
    {"what": "second bin (dark blue, open top) beside bin_1 at about x 3.5, y -2.1",
     "why": "beyond 4 m from fragment 0's cameras and outside fragment 1's view: a few "
            "hundred points from 4 frames"},
    {"what": "possible fourth office chair in the next cubicle along +y (y > 2.4), at the "
             "left edge of frames ~25-35",
     "why": "only a sliver of it near 4 m"},
]


# ------------------------------------------------------------------------------ loading

def load_scene(scene):
    with open(os.path.join(scene, "camera.json")) as f:
        cam = json.load(f)
    with open(os.path.join(scene, "gt", "poses.json")) as f:
        poses = json.load(f)
    frames = sorted(poses["frames"], key=lambda fr: fr["index"])
    T = np.array([fr["world_from_camera"] for fr in frames], dtype=np.float64)
    return cam, [fr["index"] for fr in frames], T


def edge_mask(D):
    """Pixels at depth discontinuities, where the sensor mixes foreground and background
    ("flying pixels"): any of the 8 neighbours missing or farther than
    max(EDGE_MIN_M, EDGE_REL * d^2) in depth, grown by one pixel."""
    H, W = D.shape
    pad = np.pad(D, 1)
    thr = np.maximum(EDGE_MIN_M, EDGE_REL * D * D)
    edge = np.zeros((H, W), dtype=bool)
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            if di or dj:
                nb = pad[1 + di:1 + di + H, 1 + dj:1 + dj + W]
                edge |= (nb <= 0) | (np.abs(nb - D) > thr)
    pe = np.pad(edge, 1)
    grown = np.zeros_like(edge)
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            grown |= pe[1 + di:1 + di + H, 1 + dj:1 + dj + W]
    return grown


def fuse(scene, cam, indices, T):
    """World points, colours, frame indices and world normals of all frames."""
    fx, fy, cx, cy = cam["fx"], cam["fy"], cam["cx"], cam["cy"]
    scale = cam["depth_scale"]
    pts, cols, fids, nrms = [], [], [], []
    for k, idx in enumerate(indices):
        depth = np.asarray(Image.open(os.path.join(scene, "depth", "%06d.png" % idx)))
        rgb = np.asarray(Image.open(os.path.join(scene, "frames", "%06d.jpg" % idx)).convert("RGB"))
        D = depth.astype(np.float64) / scale
        edge = edge_mask(D)[::PIXEL_STEP, ::PIXEL_STEP]
        d = D[::PIXEL_STEP, ::PIXEL_STEP]
        c = rgb[::PIXEL_STEP, ::PIXEL_STEP]
        vv, uu = np.mgrid[0:depth.shape[0]:PIXEL_STEP, 0:depth.shape[1]:PIXEL_STEP]
        X = np.stack([(uu - cx) * d / fx, (vv - cy) * d / fy, d], axis=-1)
        # Normals from the cross product of neighbouring grid differences.
        du = np.zeros_like(X)
        dv = np.zeros_like(X)
        du[:, :-1] = X[:, 1:] - X[:, :-1]
        dv[:-1, :] = X[1:, :] - X[:-1, :]
        n = np.cross(du, dv)
        nn = np.linalg.norm(n, axis=-1, keepdims=True)
        n = n / np.maximum(nn, 1e-12)
        ok = (d > 0) & (d <= MAX_DEPTH_M) & ~edge
        Xo = X[ok]
        R, t = T[k, :3, :3], T[k, :3, 3]
        pts.append(Xo @ R.T + t)
        cols.append(c[ok])
        fids.append(np.full(len(Xo), k, dtype=np.int32))
        # A normal is kept only where both neighbours are valid and close in depth.
        dn = np.zeros_like(d)
        dn[:-1, :-1] = np.maximum(np.abs(d[:-1, 1:] - d[:-1, :-1]), np.abs(d[1:, :-1] - d[:-1, :-1]))
        good = np.zeros_like(ok)
        good[:-1, :-1] = ok[:-1, :-1] & ok[:-1, 1:] & ok[1:, :-1]
        good &= dn < 0.02 * np.maximum(d, 0.5)
        nw = n @ R.T
        nw[~good] = np.nan
        nrms.append(nw[ok])
    return (np.concatenate(pts), np.concatenate(cols), np.concatenate(fids),
            np.concatenate(nrms))


# ------------------------------------------------------------------------------ floor

def plane_from(p3):
    n = np.cross(p3[1] - p3[0], p3[2] - p3[0])
    ln = np.linalg.norm(n)
    if ln < 1e-9:
        return None
    n = n / ln
    return n, -float(n @ p3[0])


def ransac_planes(pts, up, rng, iters=600, thr=0.02, max_angle_deg=20.0, n_planes=4):
    """Up to n_planes near-horizontal planes, each found after removing the previous inliers."""
    cos_max = math.cos(math.radians(max_angle_deg))
    left = pts
    planes = []
    for _ in range(n_planes):
        if len(left) < 1000:
            break
        best = None
        sample = left[rng.choice(len(left), size=min(len(left), 200000), replace=False)]
        for _ in range(iters):
            pl = plane_from(sample[rng.choice(len(sample), 3, replace=False)])
            if pl is None:
                continue
            n, d = pl
            if n @ up < 0:
                n, d = -n, -d
            if n @ up < cos_max:
                continue
            cnt = int(np.count_nonzero(np.abs(sample @ n + d) < thr))
            if best is None or cnt > best[0]:
                best = (cnt, n, d)
        if best is None:
            break
        _, n, d = best
        inl = np.abs(left @ n + d) < thr
        planes.append((int(inl.sum()), n, d))
        left = left[~inl]
    return planes


def refine_plane(pts, n, d, thr=0.02, rounds=3):
    for _ in range(rounds):
        inl = pts[np.abs(pts @ n + d) < thr]
        c = inl.mean(axis=0)
        _, _, vt = np.linalg.svd(inl - c, full_matrices=False)
        m = vt[2]
        if m @ n < 0:
            m = -m
        n, d = m, -float(m @ c)
    inl = pts[np.abs(pts @ n + d) < thr]
    rmse = float(np.sqrt(np.mean((inl @ n + d) ** 2)))
    return n, d, rmse, len(inl)


def fit_floor(pts, up, rng):
    planes = ransac_planes(pts, up, rng)
    top = max(p[0] for p in planes)
    # Height of the plane along up at the cloud centre: the lowest well-supported one.
    c = pts.mean(axis=0)
    cand = [p for p in planes if p[0] >= 0.3 * top]
    cnt, n, d = min(cand, key=lambda p: float(p[1] @ c + p[2]) * -1.0)
    return refine_plane(pts, n, d)


# ------------------------------------------------------------------------------ levelled frame

def wall_angle(nrm_h):
    """Peak of horizontal normal angles modulo 90 degrees (radians, in [0, pi/2))."""
    a = np.mod(np.arctan2(nrm_h[:, 1], nrm_h[:, 0]), math.pi / 2)
    hist, edges = np.histogram(a, bins=90, range=(0, math.pi / 2))
    # Circular smoothing over 3 bins, then a circular mean around the peak.
    sm = hist + np.roll(hist, 1) + np.roll(hist, -1)
    peak = (edges[int(np.argmax(sm))] + edges[int(np.argmax(sm)) + 1]) / 2
    ang4 = 4 * a
    near = np.abs(np.angle(np.exp(1j * (ang4 - 4 * peak)))) < math.radians(4 * 4)
    mean4 = np.angle(np.mean(np.exp(1j * ang4[near])))
    return float(np.mod(mean4 / 4, math.pi / 2))


def levelled_frame(n, d, pts, nrms, T):
    z = n
    # Provisional horizontal basis for measuring angles.
    e = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    ex = e - (e @ z) * z
    ex /= np.linalg.norm(ex)
    ey = np.cross(z, ex)
    good = np.isfinite(nrms[:, 0])
    ng = nrms[good]
    vert = np.abs(ng @ z) < 0.15
    nh = np.stack([ng[vert] @ ex, ng[vert] @ ey], axis=1)
    base = wall_angle(nh)
    fwd = T[0, :3, 2]
    fa = math.atan2(fwd @ ey, fwd @ ex)
    cands = [base + k * math.pi / 2 for k in range(4)]
    ang = min(cands, key=lambda a: abs(math.atan2(math.sin(a - fa), math.cos(a - fa))))
    x = math.cos(ang) * ex + math.sin(ang) * ey
    y = np.cross(z, x)
    c0 = T[0, :3, 3]
    origin = c0 - (c0 @ z + d) * z
    R = np.stack([x, y, z])
    M = np.eye(4)
    M[:3, :3] = R
    M[:3, 3] = -R @ origin
    return M


# ------------------------------------------------------------------------------ boxes

class FloorMap:
    """Median height of floor-like points per FLOOR_CELL_M cell; empty cells take the mean
    of filled neighbours, repeated until every cell of the grid has a value."""

    def __init__(self, P, floorish):
        q = P[floorish]
        self.lo = np.floor(q[:, :2].min(axis=0) / FLOOR_CELL_M) * FLOOR_CELL_M
        ij = np.floor((q[:, :2] - self.lo) / FLOOR_CELL_M).astype(np.int64)
        self.shape = tuple(ij.max(axis=0) + 1)
        flat = ij[:, 0] * self.shape[1] + ij[:, 1]
        order = np.lexsort((q[:, 2], flat))
        flat_s, z_s = flat[order], q[order, 2]
        cells, start, count = np.unique(flat_s, return_index=True, return_counts=True)
        grid = np.full(self.shape[0] * self.shape[1], np.nan)
        enough = count >= 30
        grid[cells[enough]] = z_s[(start + count // 2)[enough]]
        grid = grid.reshape(self.shape)
        self.measured = np.isfinite(grid)
        while np.isnan(grid).any():
            pad = np.pad(grid, 1, constant_values=np.nan)
            nb = np.stack([pad[1 + di:1 + di + self.shape[0], 1 + dj:1 + dj + self.shape[1]]
                           for di in (-1, 0, 1) for dj in (-1, 0, 1) if di or dj])
            fill = np.isnan(grid) & np.any(np.isfinite(nb), axis=0)
            if not fill.any():
                grid[np.isnan(grid)] = 0.0
                break
            fin = np.isfinite(nb)
            mean = np.where(fin, nb, 0.0).sum(axis=0) / np.maximum(fin.sum(axis=0), 1)
            grid[fill] = mean[fill]
        self.grid = grid

    def at(self, xy):
        ij = np.floor((xy - self.lo) / FLOOR_CELL_M).astype(np.int64)
        ij[:, 0] = np.clip(ij[:, 0], 0, self.shape[0] - 1)
        ij[:, 1] = np.clip(ij[:, 1], 0, self.shape[1] - 1)
        return self.grid[ij[:, 0], ij[:, 1]]


def in_polygon(xy, poly):
    poly = np.asarray(poly, dtype=np.float64)
    x, y = xy[:, 0], xy[:, 1]
    inside = np.zeros(len(xy), dtype=bool)
    j = len(poly) - 1
    for i in range(len(poly)):
        xi, yi = poly[i]
        xj, yj = poly[j]
        cross = (yi > y) != (yj > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            xint = (xj - xi) * (y - yi) / (yj - yi) + xi
        inside ^= cross & (x < xint)
        j = i
    return inside


def voxel_filter(p, f, group_frac=None):
    """Mask of points in supported voxels (at least MIN_VOXEL_POINTS points from at least
    MIN_VOXEL_FRAMES frames) that belong to the largest 6-connected group of such voxels
    (or, with group_frac, to every group with at least that fraction of its points)."""
    key = np.floor(p / VOXEL_M).astype(np.int64)
    uniq, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    pairs = np.unique(np.stack([inv.astype(np.int64), f.astype(np.int64)], axis=1), axis=0)
    n_frames = np.bincount(pairs[:, 0], minlength=len(uniq))
    dense = (cnt >= MIN_VOXEL_POINTS) & (n_frames >= MIN_VOXEL_FRAMES)
    vox = uniq[dense]
    if len(vox) == 0:
        return np.zeros(len(p), dtype=bool)
    # Connected components by min-label propagation over the 6 face neighbours.
    lo = vox.min(axis=0) - 1
    dims = vox.max(axis=0) - lo + 2
    code = ((vox[:, 0] - lo[0]) * dims[1] + (vox[:, 1] - lo[1])) * dims[2] + (vox[:, 2] - lo[2])
    order = np.argsort(code)
    code_s = code[order]
    label = np.arange(len(vox))
    steps = [dims[1] * dims[2], dims[2], 1]
    while True:
        changed = False
        for s in steps:
            for sign in (1, -1):
                q = code + sign * s
                pos = np.searchsorted(code_s, q)
                pos = np.minimum(pos, len(code_s) - 1)
                hit = code_s[pos] == q
                nb = order[pos[hit]]
                src = np.nonzero(hit)[0]
                new = np.minimum(label[src], label[nb])
                if np.any(new < label[src]):
                    changed = True
                    np.minimum.at(label, src, new)
        if not changed:
            break
    # Weight each group by its points.
    pts_per_vox = cnt[dense]
    groups, ginv = np.unique(label, return_inverse=True)
    weight = np.bincount(ginv, weights=pts_per_vox)
    if group_frac is None:
        keep_vox = ginv == int(np.argmax(weight))
    else:
        keep_vox = weight[ginv] >= group_frac * weight.max()
    keep_all = np.zeros(len(uniq), dtype=bool)
    keep_all[np.nonzero(dense)[0][keep_vox]] = True
    return keep_all[inv]


def percentile_box(xy, yaw):
    c, s = math.cos(yaw), math.sin(yaw)
    u = xy @ np.array([c, s])
    v = xy @ np.array([-s, c])
    u0, u1 = np.percentile(u, [LOW_PCT, HIGH_PCT])
    v0, v1 = np.percentile(v, [LOW_PCT, HIGH_PCT])
    return u0, u1, v0, v1


def min_area_yaw(xy):
    """Yaw in [0, pi/2) of the minimum-area footprint rectangle, the rectangle at each angle
    being the LOW_PCT-HIGH_PCT percentile box (so that stray points do not set it):
    a 1-degree scan, then a 0.1-degree scan around the best angle, on every k-th point
    (at most about 50000)."""
    sub = xy[::max(1, len(xy) // 50000)]

    def area(a):
        u0, u1, v0, v1 = percentile_box(sub, a)
        return (u1 - u0) * (v1 - v0)

    coarse = [math.radians(k) for k in range(90)]
    best = min(coarse, key=area)
    fine = [best + math.radians(0.1 * k) for k in range(-10, 11)]
    return min(fine, key=area) % (math.pi / 2)


def fit_box(p, floor_z, top="percentile"):
    yaw = min_area_yaw(p[:, :2])
    c, s = math.cos(yaw), math.sin(yaw)
    u0, u1, v0, v1 = percentile_box(p[:, :2], yaw)
    ztop = float(np.median(p[:, 2]) if top == "median" else np.percentile(p[:, 2], TOP_PCT))
    uc, vc = (u0 + u1) / 2, (v0 + v1) / 2
    centre = [uc * c - vc * s, uc * s + vc * c, (floor_z + ztop) / 2]
    size = [u1 - u0, v1 - v0, ztop - floor_z]
    # Box local x is the longer footprint side; yaw kept in (-pi/2, pi/2].
    if size[1] > size[0]:
        size[0], size[1] = size[1], size[0]
        yaw += math.pi / 2
    yaw = math.atan2(math.sin(yaw), math.cos(yaw))
    if yaw <= -math.pi / 2 + 1e-12:
        yaw += math.pi
    elif yaw > math.pi / 2:
        yaw -= math.pi
    return centre, size, yaw


def box_corners(centre, size, yaw):
    c, s = math.cos(yaw), math.sin(yaw)
    out = []
    for dz in (-0.5, 0.5):
        for du, dv in ((-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)):
            u, v = du * size[0], dv * size[1]
            out.append([centre[0] + u * c - v * s, centre[1] + u * s + v * c,
                        centre[2] + dz * size[2]])
    return np.array(out)


# ------------------------------------------------------------------------------ views

def topdown(P, cols, boxes, regions, path, res=0.005, zmax=2.2, axes=(0, 1), title=""):
    """Orthographic view along the third axis; the highest (or nearest) point wins."""
    a, b = axes
    third = 3 - a - b
    keep = P[:, 2] < zmax
    q, cq = P[keep], cols[keep]
    lo = np.floor(np.percentile(q[:, [a, b]], 0.5, axis=0) * 2) / 2 - 0.5
    hi = np.ceil(np.percentile(q[:, [a, b]], 99.5, axis=0) * 2) / 2 + 0.5
    W = int((hi[0] - lo[0]) / res)
    H = int((hi[1] - lo[1]) / res)
    ix = ((q[:, a] - lo[0]) / res).astype(np.int64)
    iy = (H - 1 - (q[:, b] - lo[1]) / res).astype(np.int64)
    ok = (ix >= 0) & (ix < W) & (iy >= 0) & (iy < H)
    ix, iy, cq, key = ix[ok], iy[ok], cq[ok], q[ok, third]
    if third == 1:
        key = -key
    order = np.argsort(key, kind="stable")
    img = np.full((H, W, 3), 255, dtype=np.uint8)
    img[iy[order], ix[order]] = cq[order]
    im = Image.fromarray(img)
    dr = ImageDraw.Draw(im)

    def px(x, y):
        return ((x - lo[0]) / res, H - 1 - (y - lo[1]) / res)

    g = math.ceil(lo[0] * 2) / 2
    while g <= hi[0]:
        X, _ = px(g, 0)
        dr.line([(X, 0), (X, H)], fill=(255, 0, 0) if abs(g % 1) < 1e-9 else (255, 170, 170))
        if abs(g % 1) < 1e-9:
            dr.text((X + 2, 2), "%g" % g, fill=(200, 0, 0))
        g += 0.5
    g = math.ceil(lo[1] * 2) / 2
    while g <= hi[1]:
        _, Y = px(0, g)
        dr.line([(0, Y), (W, Y)], fill=(255, 0, 0) if abs(g % 1) < 1e-9 else (255, 170, 170))
        if abs(g % 1) < 1e-9:
            dr.text((2, Y + 2), "%g" % g, fill=(200, 0, 0))
        g += 0.5
    if third == 2:
        for r in regions:
            poly = [px(x, y) for x, y in r["poly"]]
            dr.line(poly + [poly[0]], fill=(0, 160, 255), width=1)
    for name, corners in boxes:
        if third == 2:
            ring = [px(cx_, cy_) for cx_, cy_, _ in corners[:4]]
            dr.line(ring + [ring[0]], fill=(255, 0, 255), width=2)
            dr.text(ring[0], name, fill=(120, 0, 120))
        else:
            pa, pb = corners[:, a], corners[:, b]
            r0, r1 = px(pa.min(), pb.max()), px(pa.max(), pb.min())
            dr.rectangle([r0, r1], outline=(255, 0, 255), width=2)
            dr.text(r0, name, fill=(120, 0, 120))
    dr.text((4, H - 14), title, fill=(0, 0, 0))
    im.save(path)


def object_view(P, cols, region, sel, keep, corners, path, res=0.005, margin=0.25):
    """Top, front (x-z) and side (y-z) views of one region: kept points in colour, cropped
    but dropped points in red, other points nearby in light grey; the box in magenta."""
    poly = np.asarray(region["poly"])
    lo = np.minimum(poly.min(axis=0), corners[:, :2].min(axis=0)) - margin
    hi = np.maximum(poly.max(axis=0), corners[:, :2].max(axis=0)) + margin
    near = np.nonzero((P[:, 0] > lo[0]) & (P[:, 0] < hi[0]) & (P[:, 1] > lo[1]) & (P[:, 1] < hi[1])
                      & (P[:, 2] > 2 * FLOOR_DROP_M) & (P[:, 2] < 2.0))[0]
    tag = np.zeros(len(P), dtype=np.int8)
    tag[near] = 1
    tag[sel] = 2
    tag[keep] = 3
    idx = near
    q, t = P[idx], tag[idx]
    c = np.full((len(idx), 3), 215, dtype=np.uint8)
    c[t == 2] = (255, 0, 0)
    c[t == 3] = cols[idx][t == 3]
    panels = []
    zmax = max(2.0, corners[:, 2].max() + margin)
    for a, b in ((0, 1), (0, 2), (1, 2)):
        l0 = np.array([lo[0] if a == 0 else lo[1], lo[1] if b == 1 else 0.0])
        h0 = np.array([hi[0] if a == 0 else hi[1], hi[1] if b == 1 else zmax])
        W, H = int((h0[0] - l0[0]) / res), int((h0[1] - l0[1]) / res)
        ix = ((q[:, a] - l0[0]) / res).astype(np.int64)
        iy = (H - 1 - (q[:, b] - l0[1]) / res).astype(np.int64)
        ok = (ix >= 0) & (ix < W) & (iy >= 0) & (iy < H)
        # Kept points drawn last so they are never hidden by the grey context.
        order = np.lexsort((q[ok, 3 - a - b] * (1 if (a, b) == (0, 1) else -1), t[ok]))
        img = np.full((H, W, 3), 255, dtype=np.uint8)
        img[iy[ok][order], ix[ok][order]] = c[ok][order]
        im = Image.fromarray(img)
        dr = ImageDraw.Draw(im)
        g0 = math.ceil(l0[0] * 10) / 10
        while g0 < h0[0]:
            X = (g0 - l0[0]) / res
            dr.line([(X, 0), (X, H)], fill=(255, 200, 200))
            if abs(round(g0 * 2) - g0 * 2) < 1e-6:
                dr.text((X + 2, 2), "%.1f" % g0, fill=(200, 0, 0))
            g0 += 0.1
        g1 = math.ceil(l0[1] * 10) / 10
        while g1 < h0[1]:
            Y = H - 1 - (g1 - l0[1]) / res
            dr.line([(0, Y), (W, Y)], fill=(255, 200, 200))
            if abs(round(g1 * 2) - g1 * 2) < 1e-6:
                dr.text((2, Y - 12), "%.1f" % g1, fill=(200, 0, 0))
            g1 += 0.1
        pa, pb = corners[:, a], corners[:, b]
        if (a, b) == (0, 1):
            ring = [((x - l0[0]) / res, H - 1 - (y - l0[1]) / res) for x, y in corners[:4, :2]]
            dr.line(ring + [ring[0]], fill=(255, 0, 255), width=2)
            pr = [((x - l0[0]) / res, H - 1 - (y - l0[1]) / res) for x, y in poly]
            dr.line(pr + [pr[0]], fill=(0, 160, 255), width=1)
        else:
            dr.rectangle([((pa.min() - l0[0]) / res, H - 1 - (pb.max() - l0[1]) / res),
                          ((pa.max() - l0[0]) / res, H - 1 - (pb.min() - l0[1]) / res)],
                         outline=(255, 0, 255), width=2)
        dr.text((4, H - 14), ["top x-y", "front x-z", "side y-z"][len(panels)], fill=(0, 0, 0))
        panels.append(im)
    out = Image.new("RGB", (sum(p.width for p in panels) + 20, max(p.height for p in panels)), "white")
    x = 0
    for p in panels:
        out.paste(p, (x, 0))
        x += p.width + 10
    out.save(path)


def frame_overlay(scene, cam, idx, T_wc, world_from_ref, boxes, path):
    im = Image.open(os.path.join(scene, "frames", "%06d.jpg" % idx)).convert("RGB")
    dr = ImageDraw.Draw(im)
    cam_from_world = np.linalg.inv(T_wc)
    edges = [(0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4),
             (0, 4), (1, 5), (2, 6), (3, 7)]
    for name, corners in boxes:
        w = np.c_[corners, np.ones(8)] @ world_from_ref.T
        c = w @ cam_from_world.T
        if np.any(c[:, 2] < 0.1):
            continue
        u = cam["fx"] * c[:, 0] / c[:, 2] + cam["cx"]
        v = cam["fy"] * c[:, 1] / c[:, 2] + cam["cy"]
        for i, j in edges:
            dr.line([(u[i], v[i]), (u[j], v[j])], fill=(255, 0, 255), width=2)
        dr.text((u.min(), v.min()), name, fill=(255, 255, 0))
    im.save(path)


# ------------------------------------------------------------------------------ main

def to_json(v, ind=0):
    """JSON with dicts and lists of containers indented, lists of scalars on one line."""
    pad = " " * (ind + 1)
    if isinstance(v, dict):
        items = [pad + json.dumps(k) + ": " + to_json(x, ind + 1) for k, x in v.items()]
        return "{\n" + ",\n".join(items) + "\n" + " " * ind + "}"
    if isinstance(v, list) and any(isinstance(x, (dict, list)) for x in v):
        return "[\n" + ",\n".join(pad + to_json(x, ind + 1) for x in v) + "\n" + " " * ind + "]"
    return json.dumps(v)


def r3(v, nd=3):
    return [round(float(x), nd) for x in v]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scene", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--views", help="folder for check images (not part of the output)")
    ap.add_argument("--overlay-frames", default="0,25,49,50,75,99")
    a = ap.parse_args()
    rng = np.random.default_rng(SEED)

    cam, indices, T = load_scene(a.scene)
    pts, cols, fids, nrms = fuse(a.scene, cam, indices, T)
    up = -T[:, :3, 1].mean(axis=0)
    up /= np.linalg.norm(up)
    n, d, rmse, n_inl = fit_floor(pts, up, rng)
    M = levelled_frame(n, d, pts, nrms, T)
    P = pts @ M[:3, :3].T + M[:3, 3]
    world_from_ref = np.linalg.inv(M)
    frag = np.array([k // FRAGMENT_LEN for k in range(len(indices))])
    # Floor-like points: near z = 0 with an up-facing normal. The fused floor is not exactly
    # planar (it rises by a few cm far from the cameras), so each object uses the median
    # height of these points around it as its floor.
    nz = nrms @ M[2, :3]
    floorish = (np.abs(P[:, 2]) < FLOOR_BAND_M) & (np.abs(np.nan_to_num(nz)) > 0.9)
    floor_map = FloorMap(P, floorish)
    flo = floorish & (np.abs(P[:, 2]) < 0.08)
    per_frame_floor = [float(np.median(P[flo & (fids == k), 2]))
                       for k in range(len(indices)) if np.count_nonzero(flo & (fids == k)) >= 1000]
    frame_floor_range = [min(per_frame_floor), max(per_frame_floor)]

    objects, boxes, crops = [], [], []
    for r in REGIONS:
        lo_z, hi_z = r["z"]
        poly = np.asarray(r["poly"], dtype=np.float64)
        blo, bhi = poly.min(axis=0) - FLOOR_RING_M, poly.max(axis=0) + FLOOR_RING_M
        ring = floorish & np.all(P[:, :2] >= blo, axis=1) & np.all(P[:, :2] <= bhi, axis=1)
        floor_z = float(np.median(P[ring, 2])) if np.count_nonzero(ring) >= 500 else 0.0
        sel = np.nonzero(in_polygon(P[:, :2], poly) & (P[:, 2] >= lo_z) & (P[:, 2] <= hi_z))[0]
        sel = sel[P[sel, 2] >= floor_map.at(P[sel, :2]) + FLOOR_DROP_M]
        keep = sel[voxel_filter(P[sel], fids[sel], r.get("group_frac"))]
        p = P[keep]
        centre, size, yaw = fit_box(p, floor_z, r.get("top", "percentile"))
        per_frame = np.bincount(fids[keep], minlength=len(indices))
        vis = np.nonzero(per_frame >= VISIBLE_MIN_POINTS)[0]
        obj = {"name": r["name"], "label": r["label"]}
        if r.get("also"):
            obj["also"] = r["also"]
        obj.update({
            "centre": r3(centre), "size": r3(size), "yaw": round(float(yaw), 4),
            "floor_z": round(floor_z, 3), "points": int(len(keep)),
            "fragments": sorted(int(x) for x in set(frag[vis])),
            "frames_visible": int(len(vis)),
        })
        if r.get("partial"):
            obj["partial"] = True
        if r.get("note"):
            obj["note"] = r["note"]
        objects.append(obj)
        boxes.append((r["name"], box_corners(centre, size, yaw)))
        crops.append((r, sel, keep))

    out = {
        "scene": "office",
        "what": ("Reference objects of the office RGB-D walk (100 frames, two 50-frame "
                 "fragments), measured from its own fused depth: oriented boxes standing on "
                 "the floor in a levelled frame (z up, floor z = 0, metres)."),
        "how": ("fused all %d depth frames with gt/poses.json (every %dnd pixel in u and v, "
                "depth in (0, %g] m, pixels at depth discontinuities dropped); floor = lowest "
                "well-supported near-horizontal RANSAC plane, refined by least squares on its "
                "2 cm inliers; levelled frame as in 'frame'; regions (x-y polygon + z range, "
                "listed in the script) chosen by hand from top-down/side views of the cloud and "
                "the colour frames; per region: points < %g m above the local floor map dropped, "
                "%g m voxels with < %d points or < %d frames dropped, largest 6-connected voxel "
                "group kept (couch_1: every group >= 20 %% of it); box fit: yaw = minimum-area "
                "footprint rectangle (each angle's rectangle = the %g-%g percentile box, 1 deg "
                "then 0.1 deg scan), x-y size = %g-%g percentile extents along the box axes, z "
                "from the local floor (floor_z) to the %g percentile of z (desks: their "
                "worksurface band only, top = median z of it); box local x = the longer side; "
                "frames_visible = frames giving >= %d kept points at this subsampling"
                % (len(indices), PIXEL_STEP, MAX_DEPTH_M, FLOOR_DROP_M, VOXEL_M,
                   MIN_VOXEL_POINTS, MIN_VOXEL_FRAMES, LOW_PCT, HIGH_PCT, LOW_PCT, HIGH_PCT,
                   TOP_PCT, VISIBLE_MIN_POINTS)),
        "command": ("python3 tools/eval/office_reference.py --scene ../shared/data/real/office "
                    "--out data/real-reference/office/objects.json"),
        "frame": ("levelled frame, metres: z up = floor normal, the floor plane at z = 0; x = "
                  "the dominant wall / partition-panel direction, the one of the four nearest "
                  "frame 0's viewing direction (so +x runs from the start of the walk toward the "
                  "cubicles' back panels); y = z cross x (along the row of cubicles, from the "
                  "bins toward the couch); origin = frame 0's camera centre dropped onto the "
                  "floor plane. yaw: box local x = (cos yaw, sin yaw, 0); size = [along local "
                  "x, along local y, height]"),
        "reference_from_world": [r3(row, 6) for row in M],
        "floor": {"normal_in_world": r3(n, 6), "offset_m": round(float(d), 4),
                  "inlier_rmse_m": round(rmse, 4), "inliers": int(n_inl),
                  "plane": "normal . p + offset = 0 (world = gt/poses.json frame), normal up",
                  "local_floor_range_m": r3([floor_map.grid[floor_map.measured].min(),
                                             floor_map.grid[floor_map.measured].max()]),
                  "per_frame_floor_median_range_m": r3(frame_floor_range),
                  "note": ("the fused floor is not exactly planar: its per-cell (%g m) median "
                           "height over the plane spans local_floor_range_m, and single "
                           "frames' floor sits up to per_frame_floor_median_range_m off (pose "
                           "and depth error), so heights and positions are good to a few cm"
                           % FLOOR_CELL_M)},
        "not_measured": NOT_MEASURED,
        "objects": objects,
    }
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    with open(a.out, "w") as f:
        f.write(to_json(out) + "\n")

    if a.views:
        os.makedirs(a.views, exist_ok=True)
        topdown(P, cols, boxes, REGIONS, os.path.join(a.views, "top.png"), title="top: x right, y up")
        topdown(P, cols, boxes, REGIONS, os.path.join(a.views, "side_xz.png"), axes=(0, 2),
                zmax=3.0, title="side: x right, z up (looking along +y)")
        topdown(P, cols, boxes, REGIONS, os.path.join(a.views, "side_yz.png"), axes=(1, 2),
                zmax=3.0, title="side: y right, z up")
        # Height-coded top view.
        z = np.clip(P[:, 2] / 2.0, 0, 1)
        hc = np.stack([255 * z, 255 * (1 - np.abs(2 * z - 1)), 255 * (1 - z)], 1).astype(np.uint8)
        topdown(P, hc, boxes, REGIONS, os.path.join(a.views, "top_height.png"),
                title="top, colour = height 0 (blue) .. 2 m (red)")
        for (r, sel, keep), (name, corners) in zip(crops, boxes):
            object_view(P, cols, r, sel, keep, corners, os.path.join(a.views, "obj_%s.png" % name))
        for idx in [int(s) for s in a.overlay_frames.split(",") if s]:
            k = indices.index(idx)
            frame_overlay(a.scene, cam, idx, T[k], world_from_ref, boxes,
                          os.path.join(a.views, "frame_%06d.png" % idx))
    print(json.dumps({"floor": out["floor"], "objects": len(objects)}))


if __name__ == "__main__":
    main()
