"""``mtmc3d eval --gt GT --pred track1.txt``: the official AIC25 3D HOTA of a submission.

GT is a scene's ``ground_truth.json`` (or its scene folder), whose scene id is ``--scene-id`` or else the
one rule of every command (the number at the end of the scene folder's name, else 0: see
:func:`mtmc3d.commands.common.scene_id_of`), or an AIC25 text file with any number of scenes (optionally
restricted with ``--scene-id``). A scene id that the ground truth or the submission does not hold is an
error naming the ids each holds (not a table of zeros). Prints a per-(scene, class) table, a per-scene table
and the final line ``HOTA=xx.xx DetA=xx.xx AssA=xx.xx LocA=xx.xx`` (0-100).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from mtmc3d.commands.common import add_json_argument, scene_id_arg

HELP = "official AIC25 3D HOTA of a submission"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--gt", required=True, help="ground_truth.json, a scene folder, or an AIC25 GT text file")
    p.add_argument("--scene-id", type=scene_id_arg, default=None,
                   help="scene id of a ground_truth.json (default: the number at the end of its folder's "
                        "name, else 0, as track gives it); filters a text GT")
    p.add_argument("--pred", required=True, help="submission text (scene class id frame x y z w l h yaw)")
    p.add_argument("--metric", choices=("iou", "location"), default="iou",
                   help="similarity: exact rotated 3D IoU (official) or centre distance max(0, 1 - d / 2 m)")
    p.add_argument("--min-frame", type=int, default=None, help="first evaluated frame (default 0)")
    p.add_argument("--max-frame", type=int, default=None, help="evaluate frames < this (default 9000)")
    p.add_argument("--round-decimals", type=int, default=None,
                   help="round values like the official scorer's '%%.5f' rewrite (default 5; -1 = off)")
    p.add_argument("--on-duplicate", choices=("error", "skip"), default="error",
                   help="an object id twice in one frame: fail (default) or leave that class out, as the "
                        "official server's failed run does")
    p.add_argument("--no-extra", action="store_true", help="skip MOTA / IDF1 (faster)")
    add_json_argument(p)


def _config(args: argparse.Namespace):
    from mtmc3d.eval.config import EvalConfig

    kw: dict = {"metric": args.metric, "extra_metrics": not args.no_extra, "on_duplicate": args.on_duplicate}
    for name in ("min_frame", "max_frame", "round_decimals"):
        if getattr(args, name) is not None:
            kw[name] = getattr(args, name)
    return EvalConfig(**kw)


def print_report(result, out=None) -> None:
    """The per-(scene, class) table, the per-scene table and the final line (to ``out``, default stdout)."""
    out = sys.stdout if out is None else out
    from mtmc3d.core.types import CLASS_NAMES

    cols = ("HOTA", "DetA", "AssA", "LocA", "MOTA", "IDF1")
    head = " ".join(f"{c:>7}" for c in cols)
    print(f"{'scene':>6} {'class':<13} {head} {'GT':>8} {'pred':>8}", file=out)
    for (s, c), v in result.per_class.items():
        vals = " ".join(f"{v[k] * 100:7.2f}" if k in v else f"{'-':>7}" for k in cols)
        print(f"{s:>6} {CLASS_NAMES[c]:<13} {vals} {int(v['GT_rows']):>8} {int(v['pred_rows']):>8}", file=out)
    for s, c, why in result.skipped:
        print(f"{s:>6} {CLASS_NAMES[c]:<13} skipped: {why}", file=out)
    print(file=out)
    print(f"{'scene':>6} {head} {'weight':>8}", file=out)
    for s, v in result.per_scene.items():
        vals = " ".join(f"{v[k] * 100:7.2f}" if k in v else f"{'-':>7}" for k in cols)
        print(f"{s:>6} {vals} {result.scene_weights.get(s, 0):>8}", file=out)
    print(file=out)
    print(result.headline(), file=out)


def check_scene_ids(gt, pred, gt_source: str, pred_source: str, story: str) -> None:
    """Fail (SceneFormatError) when the ground truth and the submission share no scene id, naming the ids
    each holds, instead of scoring zeros."""
    import numpy as np

    from mtmc3d.core.errors import SceneFormatError

    g, p = np.unique(gt.scene_id).tolist(), np.unique(pred.scene_id).tolist()
    if not g:
        raise SceneFormatError(f"{gt_source}: no ground-truth rows{' of ' + story if story else ''}")
    if p and not set(g) & set(p):
        raise SceneFormatError(f"{pred_source}: holds scene id(s) {_ids(p)}, but the ground truth is read as "
                               f"{story or 'scene id(s) ' + _ids(g)}; give the matching --scene-id")


def _ids(ids: list[int]) -> str:
    return ", ".join(map(str, ids[:10])) + (f" (+{len(ids) - 10} more)" if len(ids) > 10 else "")


def run(args: argparse.Namespace) -> int:
    from mtmc3d.commands.common import check_json_target, json_to_stdout, scene_id_of, scene_id_story
    from mtmc3d.eval.aic25 import evaluate_aic25, load_ground_truth_table
    from mtmc3d.io.submission import read_submission

    cfg = _config(args)
    check_json_target(args)
    gt_path = Path(args.gt)
    if gt_path.is_dir():
        gt_path = gt_path / "ground_truth.json"
    scene_id, story = args.scene_id, "--scene-id" if args.scene_id is not None else ""
    if gt_path.suffix.lower() == ".json":  # one scene: its id by the rule track uses
        scene_id, story = scene_id_of(gt_path, args.scene_id), scene_id_story(gt_path, args.scene_id)
    elif scene_id is not None:
        story = f"scene id {scene_id} (--scene-id)"
    t0 = time.perf_counter()
    gt = load_ground_truth_table(gt_path, scene_id)
    pred = read_submission(args.pred)
    t1 = time.perf_counter()
    check_scene_ids(gt, pred, str(gt_path), str(args.pred), story)
    if scene_id is not None:
        pred = pred[pred.scene_id == scene_id]
    result = evaluate_aic25(gt, pred, config=cfg)
    t2 = time.perf_counter()
    print(f"{story + '; ' if story else ''}read {len(gt)} GT rows and {len(pred)} prediction rows in "
          f"{t1 - t0:.1f} s; scored in {t2 - t1:.1f} s (metric {cfg.metric}, frames {cfg.min_frame} <= f < "
          f"{cfg.max_frame})", file=sys.stderr)
    if not json_to_stdout(args):
        print_report(result)
    if args.json:
        from mtmc3d.commands.common import write_json_doc

        write_json_doc(args.json, result.to_json())
    return 0
