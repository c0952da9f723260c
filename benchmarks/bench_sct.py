"""Single-camera tracking benchmark: speed (frames/s vs detections per frame) and 2D quality (HOTA, IDF1).

    .venv/bin/python benchmarks/bench_sct.py                 # speed + quality on the built-in generator
    .venv/bin/python benchmarks/bench_sct.py --quick         # fewer frames / repeats
    .venv/bin/python benchmarks/bench_sct.py --scene DIR     # quality on a simulated scene (mtmc3d sim,
                                                             #   ground_truth.json + detections/<cam>.txt)

Speed: random constant-velocity boxes (one class, 64-D embeddings, scores U(0.5, 1)), the tracker alone
(no I/O, no embedding extraction); median of repeats.

Quality, built-in generator ("moving boxes", one synthetic camera per seed): 1920x1080 image, persons and
robots walking with random turns and bounces, depth order by the box bottom, occlusion from nearer boxes,
three full-height pillars hiding what walks behind them. Detector model after ``mtmc3d.sim.perception``
"medium": box noise 4 % of the size x (1 + 2 occ), misses above 70 % occlusion and 3 % at random, score
``0.3 + 0.65 IoU (1 - 0.4 occ)`` + N(0, 0.05), ~1 false positive per frame; ReID embeddings = identity latent
(look-alike groups share 60 % of it) + per-dim noise ``0.05 + 0.12 occ``. GT rows = objects less than 90 %
occluded. Metrics: :mod:`mtmc3d.eval` (TrackEval-equal HOTA, Identity, CLEAR) with class-aware 2D IoU.
BLAS is limited to one thread (threadpoolctl, if installed): one tracker per camera is single-threaded work.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

from mtmc3d.sct import SCTConfig, make_tracker
from mtmc3d.types import Detections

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
def _iou_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N, 4) x (M, 4) IoU."""
    iw = np.clip(np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0]), 0, None)
    ih = np.clip(np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1]), 0, None)
    inter = iw * ih
    aa = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    ab = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    return inter / np.maximum(aa[:, None] + ab[None, :] - inter, 1e-9)


