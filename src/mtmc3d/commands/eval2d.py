"""``mtmc3d eval2d --gt SCENE --pred TRACKS_DIR``: 2D HOTA per camera (and multi-camera) of MOT track files.

``TRACKS_DIR`` holds one ``<camera>.txt`` per camera (``frame,id,left,top,width,height,score,class_id``,
frame 1-based); GT is the scene's ``2d bounding box visible``. ``--multi-camera`` also scores all cameras
as one sequence, where an id must mean the same object in every camera.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mtmc3d.commands.common import add_json_argument, check_json_target, json_to_stdout, write_json_doc

HELP = "2D per-camera / multi-camera HOTA of MOT-format track files"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--gt", required=True, help="scene folder or its ground_truth.json")
    p.add_argument("--pred", required=True, help="folder of per-camera track files <camera>.txt")
    p.add_argument("--cameras", nargs="*", default=None, help="evaluate only these cameras")
    p.add_argument("--multi-camera", action="store_true", help="also score ids across cameras")
    p.add_argument("--min-frame", type=int, default=None, help="first evaluated frame (default 0)")
    p.add_argument("--max-frame", type=int, default=None, help="evaluate frames < this (default 9000)")
    add_json_argument(p)


def run(args: argparse.Namespace) -> int:
    from mtmc3d.core.errors import SceneFormatError
    from mtmc3d.eval.config import EvalConfig
    from mtmc3d.eval.eval2d import evaluate_2d, gt_2d_tables, track_table
    from mtmc3d.io.ground_truth import iter_ground_truth
    from mtmc3d.io.motdet import read_tracks

    kw = {k: getattr(args, k) for k in ("min_frame", "max_frame") if getattr(args, k) is not None}
    cfg = EvalConfig(**kw)
    check_json_target(args)
    gt_path = Path(args.gt)
    if gt_path.is_dir():
        gt_path = gt_path / "ground_truth.json"
    pred_dir = Path(args.pred)
    if not pred_dir.is_dir():
        raise SceneFormatError(f"{pred_dir}: not a folder of per-camera track files")
    files = sorted(pred_dir.glob("*.txt"))
    if args.cameras:
        files = [f for f in files if f.stem in set(args.cameras)]
    pred = {f.stem: track_table(read_tracks(f)) for f in files}
    gt = gt_2d_tables(iter_ground_truth(gt_path), args.cameras)
    result = evaluate_2d(gt, pred, config=cfg, multi_camera=args.multi_camera)
    cols = ("HOTA", "DetA", "AssA", "LocA", "MOTA", "IDF1")
    head = " ".join(f"{c:>7}" for c in cols)
    text = sys.stderr if json_to_stdout(args) else sys.stdout
    print(f"{'camera':<14} {head} {'GT':>8} {'pred':>8}", file=text)
    rows = [*result.per_camera.items(), ("COMBINED", result.combined)]
    if result.multi_camera is not None:
        rows.append(("MULTI-CAMERA", result.multi_camera))
    for name, v in rows:
        vals = " ".join(f"{v[k] * 100:7.2f}" if k in v else f"{'-':>7}" for k in cols)
        print(f"{name:<14} {vals} {int(v.get('GT_rows', 0)):>8} {int(v.get('pred_rows', 0)):>8}", file=text)
    for s in result.skipped:
        print(f"skipped {s}", file=sys.stderr)
    print(result.headline("multi_camera" if args.multi_camera else "combined"), file=text)
    if args.json:
        write_json_doc(args.json, result.to_json())
    return 0
