"""``mtmc3d inspect SCENE [--json]``: cameras, frames, objects per class and inconsistencies of a scene."""

from __future__ import annotations

import argparse
import json
import sys

HELP = "describe an AIC25 scene folder and report inconsistencies"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scene", help="scene folder (AIC25 layout)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of tables")
    p.add_argument("--no-gt", action="store_true", help="do not read ground_truth.json (faster on real data)")


def run(args: argparse.Namespace) -> int:
    import warnings

    from mtmc3d.io.scene import Scene

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # calibration warnings are reported as problems below
        scene = Scene.open(args.scene)
    info = scene.inspect(read_gt=not args.no_gt)
    if args.json:
        json.dump(info, sys.stdout, indent=1)
        sys.stdout.write("\n")
        return 0
    print(f"scene {info['scene']}: {len(info['cameras'])} cameras, {info['gt_frames']} GT frames, "
          f"{info['gt_rows']} GT rows, map.png {'present' if info['map'] else 'absent'}")
    print(f"{'camera':<12} {'size':>10} {'fps':>5} {'position (x, y, z)':>24} {'depth':>7} {'video':>7}")
    for c in info["cameras"]:
        pos = ", ".join(f"{v:.2f}" for v in c["position"])
        print(f"{c['id']:<12} {c['width']:>4}x{c['height']:<5} {c['fps']:>5g} {pos:>24} "
              f"{c['depth_frames'] if c['has_depth'] else '-':>7} {c['video_frames'] if c['has_video'] else '-':>7}")
    if info["objects_per_class"]:
        print("objects per class: " + ", ".join(f"{k} {v}" for k, v in info["objects_per_class"].items()))
    for p in info["problems"]:
        print(f"problem: {p}")
    return 0
