#!/usr/bin/env python3
"""Where a run's fused boxes sit against the ground truth, per `smrun eval` output directory.

    python3 tools/eval/memory_geometry.py EVAL_DIR [--scenes-root scenes-out]

Objects whose label has exactly one instance in both the memory and the ground truth are
paired. Each memory box is mapped into the ground-truth world with the root key frame's true
pose (`world_from_root = gt_world_from_camera[root] * inverse(memory.world_from_root_camera)`),
then its centre's offset from the true centre is split into the part toward the mean of the
true camera centres that saw it and the part across. A positive median toward the cameras is
the bias of boxes built from the surfaces the cameras saw. Also: the ratio of centre-to-centre
distances (memory over truth) for pairs more than 0.5 m apart, which needs no pose.
Prints one JSON object.
"""
import argparse
import collections
import glob
import json
import math
import os
import statistics

import numpy as np


def unique_pairs(memory, truth):
    cm = collections.Counter(o["label"] for o in memory)
    cg = collections.Counter(o["label"] for o in truth)
    for o in memory:
        if cm[o["label"]] == 1 and cg[o["label"]] == 1:
            yield o, next(g for g in truth if g["label"] == o["label"])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("eval_dir")
    ap.add_argument("--scenes-root", default="scenes-out")
    a = ap.parse_args()
    toward, across, ratios, objects = [], [], [], 0
    for run in sorted(glob.glob(os.path.join(a.eval_dir, "runs", "*"))):
        scene = os.path.join(a.scenes_root, os.path.basename(run))
        mem = json.load(open(os.path.join(run, "memory.json")))
        truth = json.load(open(os.path.join(scene, "gt", "memory.json")))["objects"]
        poses = json.load(open(os.path.join(scene, "gt", "poses.json")))["frames"]
        world_from_camera = {p["index"]: np.array(p["world_from_camera"]) for p in poses}
        pairs = list(unique_pairs(mem["objects"], truth))
        for i in range(len(pairs)):
            for j in range(i + 1, len(pairs)):
                (pa, ga), (pb, gb) = pairs[i], pairs[j]
                dg = math.dist(ga["bbox"]["centre"][:2], gb["bbox"]["centre"][:2])
                if dg > 0.5:
                    ratios.append(math.dist(pa["bbox"]["centre"][:2], pb["bbox"]["centre"][:2]) / dg)
        if mem.get("root_frame") is None or mem.get("world_from_root_camera") is None:
            continue
        world_from_memory = world_from_camera[mem["root_frame"]] @ np.linalg.inv(
            np.array(mem["world_from_root_camera"])
        )
        for o, g in pairs:
            cams = [world_from_camera[f][:3, 3] for f in o["frames_seen"] if f in world_from_camera]
            if not cams:
                continue
            centre = (world_from_memory @ np.array(o["bbox"]["centre"] + [1.0]))[:2]
            true_centre = np.array(g["bbox"]["centre"][:2])
            to_cams = np.mean(cams, axis=0)[:2] - true_centre
            norm = np.linalg.norm(to_cams)
            if norm < 1e-6:
                continue
            u = to_cams / norm
            off = centre - true_centre
            toward.append(float(off @ u))
            across.append(float(abs(off[0] * -u[1] + off[1] * u[0])))
            objects += 1
    med = lambda v: round(statistics.median(v), 4) if v else None
    print(json.dumps({
        "eval_dir": a.eval_dir,
        "objects": objects,
        "offset_toward_cameras_median_m": med(toward),
        "offset_toward_cameras_mean_m": round(statistics.mean(toward), 4) if toward else None,
        "offset_across_median_m": med(across),
        "centre_distance_pairs": len(ratios),
        "centre_distance_ratio_median": med(ratios),
    }))


if __name__ == "__main__":
    main()
