"""Perception benchmark: appearance separation on simulated scenes, and the cost of the pre/post-processing.

    .venv/bin/python benchmarks/bench_perception.py                  # tiny preset, 4 simulated-ReID levels
    .venv/bin/python benchmarks/bench_perception.py --quick          # one ReID level, fewer repeats
    .venv/bin/python benchmarks/bench_perception.py --preset small --stride 10

Separation: a scene is simulated (``mtmc3d.sim``, ``det_noise = none`` so that detection rows are the exact
ground-truth visible boxes and carry identities). For every sampled frame (every ``--stride``-th) and
camera, each ground-truth visible box of a pedestrian class (Person, FourierGR1T2, AgilityDigit) with a
visible height of at least ``--min-height`` pixels gets

- the classic HSV stripe descriptor of the video crop, without a mask and with the object's instance mask
  (``masks/<cam>.h5``, the oracle that SAM 2 approximates);
- the simulator's ReID embedding, from scenes regenerated with the same seed at several ``emb_noise`` levels
  (the simulated-ReID quality; ``emb_occlusion_noise`` stays at its default).

Reported per descriptor: mean cosine distance of same-identity and different-identity pairs, ROC AUC (the
probability that a random different-identity pair is farther apart than a random same-identity pair), and
d' = (mean_diff - mean_same) / sqrt((var_same + var_diff) / 2); over all pairs (any frames, any cameras) and
over the pairs that the paper's spatial association sees (same frame, different cameras).

Speed: median of repeats of the classic descriptor (20 boxes of a 1920x1080 frame, with and without masks),
the ReID crop normalisation (20 crops to 256x128) and the YOLO pre/post-processing (letterbox 1920x1080 ->
640, decoding a (84, 8400) head with NMS), without any model.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.stats import rankdata

from mtmc3d.core.types import is_pedestrian
from mtmc3d.io.ground_truth import read_ground_truth
from mtmc3d.io.masks import MaskReader
from mtmc3d.io.motdet import read_detections
from mtmc3d.io.scene import Scene
from mtmc3d.io.video import VideoReader
from mtmc3d.perception.classic import ClassicAppearance
from mtmc3d.perception.config import PerceptionConfig
from mtmc3d.perception.pose import pairwise_iou
from mtmc3d.perception.reid import ReIDCard, crop_batch
from mtmc3d.perception.yolo import decode_yolo, letterbox, to_input_tensor

PEDESTRIAN = (0, 4, 5)


# --------------------------------------------------------------------------------------------- separation
def separation(ids: np.ndarray, cams: np.ndarray, frames: np.ndarray, desc: np.ndarray) -> dict[str, float]:
    """Same- vs different-identity cosine-distance statistics of L2-normalised descriptors (N, D)."""
    d = 1.0 - desc.astype(np.float64) @ desc.astype(np.float64).T
    iu = np.triu_indices(len(ids), k=1)
    dist = d[iu]
    same = (ids[:, None] == ids[None, :])[iu]
    cross = ((frames[:, None] == frames[None, :]) & (cams[:, None] != cams[None, :]))[iu]
    out: dict[str, float] = {}
    for name, sel in (("all", np.ones_like(same)), ("xcam", cross)):
        s, o = dist[sel & same], dist[sel & ~same]
        if len(s) == 0 or len(o) == 0:
            out.update({f"{name}_same": np.nan, f"{name}_diff": np.nan, f"{name}_auc": np.nan, f"{name}_d": np.nan})
            continue
        ranks = rankdata(np.concatenate([s, o]))
        auc = (ranks[len(s):].sum() - len(o) * (len(o) + 1) / 2) / (len(s) * len(o))
        dprime = (o.mean() - s.mean()) / np.sqrt(0.5 * (s.var() + o.var()) + 1e-12)
        out.update({f"{name}_same": float(s.mean()), f"{name}_diff": float(o.mean()), f"{name}_auc": float(auc),
                    f"{name}_d": float(dprime), f"{name}_pairs": float(len(s))})
    return out


def sample_classic(scene_dir: Path, stride: int, min_height: float,
                   configs: dict[str, PerceptionConfig] | None = None) -> dict[str, np.ndarray]:
    """Classic descriptors (key ``plain`` / ``masked``, or ``<name>/plain`` ... for several configs)."""
    scene = Scene.open(scene_dir)
    gt = read_ground_truth(scene.gt_path)
    cas = {"": ClassicAppearance()} if configs is None else {k + "/": ClassicAppearance(c) for k, c in configs.items()}
    rows: dict[str, list[np.ndarray]] = {k: [] for k in ("id", "cam", "frame")}
    for p in cas:
        rows[p + "plain"], rows[p + "masked"] = [], []
    for ci, cam in enumerate(scene.camera_ids):
        video, masks = VideoReader(scene.video_path(cam)), MaskReader(scene.masks_path(cam))
        for f in gt.frames[::stride]:
            oid, xyxy = gt[f].visible_in(cam)
            cls = _class_of(gt[f], oid)
            keep = is_pedestrian(cls) & ((xyxy[:, 3] - xyxy[:, 1]) >= min_height) if len(oid) else np.zeros(0, bool)
            if not keep.any():
                continue
            oid, xyxy = oid[keep], xyxy[keep]
            img = np.ascontiguousarray(video.read(f)[..., ::-1])  # perception backends take BGR
            inst = masks.read(f)
            m = inst[None, :, :] == (oid[:, None, None] + 1)
            for p, ca in cas.items():
                rows[p + "plain"].append(ca.describe(img, xyxy))
                rows[p + "masked"].append(ca.describe(img, xyxy, m))
            rows["id"].append(oid)
            rows["cam"].append(np.full(len(oid), ci))
            rows["frame"].append(np.full(len(oid), f))
        video.close()
        masks.close()
    return {k: np.concatenate(v) for k, v in rows.items()}


def _class_of(gtf, oid: np.ndarray) -> np.ndarray:
    lookup = dict(zip(gtf.boxes.track_id.tolist(), gtf.boxes.class_id.tolist(), strict=True))
    return np.array([lookup.get(int(i), -1) for i in oid], dtype=np.int64)


def sample_sim_reid(scene_dir: Path, stride: int, min_height: float) -> dict[str, np.ndarray]:
    """Simulated ReID embeddings of the detection rows matched (IoU >= 0.9) to GT visible boxes."""
    scene = Scene.open(scene_dir)
    gt = read_ground_truth(scene.gt_path)
    rows: dict[str, list[np.ndarray]] = {k: [] for k in ("id", "cam", "frame", "emb")}
    for ci, cam in enumerate(scene.camera_ids):
        t = read_detections(scene.detections_dir() / f"{cam}.txt", emb=True, kpt=False)
        for f in gt.frames[::stride]:
            oid, xyxy = gt[f].visible_in(cam)
            d = t.frame(f)
            if not len(oid) or not len(d):
                continue
            cls = _class_of(gt[f], oid)
            keep = is_pedestrian(cls) & ((xyxy[:, 3] - xyxy[:, 1]) >= min_height)
            iou = pairwise_iou(xyxy, d.xyxy)
            r, c = linear_sum_assignment(-iou)
            ok = (iou[r, c] >= 0.9) & keep[r]
            rows["id"].append(oid[r[ok]])
            rows["emb"].append(d.embedding[c[ok]])
            rows["cam"].append(np.full(int(ok.sum()), ci))
            rows["frame"].append(np.full(int(ok.sum()), f))
    return {k: np.concatenate(v) for k, v in rows.items()}


def run_separation(args: argparse.Namespace) -> list[tuple[str, dict[str, float], int]]:
    from mtmc3d.sim.generate import generate_scene, preset_config

    levels = [0.05] if args.quick else [float(x) for x in args.levels.split(",")]
    results = []
    with tempfile.TemporaryDirectory(prefix="bench-perception-") as tmp:
        base = Path(tmp) / "base"
        cfg = preset_config(args.preset, det_noise="none", masks=True, embeddings=True, seed=args.seed)
        generate_scene(base, cfg)
        s = sample_classic(base, args.stride, args.min_height)
        for name, key in (("classic HSV stripes, no mask", "plain"), ("classic HSV stripes, instance mask", "masked")):
            results.append((name, separation(s["id"], s["cam"], s["frame"], s[key]), len(s["id"])))
        for lv in levels:
            sd = Path(tmp) / f"reid_{lv}"
            generate_scene(sd, preset_config(args.preset, det_noise="none", masks=False, embeddings=True,
                                             seed=args.seed, emb_noise=lv))
            r = sample_sim_reid(sd, args.stride, args.min_height)
            results.append((f"simulated ReID, emb_noise {lv:g}", separation(r["id"], r["cam"], r["frame"], r["emb"]),
                            len(r["id"])))
    return results


# --------------------------------------------------------------------------------------------- speed
def _median_ms(fn, repeats: int) -> float:
    fn()
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return 1000.0 * statistics.median(ts)


def run_speed(repeats: int) -> list[tuple[str, float]]:
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (1080, 1920, 3), dtype=np.uint8)
    x0 = rng.uniform(0, 1700, 20)
    y0 = rng.uniform(0, 750, 20)
    boxes = np.column_stack([x0, y0, x0 + rng.uniform(60, 200, 20), y0 + rng.uniform(150, 320, 20)])
    masks = np.zeros((20, 1080, 1920), bool)
    for k, (a, b, c, d) in enumerate(boxes.astype(int)):
        masks[k, b:d, a + (c - a) // 4:c - (c - a) // 4] = True
    ca = ClassicAppearance()
    card = ReIDCard()
    raw = np.zeros((84, 8400), np.float32)
    raw[0], raw[1] = rng.uniform(0, 640, 8400), rng.uniform(0, 640, 8400)
    raw[2], raw[3] = rng.uniform(10, 80, 8400), rng.uniform(20, 200, 8400)
    raw[4:] = rng.uniform(0, 0.3, (80, 8400)) ** 2
    hot = rng.choice(8400, 300, replace=False)
    raw[4, hot] = rng.uniform(0.3, 0.95, 300)                    # ~300 candidate persons, NMS keeps fewer
    cmap = np.full(80, -1, np.int64)
    cmap[0] = 0
    return [
        ("classic descriptor, 20 boxes, no mask", _median_ms(lambda: ca.describe(img, boxes), repeats)),
        ("classic descriptor, 20 boxes, full-image masks", _median_ms(lambda: ca.describe(img, boxes, masks), repeats)),
        ("ReID crops 20 x 256x128, normalised", _median_ms(lambda: crop_batch(img, boxes, card), repeats)),
        ("YOLO letterbox 1920x1080 -> 640 + tensor", _median_ms(
            lambda: to_input_tensor([letterbox(img, (640, 640))[0]]), repeats)),
        ("YOLO decode (84, 8400) + NMS (300 candidates)", _median_ms(
            lambda: decode_yolo(raw, 80, cmap, 0.25, 0.7, 300), repeats)),
    ]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--preset", default="tiny")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--stride", type=int, default=3, help="sample every N-th frame")
    ap.add_argument("--min-height", type=float, default=24.0, help="minimum visible box height in pixels")
    ap.add_argument("--levels", default="0.02,0.05,0.1,0.2", help="simulated ReID emb_noise levels")
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--no-separation", action="store_true")
    args = ap.parse_args(argv)
    if not args.no_separation:
        res = run_separation(args)
        print(f"\nAppearance separation, preset {args.preset!r} seed {args.seed}, every {args.stride}th frame, "
              f"pedestrian classes, visible height >= {args.min_height:g} px\n")
        print("| descriptor | samples | same | diff | AUC | d' | same (x-cam) | diff (x-cam) | AUC (x-cam) "
              "| d' (x-cam) |")
        print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
        for name, r, n in res:
            print(f"| {name} | {n} | {r['all_same']:.3f} | {r['all_diff']:.3f} | {r['all_auc']:.3f} | "
                  f"{r['all_d']:.2f} | {r['xcam_same']:.3f} | {r['xcam_diff']:.3f} | {r['xcam_auc']:.3f} | "
                  f"{r['xcam_d']:.2f} |")
    sp = run_speed(3 if args.quick else args.repeats)
    print("\nCost (median ms, one core, no model)\n")
    print("| step | ms |")
    print("|---|---:|")
    for name, ms in sp:
        print(f"| {name} | {ms:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
