#!/usr/bin/env python3
"""A baseline peer for camera poses: Open3D RGB-D odometry, scored against the ground truth.

    python3 tools/eval/odometry_peer.py --scene DIR [--keyframes FILE_OR_LIST] [--json]
                                        [--depth-max M]

Open3D's `compute_rgbd_odometry` with the hybrid (photometric + geometric) Jacobian is run
frame to frame over every frame of the scene (`frames/` colour, `depth/` sensor depth,
`camera.json` intrinsics and `depth_scale`) and chained into one trajectory per fragment,
with no loop closure and no pose graph. The video is split into fragments where consecutive
`timestamp_s` in `gt/poses.json` jump by more than 0.5 s (or go backwards), and where the
odometry from a frame to its predecessor fails (Open3D reports failure, or an all-zero
information matrix, i.e. no correspondences, which Open3D reports as success): that frame
is counted unaligned and a new fragment starts at the frame after it.

Each fragment is scored on its own, since the odometry cannot relate fragments: the chained
camera centres of the fragment's key frames are fitted to the true centres with a rigid
Umeyama fit (rotation and translation, no scale), and ATE is the distance between fitted and
true centres. A fragment with fewer than 3 key frames is not scored (its key frames count as
unaligned), because a rigid fit to 1 or 2 points is underdetermined. The pooled figures pool
the errors of every scored fragment, each with its own fit. Each fragment also reports
`path_scale`: Umeyama's similarity scale of its centres onto the true ones (1 for a path as
long as the truth's; a diagnostic only).

`--keyframes` is a comma list of frame indices, a run's `keyframes.json` (the last element of
`revisions`: an object with `indices`, `frames` or `keyframes`, or a list of ints), or a run's
`poses.json` (`poses: [{"frame": i, ...}]`). The default is every frame. Only the key frames
are scored; the odometry always runs over every frame.

Requires `pip install open3d` (tested with open3d 0.20.0 on Python 3.11 with numpy 2.4; the
wheel needs the system library libusb-1.0, e.g. `apt-get install libusb-1.0-0`).

Bad input (missing directory or file, missing or invalid field) prints a message naming the
file and the field and exits with status 2.
"""
import argparse
import json
import math
import os
import shlex
import statistics
import sys
import time

import numpy as np

PEER = "open3d.rgbd_odometry.hybrid"
FRAGMENT_GAP_S = 0.5
MIN_FIT_POINTS = 3
IMAGE_EXTS = (".jpg", ".jpeg", ".png")


class InputError(Exception):
    """Bad input; the message names the file and the field."""


def fail(msg):
    print(f"odometry_peer: {msg}", file=sys.stderr)
    sys.exit(2)


def load_json(path, what):
    if not os.path.isfile(path):
        raise InputError(f"{path}: missing ({what})")
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError) as e:
        raise InputError(f"{path}: not readable JSON ({e})")


