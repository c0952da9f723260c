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

from mtmc3d.core.types import default_sizes
from mtmc3d.eval.aic25 import evaluate_aic25
from mtmc3d.eval.config import EvalConfig
from mtmc3d.eval.hota import hota_sequence
from mtmc3d.geometry.boxes import iou_3d_arrays
from mtmc3d.io.submission import BoxTable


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


def timed(fn: Callable[[], object], repeats: int) -> tuple[float, float]:
    """Median wall-clock and median CPU (process) time of ``repeats`` calls, in seconds.

    The machine is shared: CPU time is the less noisy of the two under load; both are reported.
    """
    wall, cpu = [], []
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    return statistics.median(wall), statistics.median(cpu)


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
    ap.add_argument("--cli", action="store_true", help="also time `mtmc3d eval` end to end on written files")
    args = ap.parse_args()
    if args.quick:
        args.scenes, args.frames = 1, 900
    rng = np.random.default_rng(0)
    rows: list[tuple[str, str, tuple[float, float]]] = []

    def ms(t: tuple[float, float]) -> tuple[float, float]:
        return 1e3 * t[0], 1e3 * t[1]

    # rotated IoU, 100 x 100 boxes: overlapping cluster (every pair screened in) and a warehouse spread
    for label, spread in (("cluster 3 m", 3.0), ("floor 40 m", 40.0)):
        c = np.c_[rng.uniform(0, spread, (100, 2)), np.full(100, 0.9)]
        s = default_sizes()[rng.integers(0, 6, 100)]
        y = rng.uniform(-3, 3, 100)
        c2 = c + rng.normal(0, 0.2, c.shape)
        rows.append((f"iou_3d 100x100 ({label}, AIC25 class sizes)", "ms",
                     ms(timed(lambda c=c, s=s, y=y, c2=c2: iou_3d_arrays(c, s, y, c2, s, y + 0.1), 20))))
    from mtmc3d.geometry.boxes import convex_intersection_area, corners_bev, rect_intersection_area

    ca, cb = rng.uniform(-1, 1, (10_000, 2)), rng.uniform(-1, 1, (10_000, 2))
    wa, wb = rng.uniform(0.1, 2, (10_000, 2)), rng.uniform(0.1, 2, (10_000, 2))
    ya, yb = rng.uniform(-4, 4, 10_000), rng.uniform(-4, 4, 10_000)
    pa, pb = corners_bev(ca, wa, ya), corners_bev(cb, wb, yb)
    rows.append(("rect_intersection_area, 10k random pairs (most overlap)", "ms",
                 ms(timed(lambda: rect_intersection_area(ca, wa, ya, cb, wb, yb), 10))))
    rows.append(("convex_intersection_area (general quads), 10k pairs", "ms",
                 ms(timed(lambda: convex_intersection_area(pa, pb), 10))))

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
    if args.cli:
        import contextlib
        import io
        import tempfile
        from pathlib import Path

        from mtmc3d.cli import main as cli_main
        from mtmc3d.io.submission import write_submission

        with tempfile.TemporaryDirectory() as tmp:
            write_submission(Path(tmp) / "gt.txt", gt)
            write_submission(Path(tmp) / "track1.txt", pred)
            argv = ["eval", "--gt", f"{tmp}/gt.txt", "--pred", f"{tmp}/track1.txt", "--max-frame",
                    str(cfg.max_frame)]
            with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
                rows.append(("mtmc3d eval on text files (read both + score)", "s",
                             timed(lambda: cli_main(argv), 1)))
    rows.append(("evaluate_aic25 location, HOTA+CLEAR+IDF1", "s", t_loc))

    # HOTA engine alone vs TrackEval on the largest (scene, class) of scene 0, first 1500 frames
    from mtmc3d.eval.aic25 import sequence_of

    sel_cls = int(np.bincount(gt.class_id[gt.scene_id == 0]).argmax())
    g1 = gt[(gt.scene_id == 0) & (gt.class_id == sel_cls) & (gt.frame < 1500)]
    p1 = pred[(pred.scene_id == 0) & (pred.class_id == sel_cls) & (pred.frame < 1500)]
    seq = sequence_of(g1, p1, EvalConfig(max_frame=1500, round_decimals=-1))
    rows.append((f"hota_sequence, {len(g1)} GT rows, {min(args.frames, 1500)} frames (ours)", "ms",
                 ms(timed(lambda: hota_sequence(seq), args.repeats))))
    try:
        import trackeval

        data = trackeval_data(g1, p1)
        metric = trackeval.metrics.HOTA()
        rows.append(("  same sequence, trackeval.metrics.HOTA().eval_sequence", "ms",
                     ms(timed(lambda: metric.eval_sequence(data), args.repeats))))
    except ImportError:
        rows.append(("  trackeval not installed", "-", (float("nan"), float("nan"))))

    width = max(len(r[0]) for r in rows)
    print(f"{'case':<{width}}  {'unit':>4}  {'wall':>9}  {'cpu':>9}")
    for name, unit, (wall, cpu) in rows:
        print(f"{name:<{width}}  {unit:>4}  {wall:9.3f}  {cpu:9.3f}")
    import os

    print(f"(medians; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)")


if __name__ == "__main__":
    main()
