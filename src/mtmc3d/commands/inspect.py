"""``mtmc3d inspect SCENE [--json FILE]``: cameras, frames, objects per class and inconsistencies of a scene.

Exit status 0 when the scene is consistent, 1 when problems were found (each listed, e.g. a truncated video
or a missing depth file), 2 when the folder cannot be read as a scene at all.
"""

from __future__ import annotations

import argparse
import sys

from mtmc3d.commands.common import add_json_argument, check_json_target, json_to_stdout, write_json_doc

HELP = "describe an AIC25 scene folder and report inconsistencies"

PROBLEMS_FOUND = 1  # exit status when the scene was read but is inconsistent


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scene", help="scene folder (AIC25 layout)")
    add_json_argument(p, "the description and its problems")
    p.add_argument("--no-gt", action="store_true", help="do not read ground_truth.json (faster on real data)")


def run(args: argparse.Namespace) -> int:
    import warnings

    from mtmc3d.io.scene import Scene

    check_json_target(args)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # calibration warnings are reported as problems below
        scene = Scene.open(args.scene)
    info = scene.inspect(read_gt=not args.no_gt)
    status = PROBLEMS_FOUND if info["problems"] else 0
    if args.json:
        write_json_doc(args.json, info)
    if json_to_stdout(args):
        return status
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
    if status:
        print(f"mtmc3d inspect: {len(info['problems'])} problem(s) found in {args.scene}", file=sys.stderr)
    return status
