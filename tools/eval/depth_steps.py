#!/usr/bin/env python3
"""Do a walk's depth maps move as far as its ground-truth poses say? A check of the data.

    python3 tools/eval/depth_steps.py --scene DIR [--gaps 1,2,4,8,12] [--every 3]
                                      [--focal F] [--planes] [--json]

For each gap k, pairs of frames (a, a + k) inside one fragment (split where `timestamp_s`
in `gt/poses.json` jumps by more than 0.5 s), a taken every `--every` frames: point-to-plane
ICP between the two depth maps (Open3D, 1 cm points, 5 cm then 2 cm rounds) is started *at
the true relative pose*, so it only says where the depth itself settles. Reported per gap:
the estimated step projected on the true one over the pairs (`step_ratio`: 1 when the depth
moves as the poses do) and the mean translation error.

`--focal F` back-projects with fx = fy = F instead of `camera.json`'s (a wrong focal length
squeezes or spreads the points sideways, and with them every sideways step). `--planes`
adds a check that needs no poses: in every 7th frame the five largest planes (Open3D
RANSAC, 1.5 cm) are found and each pair of them more than 60 degrees apart is compared with
a right angle (an office's floor, walls and desks mostly meet square).

Requires numpy and open3d (tested 0.20.0). Bad input (missing directory, file or field)
prints a message naming it and exits with status 2.
"""
import argparse
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from cross_fragment import fail, load_scene  # noqa: E402  (the scene reader both checks share)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", required=True)
    ap.add_argument("--gaps", default="1,2,4,8,12")
    ap.add_argument("--every", type=int, default=3)
    ap.add_argument("--focal", type=float, help="fx = fy for back-projection (default: camera.json)")
    ap.add_argument("--planes", action="store_true", help="right-angle check of each frame's planes")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    if not os.path.isdir(args.scene):
        fail(f"--scene {args.scene}: not a directory")
    try:
        gaps = [int(g) for g in args.gaps.split(",")]
    except ValueError:
        fail(f"--gaps {args.gaps}: expected a comma list of frame counts")
    if args.every < 1 or any(g < 1 for g in gaps):
        fail("--every and --gaps must be at least 1")
    import numpy as np
    import open3d as o3d

    cam, frames = load_scene(args.scene)
    world_from_camera = [np.array(f["world_from_camera"], dtype=float) for f in frames]
    times = [f["timestamp_s"] for f in frames]
    if args.focal is not None and not args.focal > 0:
        fail(f"--focal {args.focal}: expected a positive focal length in pixels")
    fx, fy = (args.focal, args.focal) if args.focal else (cam["fx"], cam["fy"])
    intr = o3d.camera.PinholeCameraIntrinsic(int(cam["width"]), int(cam["height"]),
                                             fx, fy, cam["cx"], cam["cy"])
    scale = float(cam.get("depth_scale", 1000.0))
    reg = o3d.pipelines.registration
    cache = {}

    def cloud(i):
        if i not in cache:
            path = os.path.join(args.scene, "depth", f"{i:06d}.png")
            if not os.path.exists(path):
                fail(f"{path}: no such depth image")
            d = o3d.io.read_image(path)
            p = o3d.geometry.PointCloud.create_from_depth_image(d, intr, depth_scale=scale, depth_trunc=4.0)
            p = p.voxel_down_sample(0.01)
            p.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=0.05, max_nn=30))
            cache[i] = p
        return cache[i]

    def same_fragment(a, b):
        return all(0 <= times[k + 1] - times[k] <= 0.5 for k in range(a, b))

    rows = []
    for gap in gaps:
        along, length, errors = 0.0, 0.0, []
        for a in range(0, len(frames) - gap, args.every):
            b = a + gap
            if not same_fragment(a, b):
                continue
            truth = np.linalg.inv(world_from_camera[b]) @ world_from_camera[a]
            t = truth.copy()
            for dist in (0.05, 0.02):
                t = reg.registration_icp(cloud(a), cloud(b), dist, t,
                                         reg.TransformationEstimationPointToPlane()).transformation
            along += float(np.dot(t[:3, 3], truth[:3, 3]))
            length += float(np.dot(truth[:3, 3], truth[:3, 3]))
            errors.append(float(np.linalg.norm(t[:3, 3] - truth[:3, 3])))
        rows.append({"gap_frames": gap, "pairs": len(errors),
                     "step_ratio": round(along / length, 3) if length > 0 else None,
                     "mean_translation_error_m": round(sum(errors) / len(errors), 4) if errors else None})
    out = {"scene": args.scene, "fx": fx, "fy": fy, "gaps": rows}
    if args.planes:
        out["planes"] = right_angles(o3d, np, [cloud(i) for i in range(0, len(frames), 7)])
    print(json.dumps(out, indent=1 if args.json else None))


def right_angles(o3d, np, clouds):
    """Deviation from 90 degrees of each pair of a frame's largest planes that meet at more
    than 60 degrees, over the frames."""
    import math

    o3d.utility.random.seed(0)
    devs = []
    for pc in clouds:
        normals, rest = [], pc.voxel_down_sample(0.02)
        for _ in range(5):
            if len(rest.points) < 500:
                break
            plane, inl = rest.segment_plane(0.015, 3, 500)
            if len(inl) < 800:
                break
            normals.append(np.array(plane[:3]))
            rest = rest.select_by_index(inl, invert=True)
        for a in range(len(normals)):
            for b in range(a + 1, len(normals)):
                angle = math.degrees(math.acos(min(1.0, abs(float(normals[a] @ normals[b])))))
                if angle > 60:
                    devs.append(abs(90 - angle))
    devs.sort()
    return {"pairs": len(devs),
            "median_deviation_deg": round(devs[len(devs) // 2], 2) if devs else None,
            "mean_deviation_deg": round(sum(devs) / len(devs), 2) if devs else None}


if __name__ == "__main__":
    main()