def moving_boxes(seed: int, n_obj: int = 30, n_frames: int = 600, dim: int = 32, n_pillars: int = 3):
    """One synthetic camera: yields (gt_ids, gt_xyxy, gt_cls, Detections with det_index) per frame."""
    rng = np.random.default_rng(seed)
    pillar_x = rng.uniform(200, W - 300, n_pillars)
    pillars = np.column_stack([pillar_x, pillar_x + rng.uniform(60, 160, n_pillars)])   # full-height occluders
    cls = np.where(rng.random(n_obj) < 0.75, 0, rng.integers(1, 4, n_obj))
    height = np.where(cls == 0, rng.uniform(120, 260, n_obj), rng.uniform(70, 140, n_obj))
    width = np.where(cls == 0, height * rng.uniform(0.35, 0.45, n_obj), height * rng.uniform(1.0, 1.6, n_obj))
    pos = rng.uniform([100, 200], [W - 100, H - 20], (n_obj, 2))          # bottom-centre
    speed = rng.uniform(1.0, 6.0, n_obj)
    heading = rng.uniform(0, 2 * np.pi, n_obj)
    groups = rng.integers(0, n_obj // 3, n_obj)                          # look-alike groups
    group_lat = rng.normal(size=(n_obj // 3, dim))
    lat = 0.6 * group_lat[groups] + 0.4 * rng.normal(size=(n_obj, dim))
    lat /= np.linalg.norm(lat, axis=1, keepdims=True)
    for _ in range(n_frames):
        heading += rng.normal(0, 0.05, n_obj) + np.where(rng.random(n_obj) < 0.01, rng.normal(0, 1.5, n_obj), 0)
        pos = pos + speed[:, None] * np.column_stack([np.cos(heading), np.sin(heading)])
        for ax, lo, hi in ((0, 50, W - 50), (1, 150, H - 5)):
            out = (pos[:, ax] < lo) | (pos[:, ax] > hi)
            heading[out] = (np.pi - heading[out]) if ax == 0 else -heading[out]
            pos[:, ax] = np.clip(pos[:, ax], lo, hi)
        scale = 0.6 + 0.4 * pos[:, 1] / H                                 # perspective: nearer = larger
        w, h = width * scale, height * scale
        true = np.column_stack([pos[:, 0] - w / 2, pos[:, 1] - h, pos[:, 0] + w / 2, pos[:, 1]])
        # occlusion by nearer objects (larger bottom y), fraction of own area covered (sum, clipped)
        iw = np.clip(np.minimum(true[:, None, 2], true[None, :, 2]) - np.maximum(true[:, None, 0], true[None, :, 0]),
                     0, None)
        ih = np.clip(np.minimum(true[:, None, 3], true[None, :, 3]) - np.maximum(true[:, None, 1], true[None, :, 1]),
                     0, None)
        nearer = pos[None, :, 1] > pos[:, None, 1]
        occ_obj = np.clip((iw * ih * nearer).sum(axis=1) / (w * h), 0, 1)
        cover = np.clip(np.minimum(true[:, None, 2], pillars[None, :, 1])
                        - np.maximum(true[:, None, 0], pillars[None, :, 0]), 0, None).sum(axis=1) / w
        occ = 1 - (1 - occ_obj) * (1 - np.clip(cover, 0, 1))
        gt = np.flatnonzero(occ < 0.9)
        det = np.flatnonzero((occ < 0.7) & (rng.random(n_obj) > 0.03))
        sig = 0.04 * (1 + 2 * occ[det])[:, None] * np.column_stack([w[det], h[det], w[det], h[det]])
        noisy = true[det] + rng.normal(size=(det.size, 4)) * sig
        noisy[:, 2:] = np.maximum(noisy[:, 2:], noisy[:, :2] + 4)
        iou = np.diag(_iou_rows(noisy, true[det])) if det.size else np.zeros(0)
        score = np.clip(0.3 + 0.65 * iou * (1 - 0.4 * occ[det]) + rng.normal(0, 0.05, det.size), 0.05, 0.99)
        emb = lat[det] + rng.normal(size=(det.size, dim)) * (0.05 + 0.12 * occ[det])[:, None]
        n_fp = rng.poisson(1.0)
        fp_wh = rng.uniform([30, 60], [120, 250], (n_fp, 2))
        fp_xy = rng.uniform([0, 0], [W - 120, H - 250], (n_fp, 2))
        fp = np.column_stack([fp_xy, fp_xy + fp_wh])
        xyxy = np.concatenate([noisy, fp])
        scores = np.concatenate([score, rng.uniform(0.3, 0.7, n_fp)])
        classes = np.concatenate([cls[det], rng.integers(0, 4, n_fp)])
        embs = np.concatenate([emb, rng.normal(size=(n_fp, dim))]).astype(np.float32)
        embs /= np.linalg.norm(embs, axis=1, keepdims=True)
        yield gt, true[gt], cls[gt], Detections(xyxy=xyxy, score=scores, class_id=classes, embedding=embs)


def score_camera(gt_rows, tr_rows) -> dict[str, float]:
    """gt_rows / tr_rows: (time, id, cls, xyxy(4)) arrays -> HOTA, DetA, AssA, IDF1, MOTA, IDSW."""
    from mtmc3d.eval.clear import clear_sequence
    from mtmc3d.eval.hota import hota_sequence
    from mtmc3d.eval.identity import identity_sequence
    from mtmc3d.eval.sequence import build_sequence
    from mtmc3d.eval.similarity import iou_2d_pairs

    g, t = gt_rows, tr_rows

    def sim(gr: np.ndarray, tr: np.ndarray) -> np.ndarray:
        return iou_2d_pairs(g[gr, 3:7], t[tr, 3:7]) * (g[gr, 2] == t[tr, 2])

    seq = build_sequence(g[:, 0], g[:, 1], t[:, 0], t[:, 1], sim)
    h = hota_sequence(seq).summary()
    idf = identity_sequence(seq)
    clr = clear_sequence(seq)
    return {"HOTA": h["HOTA"], "DetA": h["DetA"], "AssA": h["AssA"], "IDF1": idf["IDF1"], "MOTA": clr["MOTA"],
            "IDSW": clr["IDSW"]}


def run_camera(frames, variant: str) -> tuple[np.ndarray, np.ndarray]:
    tr = make_tracker(SCTConfig(**VARIANTS[variant]))  # type: ignore[arg-type]
    gts, outs = [], []
    for f, (gid, gxy, gcls, dets) in enumerate(frames):
        gts.append(np.column_stack([np.full(gid.size, f), gid, gcls, gxy]))
        o = tr.update(dets)
        outs.append(np.column_stack([np.full(len(o), f), o.track_id, o.class_id, o.xyxy]))
    return np.concatenate(gts), np.concatenate(outs)


def bench_quality(seeds: list[int], n_frames: int) -> None:
    print(f"\n## Quality: moving-boxes generator, medium detection noise, {n_frames} frames per camera\n")
    keys = ("HOTA", "DetA", "AssA", "IDF1", "MOTA", "IDSW")
    print("| camera (seed) | method | " + " | ".join(keys) + " |")
    print("|---|---|" + "---:|" * len(keys))
    totals: dict[str, list[dict[str, float]]] = {m: [] for m in VARIANTS}
    for s in seeds:
        frames = list(moving_boxes(s, n_frames=n_frames))
        for m in VARIANTS:
            r = score_camera(*run_camera(frames, m))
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
                gt_rows[cam].append(np.column_stack([np.full(len(ids), f), ids, c, xyxy]))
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
                outs.append(np.column_stack([np.full(len(o), f), o.track_id, o.class_id, o.xyxy]))
            r = score_camera(g, np.concatenate(outs) if outs else np.zeros((0, 7)))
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
