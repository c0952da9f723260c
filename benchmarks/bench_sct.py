"""Single-camera tracking benchmark: speed (frames/s vs detections per frame) and 2D quality (HOTA, IDF1).

    .venv/bin/python benchmarks/bench_sct.py                 # speed + quality on the built-in generator
    .venv/bin/python benchmarks/bench_sct.py --quick         # fewer frames / repeats
    .venv/bin/python benchmarks/bench_sct.py --scene DIR     # quality on a simulated scene (mtmc3d sim,
                                                             #   ground_truth.json + detections/<cam>.txt)

Speed: random constant-velocity boxes (one class, 64-D embeddings, scores U(0.5, 1)), the tracker alone
(no I/O, no embedding extraction); median of repeats.

Quality, built-in generator: :mod:`mtmc3d.sim.boxes2d` (one synthetic 1920x1080 camera per seed, 30
persons / robots, occlusion by nearer boxes and by three pillars, the sim's "medium" detector model,
look-alike embeddings, ~1 false positive per frame). Metrics: :func:`mtmc3d.sim.boxes2d.score_2d`
(TrackEval-equal HOTA, Identity, CLEAR from :mod:`mtmc3d.eval`, class-aware 2D IoU).
BLAS is limited to one thread (threadpoolctl, if installed): one tracker per camera is single-threaded work.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from mtmc3d.core.types import Detections
from mtmc3d.eval.eval2d import rows, score_2d
from mtmc3d.sct import SCTConfig, make_tracker
from mtmc3d.sim.boxes2d import MovingBoxes, SyntheticFrame, moving_boxes

METHODS = ("sort", "ocsort", "deepocsort")
#: quality rows: the three methods at their published defaults, plus Deep OC-SORT with output_confirmed
VARIANTS: dict[str, dict[str, object]] = {
    "sort": {"method": "sort"}, "ocsort": {"method": "ocsort"}, "deepocsort": {"method": "deepocsort"},
    "deepocsort+confirmed": {"method": "deepocsort", "output_confirmed": True},
}
W, H = 1920.0, 1080.0


# ------------------------------------------------------------------------------------------------ speed
def speed_frames(n_det: int, n_frames: int, seed: int = 0) -> list[Detections]:
    rng = np.random.default_rng(seed)
    pos = rng.uniform([0, 0], [W - 60, H - 150], (n_det, 2))
    vel = rng.normal(0, 3, (n_det, 2))
    emb = rng.normal(size=(n_det, 64)).astype(np.float32)
    out = []
    for _ in range(n_frames):
        pos = pos + vel
        xy = np.column_stack([pos, pos + np.array([40.0, 100.0])]) + rng.normal(0, 1, (n_det, 4))
        out.append(Detections(xyxy=xy, score=rng.uniform(0.5, 1.0, n_det), class_id=np.zeros(n_det, np.int64),
                              embedding=emb + rng.normal(0, 0.1, emb.shape).astype(np.float32)))
    return out


def bench_speed(dets_per_frame: list[int], n_frames: int, repeats: int) -> None:
    """frames/s from process CPU time (robust on a shared machine: time spent descheduled is not counted)
    and from wall time, median of ``repeats``."""
    results: dict[tuple[int, str], tuple[float, float]] = {}
    for n in dets_per_frame:
        frames = speed_frames(n, n_frames)
        for m in METHODS:
            cpu, wall = [], []
            for _ in range(repeats):
                tr = make_tracker(SCTConfig(method=m))
                c0, w0 = time.process_time(), time.perf_counter()
                for d in frames:
                    tr.update(d)
                cpu.append(n_frames / max(time.process_time() - c0, 1e-9))
                wall.append(n_frames / (time.perf_counter() - w0))
            results[(n, m)] = (statistics.median(cpu), statistics.median(wall))
    for k, label in ((0, "process CPU time"), (1, "wall time")):
        print(f"\n## Speed: frames/s per camera, {label} (median of {repeats}, {n_frames} frames, tracker only)\n")
        print("| dets/frame | " + " | ".join(METHODS) + " |")
        print("|---:|" + "---:|" * len(METHODS))
        for n in dets_per_frame:
            print(f"| {n} | " + " | ".join(f"{results[(n, m)][k]:.0f}" for m in METHODS) + " |")
    sys.stdout.flush()


# ------------------------------------------------------------------------------------------------ quality
def run_camera(frames: list[SyntheticFrame], variant: str) -> tuple[np.ndarray, np.ndarray]:
    tr = make_tracker(SCTConfig(**VARIANTS[variant]))  # type: ignore[arg-type]
    gts, outs = [], []
    for f, fr in enumerate(frames):
        gts.append(rows(f, fr.gt_id, fr.gt_class, fr.gt_xyxy))
        o = tr.update(fr.detections)
        outs.append(rows(f, o.track_id, o.class_id, o.xyxy))
    return np.concatenate(gts), np.concatenate(outs)


def bench_quality(seeds: list[int], n_frames: int) -> None:
    print(f"\n## Quality: moving-boxes generator, medium detection noise, {n_frames} frames per camera\n")
    keys = ("HOTA", "DetA", "AssA", "IDF1", "MOTA", "IDSW")
    print("| camera (seed) | method | " + " | ".join(keys) + " |")
    print("|---|---|" + "---:|" * len(keys))
    totals: dict[str, list[dict[str, float]]] = {m: [] for m in VARIANTS}
    for s in seeds:
        frames = list(moving_boxes(s, MovingBoxes(num_frames=n_frames)))
        for m in VARIANTS:
            r = score_2d(*run_camera(frames, m))
            totals[m].append(r)
            print(f"| {s} | {m} | " + " | ".join(f"{r[k]:.0f}" if k == "IDSW" else f"{100 * r[k]:.1f}"
                                                  for k in keys) + " |")
            sys.stdout.flush()
    for m in VARIANTS:
        mean = {k: float(np.mean([r[k] for r in totals[m]])) for k in keys}
        print(f"| **mean** | {m} | " + " | ".join(f"{mean[k]:.1f}" if k == "IDSW" else f"{100 * mean[k]:.1f}"
                                                  for k in keys) + " |")


def bench_scene(scene: Path, dets_dir: Path | None) -> None:
    """Per-camera 2D quality on a simulated AIC25 scene (GT visible boxes vs tracks of its detections)."""
    from mtmc3d.io.ground_truth import iter_ground_truth
    from mtmc3d.io.motdet import read_detections

    dets_dir = dets_dir or scene / "detections"
    files = sorted(dets_dir.glob("*.txt"))
    gt_rows: dict[str, list[np.ndarray]] = {p.stem: [] for p in files}
    for f, gtf in iter_ground_truth(scene / "ground_truth.json"):
        cls_of = dict(zip(gtf.boxes.track_id.tolist(), gtf.boxes.class_id.tolist(), strict=True))
        for cam, (ids, xyxy) in gtf.visible.items():
            if cam in gt_rows and len(ids):
                c = np.array([cls_of[int(i)] for i in ids])
                gt_rows[cam].append(rows(f, ids, c, xyxy))
    keys = ("HOTA", "DetA", "AssA", "IDF1", "MOTA", "IDSW")
    print(f"\n## Quality: scene {scene} (detections {dets_dir})\n")
    print("| camera | method | " + " | ".join(keys) + " |")
    print("|---|---|" + "---:|" * len(keys))
    for p in files:
        table = read_detections(p, emb=None, kpt=False)
        g = np.concatenate(gt_rows[p.stem]) if gt_rows[p.stem] else np.zeros((0, 7))
        n = max(table.frames) + 1 if table.frames else 0
        for m in VARIANTS:
            tr = make_tracker(SCTConfig(**VARIANTS[m]), camera=p.stem)  # type: ignore[arg-type]
            outs = []
            for f in range(n):
                o = tr.update(table.frame(f))
                outs.append(rows(f, o.track_id, o.class_id, o.xyxy))
            r = score_2d(g, np.concatenate(outs) if outs else np.zeros((0, 7)))
            print(f"| {p.stem} | {m} | " + " | ".join(f"{r[k]:.0f}" if k == "IDSW" else f"{100 * r[k]:.1f}"
                                                       for k in keys) + " |")
            sys.stdout.flush()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer frames and repeats")
    ap.add_argument("--no-speed", action="store_true")
    ap.add_argument("--no-quality", action="store_true")
    ap.add_argument("--scene", type=Path, default=None, help="simulated scene folder for the quality table")
    ap.add_argument("--detections", type=Path, default=None, help="detections folder (default SCENE/detections)")
    a = ap.parse_args()
    try:
        from threadpoolctl import threadpool_limits
        threadpool_limits(1)
    except ImportError:
        pass
    if not a.no_speed:
        bench_speed([10, 20, 50, 200], 100 if a.quick else 300, 1 if a.quick else 3)
    if not a.no_quality:
        if a.scene is not None:
            bench_scene(a.scene, a.detections)
        else:
            bench_quality([1, 2] if a.quick else [1, 2, 3, 4], 200 if a.quick else 600)
    return 0


if __name__ == "__main__":
    sys.exit(main())
