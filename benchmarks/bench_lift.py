"""Late 3D aggregation benchmark: time per stage (mask, back-projection, DBSCAN, fit, fusion) per object and
frame, summed over cameras, at 1920x1080, against the number of objects and cameras; and the accuracy lost
by pixel subsampling / voxel downsampling / the DBSCAN backend.

Scenes are analytic renders (mtmc3d.sim.cuboids): people, forklifts and robots on a floor in an
8 m x 8 m area, seen by a ring of cameras at 10 m. Depth rendering is excluded from the timings (the issue
excludes depth decoding). Reported: median over repeats of the per-frame stage CPU times (process time, so
that other jobs on a shared machine do not inflate them) divided by the number of objects.

    .venv/bin/python benchmarks/bench_lift.py [--quick] [--accuracy-only] [--dense]

``--dense`` times one dense frame only (20 objects seen by 8 cameras, ~150 object views, the size of
bench_scale.py's tracker-core frame): ms per frame per stage, median of 9 repeats.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from mtmc3d.core.timing import StageTimer
from mtmc3d.core.types import Boxes3D, Detections, GlobalTracks
from mtmc3d.geometry.boxes import iou_3d
from mtmc3d.lift import LiftConfig, Lifter
from mtmc3d.lift.lifter import STAGES, _Members
from mtmc3d.sim.cuboids import project_boxes, render, ring_cameras

SIZES = {0: (0.6, 0.46, 1.8), 1: (1.16, 2.02, 2.5), 2: (0.7, 0.45, 0.43), 5: (0.54, 0.8, 1.7)}


def _members(tracks: GlobalTracks) -> list[list[tuple[str, int]]]:
    return [tracks.members(i) for i in range(len(tracks))]

def make_scene(n_obj: int, n_cam: int, seed: int = 0, width: int = 1920, height: int = 1080):
    rng = np.random.default_rng(seed)
    cams = ring_cameras(n_cam, radius=10.0, height=5.0, width=width, height_px=height, hfov_deg=70,
                        target=(0, 0, 0.5))
    # objects on a jittered grid (no interpenetration)
    side = int(np.ceil(np.sqrt(n_obj)))
    cells = rng.permutation(side * side)[:n_obj]
    pitch = 8.0 / side
    cls = rng.choice([0, 0, 0, 1, 2, 5], size=n_obj)
    centre, size = [], []
    for k, c in enumerate(cells):
        s = np.array(SIZES[int(cls[k])]) * rng.uniform(0.9, 1.1, size=3)
        jitter = rng.uniform(-0.15, 0.15, size=2) * pitch
        xy = np.array([(c % side + 0.5) * pitch - 4.0, (c // side + 0.5) * pitch - 4.0]) + jitter
        centre.append([xy[0], xy[1], s[2] / 2])
        size.append(s)
    gt = Boxes3D(centre=centre, size=size, yaw=np.zeros(n_obj), class_id=cls, track_id=np.arange(n_obj))
    depth, inst, tracked, members = {}, {}, {}, {k: [] for k in range(n_obj)}
    for cid, cam in cams.items():
        depth[cid], inst[cid] = render(cam, gt)
        xyxy = project_boxes(cam, gt, inst[cid])
        vis = np.flatnonzero(np.all(np.isfinite(xyxy), axis=1))
        tracked[cid] = Detections(xyxy=xyxy[vis], score=np.full(len(vis), 0.9), class_id=cls[vis])
        for row, k in enumerate(vis.tolist()):
            members[k].append((cid, row))
    tracks = GlobalTracks.from_members(track_id=np.arange(n_obj), class_id=cls, xy=gt.centre[:, :2].copy(),
                        score=np.full(n_obj, 0.8), members=[members[k] for k in range(n_obj)])
    return cams, gt, tracks, tracked, depth, inst


def run(cfg: LiftConfig, scene, repeats: int) -> tuple[dict[str, float], Boxes3D]:
    cams, _, tracks, tracked, depth, inst = scene
    per = {s: [] for s in (*STAGES, "total")}
    out = None
    for _ in range(repeats):
        lifter = Lifter(cfg, cams, timer=StageTimer(clock=time.process_time))
        t0 = time.process_time()
        out = lifter.update(0, tracks, tracked, depth.get, inst.get)
        total = time.process_time() - t0
        for s in STAGES:
            per[s].append(lifter.timer.seconds.get(s, 0.0))
        per["total"].append(total)
    n = len(tracks.track_id)
    return {s: 1e3 * float(np.median(v)) / n for s, v in per.items()}, out


def accuracy(out: Boxes3D, gt: Boxes3D) -> tuple[float, float]:
    """(mean 3D IoU with the GT box of the same id, mean centre error in cm)."""
    idx = out.track_id
    iou = np.diag(iou_3d(out, gt[idx]))
    err = np.linalg.norm(out.centre - gt.centre[idx], axis=1)
    return float(iou.mean()), 100 * float(err.mean())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer configurations and repeats")
    ap.add_argument("--accuracy-only", action="store_true", help="skip the timing grid")
    ap.add_argument("--dense", action="store_true", help="only the dense frame (20 objects x 8 cameras)")
    args = ap.parse_args()
    if args.dense:
        dense_frame()
        return
    repeats = 3 if args.quick else 5
    base = LiftConfig(yaw_refine=False)
    print("## Time per object per frame (ms, summed over cameras), depth segmenter, defaults, 1920x1080\n")
    print("| objects | cameras | pixels/obj | voxels/obj | mask | backproject | DBSCAN | fit | fusion | total |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    grid = [(5, 3), (10, 3), (20, 3), (10, 1), (10, 6)] if not args.quick else [(10, 3)]
    if args.accuracy_only:
        grid = []
    for n_obj, n_cam in grid:
        scene = make_scene(n_obj, n_cam, seed=n_obj + n_cam)
        t, _ = run(base, scene, repeats)
        pts = _points_per_object(base, scene)
        pix = _pixels_per_object(base, scene)
        print(f"| {n_obj} | {n_cam} | {pix:.0f} | {pts:.0f} | {t['mask']:.3f} | {t['backproject']:.3f} | "
              f"{t['dbscan']:.3f} | "
              f"{t['fit']:.3f} | {t['fusion']:.3f} | {t['total']:.3f} |")
    print("\n## Subsampling vs accuracy (10 objects, 3 cameras, oracle and depth masks)\n")
    print("| segmenter | mask_max_pixels | max_pixels_per_view | voxel_size | ms/object | mean 3D IoU | "
          "centre err (cm) |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    scene = make_scene(10, 3, seed=13)
    # reference: every pixel at full resolution, voxels of 0.05 m (4x below eps; without voxels the eps-pairs
    # of ~20k points per object need gigabytes)
    variants = [(0, 0, 0.05), (0, 1500, 0.05), (2000, 800, 0.1), (2000, 400, 0.1), (1000, 400, 0.1),
                (2000, 800, 0.15)]
    if args.quick:
        variants = [(0, 0, 0.05), (2000, 800, 0.1)]
    for seg in ("oracle", "depth"):
        for mask_cap, cap, vox in variants:
            cfg = LiftConfig(yaw_refine=False, segmenter=seg, mask_max_pixels=mask_cap, max_pixels_per_view=cap,
                             max_pixels_per_object=cap * 3, voxel_size=vox)
            t, out = run(cfg, scene, 1 if cap == 0 else repeats)
            iou, err = accuracy(out, scene[1])
            print(f"| {seg} | {mask_cap or 'full'} | {cap or 'all'} | {vox} | {t['total']:.3f} | "
                  f"{iou:.4f} | {err:.2f} |")


def dense_frame(repeats: int = 9) -> None:
    """Per-frame stage times (ms) of one frame of 20 objects seen by 8 cameras at 1920x1080."""
    scene = make_scene(20, 8, seed=28)
    cfg = LiftConfig(yaw_refine=False)
    t, out = run(cfg, scene, repeats)
    n = len(scene[2].track_id)
    views = len(scene[2].member_track)
    print(f"## One dense frame: {n} objects, 8 cameras, {views} object views, 1920x1080, depth segmenter, defaults\n")
    print("| mask | backproject | DBSCAN | fit | fusion | total (ms/frame) | mean 3D IoU |")
    print("|---:|---:|---:|---:|---:|---:|---:|")
    iou, _ = accuracy(out, scene[1])
    print(" | ".join(["", *(f"{t[s] * n:.2f}" for s in (*STAGES, "total")), f"{iou:.4f} |"]).strip())


def _points_per_object(cfg: LiftConfig, scene) -> float:
    """Mean number of weighted points entering DBSCAN per object (after stride and voxels)."""
    cams, _, tracks, tracked, depth, _ = scene
    lifter = Lifter(cfg, cams)
    clouds, _ = lifter._collect_points(0, _Members.of(tracks), tracks.class_id, tracked, depth.get, None)
    return float(np.mean([np.unique(np.floor(p / cfg.voxel_size), axis=0).shape[0] for p, _ in clouds]))


def _pixels_per_object(cfg: LiftConfig, scene) -> float:
    """Mean number of back-projected (stride-subsampled) pixels per object over all cameras."""
    cams, _, tracks, tracked, depth, _ = scene
    lifter = Lifter(cfg, cams)
    clouds, _ = lifter._collect_points(0, _Members.of(tracks), tracks.class_id, tracked, depth.get, None)
    return float(np.mean([p.shape[0] for p, _ in clouds]))


if __name__ == "__main__":
    main()
