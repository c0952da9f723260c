"""Benchmark of the evaluation: rotated-box IoU, the HOTA engine vs TrackEval, and the full AIC25 protocol.

    .venv/bin/python benchmarks/bench_eval.py            # full size: 4 scenes x 9000 frames x 25 objects
    .venv/bin/python benchmarks/bench_eval.py --quick    # 1 scene x 900 frames (seconds)

Prints one table (median of ``--repeats`` runs). Synthetic data: objects walking on a 40 m floor with AIC25
class sizes; the prediction is the GT with 10 cm centre noise, 0.1 rad yaw noise, 5 % dropped rows and an
id switch every 3000 frames, so that it has about the GT's size (the issue's "similar-size prediction").
"""

from __future__ import annotations

import argparse
import statistics
import time
import warnings
from collections.abc import Callable

import numpy as np

from mtmc3d.eval.aic25 import evaluate_aic25
from mtmc3d.eval.config import EvalConfig
from mtmc3d.eval.hota import hota_sequence
from mtmc3d.geometry.boxes import iou_3d_arrays
from mtmc3d.io.submission import BoxTable
from mtmc3d.types import default_sizes


def synthetic(rng: np.random.Generator, scenes: int, frames: int, objects: int) -> tuple[BoxTable, BoxTable]:
    parts = []
    for s in range(scenes):
        start = rng.uniform(0, 40, (objects, 2))
        vel = rng.normal(0, 0.02, (objects, 2))
        f = np.arange(frames)
        xy = (start[None] + vel[None] * f[:, None, None]).reshape(-1, 2)
        cls = rng.integers(0, 6, objects)
        size = default_sizes()[cls] * rng.uniform(0.9, 1.1, (objects, 3))
        n = frames * objects
        parts.append(BoxTable(np.full(n, s), np.tile(cls, frames), np.tile(np.arange(1, objects + 1), frames),
                              np.repeat(f, objects), np.c_[xy, np.tile(size[:, 2] / 2, frames)],
                              np.tile(size, (frames, 1)), np.tile(rng.uniform(-3, 3, objects), frames)))
    gt = BoxTable.concat(parts)
    noise = rng.normal(0, 0.1, gt.centre.shape) * [1, 1, 0.1]
    pred = BoxTable(gt.scene_id, gt.class_id, gt.object_id + 1000 * (gt.frame // 3000), gt.frame,
                    gt.centre + noise, gt.size, gt.yaw + rng.normal(0, 0.1, len(gt)))
    return gt, pred[rng.random(len(gt)) > 0.05]


def timed(fn: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def trackeval_data(gt: BoxTable, pred: BoxTable) -> dict:
    """TrackEval's per-frame data dict of one (scene, class) (dense IoU matrices from our exact IoU)."""
    ug, up = np.unique(gt.object_id), np.unique(pred.object_id)
    frames = int(max(gt.frame.max(), pred.frame.max())) + 1
    data: dict = {"gt_ids": [], "tracker_ids": [], "similarity_scores": []}
    go, po = np.argsort(gt.frame, kind="stable"), np.argsort(pred.frame, kind="stable")
    gs = np.searchsorted(gt.frame[go], np.arange(frames + 1))
    ps = np.searchsorted(pred.frame[po], np.arange(frames + 1))
    for f in range(frames):
        gi, pi = go[gs[f]:gs[f + 1]], po[ps[f]:ps[f + 1]]
        data["gt_ids"].append(np.searchsorted(ug, gt.object_id[gi]))
        data["tracker_ids"].append(np.searchsorted(up, pred.object_id[pi]))
        data["similarity_scores"].append(iou_3d_arrays(gt.centre[gi], gt.size[gi], gt.yaw[gi], pred.centre[pi],
                                                       pred.size[pi], pred.yaw[pi]))
    data.update(num_timesteps=frames, num_gt_ids=ug.size, num_tracker_ids=up.size, num_gt_dets=len(gt),
                num_tracker_dets=len(pred), seq="bench")
    return data


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=4)
    ap.add_argument("--frames", type=int, default=9000)
    ap.add_argument("--objects", type=int, default=25)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="1 scene x 900 frames")
    args = ap.parse_args()
    if args.quick:
        args.scenes, args.frames = 1, 900
    rng = np.random.default_rng(0)
    rows: list[tuple[str, str, float]] = []

    # rotated IoU, 100 x 100 boxes: overlapping cluster (every pair screened in) and a warehouse spread
    for label, spread in (("cluster 3 m", 3.0), ("floor 40 m", 40.0)):
        c = np.c_[rng.uniform(0, spread, (100, 2)), np.full(100, 0.9)]
        s = default_sizes()[rng.integers(0, 6, 100)]
        y = rng.uniform(-3, 3, 100)
        c2 = c + rng.normal(0, 0.2, c.shape)
        rows.append((f"iou_3d 100x100 ({label})", "ms",
                     1e3 * timed(lambda c=c, s=s, y=y, c2=c2: iou_3d_arrays(c, s, y, c2, s, y + 0.1), 20)))

    gt, pred = synthetic(rng, args.scenes, args.frames, args.objects)
    cfg = EvalConfig(max_frame=max(args.frames, 1))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t_full = timed(lambda: evaluate_aic25(gt, pred, config=cfg), args.repeats)
        t_hota = timed(lambda: evaluate_aic25(gt, pred, config=EvalConfig(max_frame=cfg.max_frame,
                                                                          extra_metrics=False)), args.repeats)
        t_loc = timed(lambda: evaluate_aic25(gt, pred, config=EvalConfig(max_frame=cfg.max_frame,
                                                                         metric="location")), args.repeats)
    size = f"{args.scenes} sc x {args.frames} fr x {args.objects} obj"
    rows.append((f"evaluate_aic25 iou, HOTA+CLEAR+IDF1 ({len(gt)} GT / {len(pred)} pred rows; {size})", "s",
                 t_full))
    rows.append(("evaluate_aic25 iou, HOTA only", "s", t_hota))
    rows.append(("evaluate_aic25 location, HOTA+CLEAR+IDF1", "s", t_loc))

    # HOTA engine alone vs TrackEval on the largest (scene, class) of scene 0, first 1500 frames
    from mtmc3d.eval.aic25 import sequence_of

    sel_cls = int(np.bincount(gt.class_id[gt.scene_id == 0]).argmax())
    g1 = gt[(gt.scene_id == 0) & (gt.class_id == sel_cls) & (gt.frame < 1500)]
    p1 = pred[(pred.scene_id == 0) & (pred.class_id == sel_cls) & (pred.frame < 1500)]
    seq = sequence_of(g1, p1, EvalConfig(max_frame=1500, round_decimals=-1))
    rows.append((f"hota_sequence, {len(g1)} GT rows, {min(args.frames, 1500)} frames (ours)", "ms",
                 1e3 * timed(lambda: hota_sequence(seq), args.repeats)))
    try:
        import trackeval

        data = trackeval_data(g1, p1)
        metric = trackeval.metrics.HOTA()
        rows.append(("  same sequence, trackeval.metrics.HOTA().eval_sequence", "ms",
                     1e3 * timed(lambda: metric.eval_sequence(data), args.repeats)))
    except ImportError:
        rows.append(("  trackeval not installed", "-", float("nan")))

    width = max(len(r[0]) for r in rows)
    print(f"{'case':<{width}}  {'unit':>4}  {'median':>9}")
    for name, unit, value in rows:
        print(f"{name:<{width}}  {unit:>4}  {value:9.3f}")


if __name__ == "__main__":
    main()