def load_camera(scene):
    path = os.path.join(scene, "camera.json")
    cam = load_json(path, "the camera intrinsics")
    if not isinstance(cam, dict):
        raise InputError(f"{path}: expected a JSON object")
    out = {}
    for key in ("fx", "fy", "cx", "cy", "width", "height", "depth_scale"):
        if key not in cam:
            raise InputError(f"{path}: missing field '{key}'")
        v = cam[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise InputError(f"{path}: field '{key}' must be a number, got {v!r}")
        if key in ("fx", "fy", "width", "height", "depth_scale") and v <= 0:
            raise InputError(f"{path}: field '{key}' must be positive, got {v!r}")
        out[key] = v
    for key in ("width", "height"):
        if out[key] != int(out[key]):
            raise InputError(f"{path}: field '{key}' must be an integer, got {out[key]!r}")
        out[key] = int(out[key])
    return out


def load_gt(scene):
    path = os.path.join(scene, "gt", "poses.json")
    doc = load_json(path, "the ground-truth poses")
    if not isinstance(doc, dict) or not isinstance(doc.get("frames"), list):
        raise InputError(f"{path}: missing field 'frames' (a list)")
    gt = {}
    for n, fr in enumerate(doc["frames"]):
        where = f"{path}: frames[{n}]"
        if not isinstance(fr, dict):
            raise InputError(f"{where}: expected an object")
        for key in ("index", "timestamp_s", "world_from_camera"):
            if key not in fr:
                raise InputError(f"{where}: missing field '{key}'")
        idx = fr["index"]
        if isinstance(idx, bool) or not isinstance(idx, int) or idx < 0:
            raise InputError(f"{where}: field 'index' must be a non-negative integer")
        ts = fr["timestamp_s"]
        if isinstance(ts, bool) or not isinstance(ts, (int, float)) or not math.isfinite(ts):
            raise InputError(f"{where}: field 'timestamp_s' must be a number")
        try:
            m = np.array(fr["world_from_camera"], dtype=float)
        except (TypeError, ValueError):
            m = None
        if m is None or m.shape != (4, 4) or not np.all(np.isfinite(m)):
            raise InputError(f"{where}: field 'world_from_camera' must be a 4x4 list of numbers")
        if idx in gt:
            raise InputError(f"{where}: frame index {idx} appears twice")
        gt[idx] = (float(ts), m)
    if not gt:
        raise InputError(f"{path}: field 'frames' is empty")
    return gt


def list_numbered(directory, exts):
    """Maps frame index -> path for files named by a decimal number with one of `exts`."""
    out = {}
    for name in os.listdir(directory):
        stem, ext = os.path.splitext(name)
        if ext.lower() in exts and stem.isdigit():
            idx = int(stem)
            if idx in out:
                raise InputError(f"{directory}: two files for frame {idx}")
            out[idx] = os.path.join(directory, name)
    return out


def keyframes_from_json(path):
    doc = load_json(path, "the key frames")
    expected = (
        "expected a keyframes.json object whose 'revisions' list ends with an object holding "
        "'indices', 'frames' or 'keyframes' (a list of frame indices) or with a list of ints, "
        "or a poses.json object with 'poses': [{\"frame\": i, ...}]"
    )
    if isinstance(doc, dict) and "revisions" in doc:
        revs = doc["revisions"]
        if not isinstance(revs, list) or not revs:
            raise InputError(f"{path}: field 'revisions' is not a non-empty list; {expected}")
        last = revs[-1]
        if isinstance(last, dict):
            for key in ("indices", "frames", "keyframes"):
                if key in last:
                    return check_int_list(last[key], f"{path}: revisions[-1].{key}")
            raise InputError(
                f"{path}: revisions[-1] has none of 'indices', 'frames', 'keyframes' "
                f"(keys: {sorted(last)}); {expected}"
            )
        return check_int_list(last, f"{path}: revisions[-1]")
    if isinstance(doc, dict) and "poses" in doc:
        poses = doc["poses"]
        if not isinstance(poses, list):
            raise InputError(f"{path}: field 'poses' is not a list; {expected}")
        frames = []
        for n, p in enumerate(poses):
            if not isinstance(p, dict) or "frame" not in p:
                raise InputError(f"{path}: poses[{n}] has no field 'frame'; {expected}")
            frames.append(p["frame"])
        return check_int_list(frames, f"{path}: poses[].frame")
    if isinstance(doc, list):
        return check_int_list(doc, path)
    raise InputError(f"{path}: neither 'revisions' nor 'poses' found; {expected}")


def check_int_list(v, where):
    if not isinstance(v, list) or not all(
        isinstance(x, int) and not isinstance(x, bool) and x >= 0 for x in v
    ):
        raise InputError(f"{where}: expected a list of non-negative integer frame indices")
    return sorted(set(v))


def parse_keyframes(arg, frames):
    if arg is None:
        return list(frames)
    if os.path.isfile(arg):
        kf = keyframes_from_json(arg)
        source = arg
    else:
        parts = [p.strip() for p in arg.split(",") if p.strip()]
        if not parts or not all(p.isdigit() for p in parts):
            raise InputError(
                f"--keyframes {arg!r}: neither an existing file nor a comma list of frame indices"
            )
        kf = sorted(set(int(p) for p in parts))
        source = "--keyframes"
    missing = [k for k in kf if k not in frames]
    if missing:
        raise InputError(f"{source}: key frames not in the scene: {missing[:10]}")
    if not kf:
        raise InputError(f"{source}: no key frames")
    return kf


def to_uint8_rgb(a, path):
    if a.ndim == 2:
        a = np.stack([a] * 3, axis=-1)
    elif a.ndim == 3 and a.shape[2] == 4:
        a = a[:, :, :3]
    elif not (a.ndim == 3 and a.shape[2] == 3):
        raise InputError(f"{path}: unsupported colour image shape {a.shape}")
    if a.dtype == np.uint16:
        a = (a // 257).astype(np.uint8)
    elif a.dtype != np.uint8:
        raise InputError(f"{path}: unsupported colour image type {a.dtype}")
    return np.ascontiguousarray(a)


def load_rgbd(o3d, colour_path, depth_path, cam, depth_max):
    colour = np.asarray(o3d.io.read_image(colour_path))
    depth = np.asarray(o3d.io.read_image(depth_path))
    if colour.size == 0:
        raise InputError(f"{colour_path}: not a readable image")
    if depth.size == 0:
        raise InputError(f"{depth_path}: not a readable image")
    if depth.ndim != 2 or depth.dtype != np.uint16:
        raise InputError(f"{depth_path}: expected a 16-bit single-channel PNG, got "
                         f"{depth.dtype} {depth.shape}")
    colour = to_uint8_rgb(colour, colour_path)
    size = (cam["height"], cam["width"])
    for path, a in ((colour_path, colour), (depth_path, depth)):
        if a.shape[:2] != size:
            raise InputError(f"{path}: image is {a.shape[1]}x{a.shape[0]}, camera.json "
                             f"says width {cam['width']} height {cam['height']}")
    return o3d.geometry.RGBDImage.create_from_color_and_depth(
        o3d.geometry.Image(colour),
        o3d.geometry.Image(np.ascontiguousarray(depth)),
        depth_scale=float(cam["depth_scale"]),
        depth_trunc=float(depth_max),
        convert_rgb_to_intensity=True,
    )


def rigid_fit(src, dst):
    """Rotation R and translation t minimising sum |R src_i + t - dst_i|^2 (Umeyama, no scale)."""
    mu_s, mu_d = src.mean(axis=0), dst.mean(axis=0)
    cov = (dst - mu_d).T @ (src - mu_s) / len(src)
    u, _, vt = np.linalg.svd(cov)
    d = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        d[2, 2] = -1.0
    r = u @ d @ vt
    return r, mu_d - r @ mu_s


def path_scale(est, true, r):
    """Umeyama's similarity scale of the centres (the rigid fit's rotation `r`): 1 for a
    path as long as the truth's, above 1 when the estimate's steps are short (a diagnostic;
    the ATE stays rigid)."""
    e, g = est - est.mean(axis=0), true - true.mean(axis=0)
    var = float((e * e).sum())
    return float((g * (e @ r.T)).sum()) / var if var > 1e-12 else None


def stats(errors):
    return {
        "ate_mean_m": statistics.fmean(errors),
        "ate_median_m": statistics.median(errors),
        "ate_rmse_m": math.sqrt(statistics.fmean(e * e for e in errors)),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", required=True, help="scene directory")
    ap.add_argument("--keyframes", help="comma list, keyframes.json or poses.json of a run")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--depth-max", type=float, default=4.0,
                    help="depth beyond this (metres) is ignored (Open3D's odometry default: 4)")
    a = ap.parse_args()
    t0 = time.perf_counter()
    try:
        return run(a, t0)
    except InputError as e:
        fail(str(e))


def run(a, t0):
    scene = a.scene
    if not os.path.isdir(scene):
        raise InputError(f"{scene}: scene directory missing")
    cam = load_camera(scene)
    gt = load_gt(scene)
    colour_dir, depth_dir = os.path.join(scene, "frames"), os.path.join(scene, "depth")
    for d in (colour_dir, depth_dir):
        if not os.path.isdir(d):
            raise InputError(f"{d}: directory missing")
    colours = list_numbered(colour_dir, IMAGE_EXTS)
    depths = list_numbered(depth_dir, (".png",))
    if not colours:
        raise InputError(f"{colour_dir}: no frames (expected 000000.jpg or .png ...)")
    frames = sorted(colours)
    for i in frames:
        if i not in depths:
            raise InputError(f"{depth_dir}: no depth PNG for frame {i}")
        if i not in gt:
            raise InputError(f"{os.path.join(scene, 'gt', 'poses.json')}: no entry in "
                             f"'frames' with index {i}")
    keyframes = parse_keyframes(a.keyframes, set(frames))
    kf_set = set(keyframes)

    try:
        import open3d as o3d
    except ImportError as e:
        print(f"odometry_peer: cannot import open3d ({e}); `pip install open3d`", file=sys.stderr)
        sys.exit(1)
    odo = o3d.pipelines.odometry
    intrinsic = o3d.camera.PinholeCameraIntrinsic(
        cam["width"], cam["height"], cam["fx"], cam["fy"], cam["cx"], cam["cy"]
    )
    option = odo.OdometryOption()
    option.depth_max = float(a.depth_max)
    jacobian = odo.RGBDOdometryJacobianFromHybridTerm()

    # Chains: lists of (frame, world_from_camera in the chain's own frame).
    chains, breaks = [], []
    chain, prev_rgbd, prev_frame = [], None, None
    for i in frames:
        rgbd = load_rgbd(o3d, colours[i], depths[i], cam, a.depth_max)
        gap = prev_frame is not None and not (
            0.0 <= gt[i][0] - gt[prev_frame][0] <= FRAGMENT_GAP_S
        )
        if prev_rgbd is None or gap:
            if chain:
                chains.append(chain)
            if gap:
                breaks.append({"frame": i, "reason": "timestamp jump from frame %d: %.3f s"
                               % (prev_frame, gt[i][0] - gt[prev_frame][0])})
            chain = [(i, np.eye(4))]
            prev_rgbd, prev_frame = rgbd, i
            continue
        # Source = this frame, target = the previous one: the result maps this camera's
        # points into the previous camera, i.e. previous_from_this.
        ok, prev_from_this, info = odo.compute_rgbd_odometry(
            rgbd, prev_rgbd, intrinsic, np.eye(4), jacobian, option
        )
        prev_from_this, info = np.asarray(prev_from_this), np.asarray(info)
        # Open3D reports success with an all-zero information matrix (and the initial
        # guess as the motion) when no pixel pair corresponds, e.g. for an empty depth map.
        why = ("Open3D reported failure" if not ok
               else "non-finite motion" if not np.all(np.isfinite(prev_from_this))
               else "no correspondences" if not np.any(info) else None)
        if why:
            # The failed frame joins no chain; the next frame starts a new one.
            breaks.append({"frame": i, "reason": "odometry to frame %d failed (%s); frame %d "
                           "unaligned, new fragment starts after it" % (prev_frame, why, i)})
            if chain:
                chains.append(chain)
            chain, prev_rgbd, prev_frame = [], None, i
            continue
        chain.append((i, chain[-1][1] @ prev_from_this))
        prev_rgbd, prev_frame = rgbd, i
    if chain:
        chains.append(chain)

    fragments, pooled, scored = [], [], set()
    for ch in chains:
        kfs = [(f, m) for f, m in ch if f in kf_set]
        frag = {"first": ch[0][0], "last": ch[-1][0], "frames": len(ch),
                "keyframes": len(kfs), "aligned": 0,
                "ate_mean_m": None, "ate_median_m": None, "ate_rmse_m": None}
        if len(kfs) >= MIN_FIT_POINTS:
            est = np.array([m[:3, 3] for _, m in kfs])
            true = np.array([gt[f][1][:3, 3] for f, _ in kfs])
            r, t = rigid_fit(est, true)
            errors = [float(e) for e in np.linalg.norm(est @ r.T + t - true, axis=1)]
            frag.update(aligned=len(kfs), **stats(errors), path_scale=path_scale(est, true, r))
            pooled.extend(errors)
            scored.update(f for f, _ in kfs)
        elif kfs:
            frag["note"] = "fewer than %d key frames: not scored" % MIN_FIT_POINTS
        fragments.append(frag)

    out = {
        "peer": PEER,
        "open3d_version": o3d.__version__,
        "scene": scene,
        "keyframes": len(keyframes),
        "aligned": len(pooled),
        "fragments": fragments,
        "ate_mean_m": None,
        "ate_median_m": None,
        "ate_rmse_m": None,
        "breaks": breaks,
        "unaligned_keyframes": [f for f in keyframes if f not in scored],
        "options": {
            "jacobian": "hybrid",
            "iteration_number_per_pyramid_level": list(option.iteration_number_per_pyramid_level),
            "depth_diff_max_m": option.depth_diff_max,
            "depth_min_m": option.depth_min,
            "depth_max_m": option.depth_max,
            "fragment_gap_s": FRAGMENT_GAP_S,
            "min_keyframes_per_fragment": MIN_FIT_POINTS,
            "fit": "rigid Umeyama per fragment, no scale",
        },
    }
    if pooled:
        out.update(stats(pooled))
    out["wall_s"] = round(time.perf_counter() - t0, 3)
    out["command"] = "python3 " + shlex.join(sys.argv)

    if a.json:
        print(json.dumps(out, indent=2))
        return 0
    cm = lambda v: "-" if v is None else "%.2f cm" % (100 * v)
    print(f"{PEER} (open3d {out['open3d_version']}) on {scene}: "
          f"{out['aligned']}/{out['keyframes']} key frames scored, wall {out['wall_s']} s")
    for fr in fragments:
        print(f"  frames {fr['first']}-{fr['last']}: {fr['aligned']}/{fr['keyframes']} key frames,"
              f" ATE mean {cm(fr['ate_mean_m'])}, median {cm(fr['ate_median_m'])},"
              f" rmse {cm(fr['ate_rmse_m'])}" + (f" ({fr['note']})" if "note" in fr else ""))
    for b in breaks:
        print(f"  break at frame {b['frame']}: {b['reason']}")
    print(f"  pooled: ATE mean {cm(out['ate_mean_m'])}, median {cm(out['ate_median_m'])},"
          f" rmse {cm(out['ate_rmse_m'])}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
