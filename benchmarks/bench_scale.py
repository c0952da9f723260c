"""Scale benchmarks: tracker-core throughput, end-to-end ``track``, cost curves, memory, depth I/O, batch.

    .venv/bin/python benchmarks/bench_scale.py all            # everything (a few minutes on 2 cores)
    .venv/bin/python benchmarks/bench_scale.py core curves    # selected parts: core e2e curves rss depth batch

The simulator renders a 1920x1080 camera-frame in about a second, too slow for thousands of camera-frames, so
the inputs here are built by this script: cameras on a ring 6-8 m high around a 30 x 20 m floor, objects of
the six classes (70 % persons) as yaw-rotated boxes moving on smooth closed paths; per camera and frame the
detections are the projected boxes with 2 % jitter and ReID-like embeddings (identity latent + noise, 128-D),
and the depth is ray-cast exactly (floor plane + the boxes, vectorised slab test inside each projected box).
For the tracker core the depth is rendered in memory outside the timed region and handed to the pipeline
through its depth source (no decoding); for the end-to-end and memory runs it is written with
``mtmc3d.io.depth.DepthWriter`` (gzip level 4, 256 x 256 chunks) and read by the pipeline as usual.

Every table reports the median of ``--repeats`` runs where repeats are made. Timings on this shared 2-core
machine vary with the other engineers' load; the docs state the load seen.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mtmc3d.core.types import Detections, default_sizes
from mtmc3d.geometry.camera import Camera

ROOM = (30.0, 20.0)
EMB_DIM = 128
PY = sys.executable


# ============================================================================================ synthetic inputs
@dataclass
class Model:
    """A synthetic scene: cameras and per-frame object boxes (world frame, metres, radians)."""

    cameras: list[Camera]
    centre: np.ndarray  # (F, M, 3) box centres
    size: np.ndarray  # (M, 3) w, l, h
    yaw: np.ndarray  # (F, M)
    class_id: np.ndarray  # (M,)
    latent: np.ndarray  # (M, EMB_DIM) identity embedding
    seed: int

    @property
    def frames(self) -> int:
        return self.centre.shape[0]


def make_model(n_cams: int, n_obj: int, n_frames: int, width: int = 1920, height: int = 1080,
               seed: int = 0) -> Model:
    rng = np.random.default_rng(seed)
    cams = []
    for k in range(n_cams):
        a = 2 * np.pi * k / max(n_cams, 1) + 0.3
        pos = (ROOM[0] / 2 + 0.55 * ROOM[0] * np.cos(a), ROOM[1] / 2 + 0.6 * ROOM[1] * np.sin(a), 6.0 + 2.0 * (k % 2))
        target = (ROOM[0] / 2 + rng.uniform(-4, 4), ROOM[1] / 2 + rng.uniform(-3, 3), 0.0)
        cams.append(Camera.look_at("Camera" if k == 0 else f"Camera_{k:02d}", pos, target, width=width,
                                   height=height, hfov_deg=75.0))
    cls = np.where(rng.random(n_obj) < 0.7, 0, rng.integers(1, 6, n_obj))
    size = default_sizes()[cls] * rng.uniform(0.92, 1.08, (n_obj, 1))
    t = np.arange(n_frames)[:, None] / 30.0
    speed = np.where(cls == 0, 1.2, 0.8)[None, :]
    ax, ay = rng.uniform(3, 11, n_obj), rng.uniform(2, 7, n_obj)
    wx = speed / np.maximum(ax, ay) * rng.uniform(0.6, 1.0, n_obj)
    px, py = rng.uniform(0, 2 * np.pi, (2, n_obj))
    cx = ROOM[0] / 2 + rng.uniform(-3, 3, n_obj)
    cy = ROOM[1] / 2 + rng.uniform(-2, 2, n_obj)
    x = cx + ax * np.sin(wx * t + px)
    y = cy + ay * np.sin(0.7 * wx * t + py)
    vx, vy = np.gradient(x, axis=0), np.gradient(y, axis=0)
    yaw = np.arctan2(vy, vx)
    centre = np.stack([x, y, np.broadcast_to(size[:, 2] / 2, x.shape)], axis=-1)
    latent = rng.normal(size=(n_obj, EMB_DIM))
    latent /= np.linalg.norm(latent, axis=1, keepdims=True)
    return Model(cams, centre, size, yaw, cls.astype(np.int64), latent, seed)


def _corners(centre: np.ndarray, size: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """(M, 8, 3) world corners of yaw-rotated boxes."""
    s = np.array([[sx, sy, sz] for sx in (-0.5, 0.5) for sy in (-0.5, 0.5) for sz in (-0.5, 0.5)])
    local = s[None] * size[:, None, :]
    c, si = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    x = local[..., 0] * c - local[..., 1] * si
    y = local[..., 0] * si + local[..., 1] * c
    return np.stack([x, y, local[..., 2]], axis=-1) + centre[:, None, :]


def project_boxes(cam: Camera, centre: np.ndarray, size: np.ndarray, yaw: np.ndarray,
                  min_px: float = 12.0) -> tuple[np.ndarray, np.ndarray]:
    """``(object indices, (K, 4) xyxy)`` of the boxes fully in front of the camera and visible in the image."""
    corners = _corners(centre, size, yaw)
    uv, z = cam.project(corners.reshape(-1, 3))
    uv, z = uv.reshape(-1, 8, 2), z.reshape(-1, 8)
    front = (z > 0.3).all(axis=1)
    lo = np.clip(uv.min(axis=1), 0, [cam.width, cam.height])
    hi = np.clip(uv.max(axis=1), 0, [cam.width, cam.height])
    ok = front & ((hi - lo) > min_px).all(axis=1)
    idx = np.flatnonzero(ok)
    return idx, np.concatenate([lo[idx], hi[idx]], axis=1)


class DepthRenderer:
    """Exact z-depth (metres, float32, NaN = no surface) of the floor and the boxes seen by one camera."""

    def __init__(self, cam: Camera, max_depth: float = 60.0):
        self.cam = cam
        u, v = np.meshgrid(np.arange(cam.width, dtype=np.float32) + 0.5, np.arange(cam.height, dtype=np.float32) + 0.5)
        Kinv = np.linalg.inv(cam.K)
        d_cam = np.stack([u, v, np.ones_like(u)], axis=-1) @ Kinv.T.astype(np.float32)  # z component = 1
        self.dirs = d_cam @ cam.R.astype(np.float32)  # (H, W, 3) world directions, camera -> world: R^T d
        c = cam.centre
        with np.errstate(divide="ignore", invalid="ignore"):
            t = -c[2] / self.dirs[..., 2]  # ray parameter = z-depth
        hit = c[None, None, :2] + t[..., None] * self.dirs[..., :2]
        inside = (t > 0) & (t < max_depth) & (hit[..., 0] >= 0) & (hit[..., 0] <= ROOM[0]) \
            & (hit[..., 1] >= 0) & (hit[..., 1] <= ROOM[1])
        self.static = np.where(inside, t, np.nan).astype(np.float32)

    def render(self, centre: np.ndarray, size: np.ndarray, yaw: np.ndarray) -> np.ndarray:
        depth = self.static.copy()
        idx, xyxy = project_boxes(self.cam, centre, size, yaw, min_px=1.0)
        c = self.cam.centre
        for k, (x1, y1, x2, y2) in zip(idx.tolist(), xyxy, strict=True):
            i1, i2 = int(np.floor(x1)), int(np.ceil(x2))
            j1, j2 = int(np.floor(y1)), int(np.ceil(y2))
            cy, sy = np.cos(yaw[k]), np.sin(yaw[k])
            rot = np.array([[cy, sy, 0], [-sy, cy, 0], [0, 0, 1.0]])  # world -> box local
            o = (rot @ (c - centre[k])).astype(np.float32)
            dl = self.dirs[j1:j2, i1:i2] @ rot.T.astype(np.float32)
            dl[np.abs(dl) < 1e-9] = 1e-9
            inv = 1.0 / dl
            half = (size[k] / 2).astype(np.float32)
            ta = (-half - o) * inv
            tb = (half - o) * inv
            lo, hi = np.minimum(ta, tb), np.maximum(ta, tb)
            tn = np.maximum(np.maximum(lo[..., 0], lo[..., 1]), lo[..., 2])  # (faster than .max(axis=-1))
            tf = np.minimum(np.minimum(hi[..., 0], hi[..., 1]), hi[..., 2])
            view = depth[j1:j2, i1:i2]
            better = (tn <= tf) & (tn > 0) & ~(view <= tn)
            view[better] = tn[better]
        return depth


def frame_detections(model: Model, cam: Camera, f: int, rng: np.random.Generator) -> Detections:
    idx, xyxy = project_boxes(cam, model.centre[f], model.size, model.yaw[f])
    wh = xyxy[:, 2:] - xyxy[:, :2]
    xyxy = xyxy + rng.normal(0, 0.02, xyxy.shape) * np.concatenate([wh, wh], axis=1)
    emb = model.latent[idx] + rng.normal(0, 0.35 / np.sqrt(EMB_DIM), (idx.size, EMB_DIM))
    emb /= np.maximum(np.linalg.norm(emb, axis=1, keepdims=True), 1e-9)
    return Detections(xyxy=xyxy, score=rng.uniform(0.6, 0.95, idx.size), class_id=model.class_id[idx],
                      embedding=emb.astype(np.float32))


def depth_frames(model: Model, k: int, sensor: bool = False) -> Iterator[np.ndarray]:
    """Camera ``k``'s depth frames, uint16 mm: exact, or through the simulator's AIC25-like sensor model
    (:data:`mtmc3d.sim.sensor.AIC25_LIKE`: texture, noise, quantisation; seeded per camera)."""
    from mtmc3d.sim.sensor import AIC25_LIKE, sensor_depth, texture_field

    cam = model.cameras[k]
    r = DepthRenderer(cam)
    rng = np.random.default_rng([model.seed, k, 77])
    tex = texture_field((cam.height, cam.width), AIC25_LIKE["texture_mm"], rng) if sensor else None
    for f in range(model.frames):
        d = r.render(model.centre[f], model.size, model.yaw[f])
        mm = np.nan_to_num(d * 1000.0, nan=0.0).round().clip(0, 65535).astype(np.uint16)
        yield sensor_depth(mm, rng, noise=AIC25_LIKE["noise"], quant_rel=AIC25_LIKE["quant_rel"],
                           texture=tex) if sensor else mm


def write_video(path: Path, model: Model, k: int) -> None:
    """Camera ``k``'s video (mp4v, 30 fps): a floor shaded by distance, every object a box of its own two
    colours (top / bottom half) drawn far to near, with per-pixel sensor noise (so the codec has texture)."""
    from mtmc3d.io.video import VideoWriter

    cam = model.cameras[k]
    rng = np.random.default_rng([model.seed, k, 99])
    colours = np.random.default_rng(model.seed).integers(30, 230, (model.size.shape[0], 2, 3)).astype(np.uint8)
    floor = DepthRenderer(cam).static
    shade = np.where(np.isfinite(floor), 200 - 5 * np.nan_to_num(floor), 40).clip(20, 230).astype(np.uint8)
    base = np.repeat(shade[..., None], 3, axis=2)
    with VideoWriter(path, 30.0, (cam.width, cam.height)) as w:
        for f in range(model.frames):
            img = base.copy()
            idx, xyxy = project_boxes(cam, model.centre[f], model.size, model.yaw[f], min_px=1.0)
            dist = np.linalg.norm(model.centre[f][idx] - cam.centre, axis=1)
            for j in np.argsort(-dist, kind="stable"):
                x1, y1, x2, y2 = (int(v) for v in xyxy[j])
                ym = (y1 + y2) // 2
                img[y1:ym, x1:x2] = colours[idx[j], 0]
                img[ym:y2, x1:x2] = colours[idx[j], 1]
            w.write(np.clip(img + rng.integers(0, 6, img.shape, dtype=np.uint8), 0, 255).astype(np.uint8))


def write_scene(root: Path, model: Model, *, depth: bool = True, compression: str | None = "gzip",
                gt: bool = False, sensor: bool = False, sim_format: bool = False, video: bool = False) -> Path:
    """The model as an AIC25 scene folder: calibration, detections (+ embeddings), depth, optional GT.

    ``sensor``: AIC25-sized depth (see :func:`depth_frames`); ``sim_format``: depth written as the simulator
    writes it (shuffle + gzip 1, :class:`mtmc3d.sim.h5chunks.StaticChunkDepthWriter`) instead of gzip 4;
    ``video``: ``videos/<cam>.mp4`` (:func:`write_video`) for the classic appearance."""
    from mtmc3d.io.calibration import MapInfo, write_calibration
    from mtmc3d.io.depth import DepthWriter
    from mtmc3d.io.motdet import write_detections
    from mtmc3d.sim.h5chunks import StaticChunkDepthWriter

    root.mkdir(parents=True, exist_ok=True)
    write_calibration(root / "calibration.json", model.cameras, MapInfo(scale=10.0, tx=0.0, ty=0.0))
    for k, cam in enumerate(model.cameras):
        rng = np.random.default_rng([model.seed, k])
        dets = [(f, frame_detections(model, cam, f, rng)) for f in range(model.frames)]
        write_detections(root / "detections" / f"{cam.id}.txt", dets)
        if video:
            write_video(root / "videos" / f"{cam.id}.mp4", model, k)
        if depth:
            path = root / "depth_maps" / f"{cam.id}.h5"
            with (StaticChunkDepthWriter(path) if sim_format else DepthWriter(path, compression=compression)) as w:
                for f, mm in enumerate(depth_frames(model, k, sensor)):
                    w.write(f, mm)
    if gt:
        from mtmc3d.core.types import Boxes3D
        from mtmc3d.io.ground_truth import GTFrame, write_ground_truth

        def frames() -> Iterator[tuple[int, GTFrame]]:
            m = model.size.shape[0]
            for f in range(model.frames):
                b = Boxes3D(centre=model.centre[f], size=model.size, yaw=model.yaw[f], class_id=model.class_id,
                            track_id=np.arange(m))
                vis = {}
                for cam in model.cameras:
                    idx, xyxy = project_boxes(cam, model.centre[f], model.size, model.yaw[f])
                    vis[cam.id] = (idx.astype(np.int64), xyxy)
                yield f, GTFrame(boxes=b, visible=vis)

        write_ground_truth(root / "ground_truth.json", frames())
    return root


def cached_scene(name: str, build: Callable[[Path], Path], work: Path) -> Path:
    """Build a benchmark scene once under ``work`` (reused by later runs)."""
    root = work / name
    if not (root / ".complete").is_file():
        t0 = time.perf_counter()
        build(root)
        (root / ".complete").write_text(f"{time.perf_counter() - t0:.1f} s\n")
    return root


# ============================================================================================ tracker core
def median(xs: list[float]) -> float:
    return float(statistics.median(xs))


def run_core(model: Model, work: Path, *, warmup: int = 10, camera_workers: int = 1,
             overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """Pipeline steps over in-memory depth (rendered outside the timed region): per-frame and per-stage cost."""
    from mtmc3d.config import PipelineConfig
    from mtmc3d.io.scene import Scene
    from mtmc3d.pipeline import Pipeline

    tag = f"core_c{len(model.cameras)}_o{model.size.shape[0]}_f{model.frames}_{model.cameras[0].width}_s{model.seed}"
    root = cached_scene(tag, lambda r: write_scene(r, model, depth=False), work)
    cfg = PipelineConfig().with_overrides({"run.camera_workers": camera_workers, **(overrides or {})})
    renderers = {c.id: DepthRenderer(c) for c in model.cameras}
    step_s: list[float] = []
    cpu_s = 0.0
    boxes = 0
    with Pipeline(cfg, Scene.open(root), root / "detections", scene_id=1) as pipe:
        snap: dict[str, float] = {}
        for f in range(model.frames):
            depth = {cid: r.render(model.centre[f], model.size, model.yaw[f]) for cid, r in renderers.items()}
            pipe.depth_source = lambda frame, boxes=None, d=depth: (lambda cam, roi=None: d.get(cam))  # type: ignore
            if f == warmup:
                snap = dict(pipe.timer.seconds)
            t0, c0 = time.perf_counter(), time.process_time()
            out = pipe.step(f)
            dt, dc = time.perf_counter() - t0, time.process_time() - c0
            if f >= warmup:
                step_s.append(dt)
                cpu_s += dc
                boxes += len(out.boxes)
        stages = {k: v - snap.get(k, 0.0) for k, v in pipe.timer.seconds.items() if k not in ("open_inputs",)}
    n = len(step_s)
    total = sum(step_s)
    return {"frames": n, "seconds": total, "fps": n / total, "ms_per_frame": 1000 * total / n,
            "cpu_ms_per_frame": 1000 * cpu_s / n, "fps_cpu": n / max(cpu_s, 1e-9),
            "ms_median": 1000 * median(step_s), "boxes_per_frame": boxes / n,
            "stage_ms": {k: 1000 * v / n for k, v in stages.items()}}


def bench_core(work: Path, repeats: int) -> dict[str, Any]:
    model = make_model(8, 20, 70, seed=1)
    runs = [run_core(model, work) for _ in range(repeats)]
    best = sorted(runs, key=lambda r: r["ms_per_frame"])[len(runs) // 2]
    thr2 = run_core(model, work, camera_workers=2)
    print("\n## Tracker core: 8 cameras x 20 objects, 1920x1080, depth in memory (60 timed frames after 10)")
    print(f"median of {repeats}: {best['fps']:.1f} scene-frames/s wall ({best['ms_per_frame']:.1f} ms/frame, "
          f"per-frame median {best['ms_median']:.1f} ms), CPU {best['cpu_ms_per_frame']:.1f} ms/frame "
          f"({best['fps_cpu']:.1f} frames per CPU-second), {best['boxes_per_frame']:.1f} boxes/frame; "
          f"camera_workers=2: {thr2['fps']:.1f} scene-frames/s wall")
    print(f"{'stage':<20} {'ms/frame':>9} {'share':>7}")
    top = {k: v for k, v in best["stage_ms"].items() if "." not in k}
    tot = sum(top.values())
    for k, v in sorted(best["stage_ms"].items(), key=lambda kv: ("." in kv[0], -kv[1])):
        print(f"{k:<20} {v:>9.2f} {100 * v / tot:>6.1f}%")
    return {"core": best, "core_runs_fps": [r["fps"] for r in runs], "core_camera_workers_2": thr2}


def bench_presets(work: Path, repeats: int) -> dict[str, Any]:
    """The tracker core with the default configuration and with the paper's, interleaved in one process (the
    ratio is what the machine's noise leaves comparable)."""
    from mtmc3d.config import PRESETS

    model = make_model(8, 20, 70, seed=1)
    runs: dict[str, list[dict[str, Any]]] = {"default": [], "paper": []}
    for _ in range(repeats):
        for name in runs:
            runs[name].append(run_core(model, work, overrides=PRESETS[name]))
    print("\n## Tracker core by preset: 8 cameras x 20 objects, 1920x1080, depth in memory (interleaved)")
    print(f"{'preset':<10} {'scene-frames/s':>14} {'ms/frame':>9} {'CPU ms/frame':>12}  stages (ms/frame)")
    out = {}
    for name, rs in runs.items():
        best = sorted(rs, key=lambda r: r["ms_per_frame"])[len(rs) // 2]
        out[name] = best
        st = {k: v for k, v in best["stage_ms"].items() if "." not in k}
        print(f"{name:<10} {best['fps']:>14.1f} {best['ms_per_frame']:>9.1f} {best['cpu_ms_per_frame']:>12.1f}  "
              + ", ".join(f"{k} {v:.1f}" for k, v in sorted(st.items(), key=lambda kv: -kv[1])))
    print(f"default / paper time per frame: {out['default']['ms_per_frame'] / out['paper']['ms_per_frame']:.2f}")
    return {"presets": out}


VARIANTS = [{}, {"lift.voxel_size": 0.1}, {"lift.max_pixels_per_view": 500},
            {"lift.voxel_size": 0.1, "lift.max_pixels_per_view": 500}, {"lift.mode": "baseline"}]


def bench_core_variants(work: Path) -> dict[str, Any]:
    """The core with cheaper lift settings (speed only; their accuracy is the lift stage's question)."""
    model = make_model(8, 20, 40, seed=1)
    rows = []
    print("\n## Tracker core with cheaper lift settings (8 x 20, 1920x1080, 30 timed frames after 10)")
    print(f"{'overrides':<56} {'CPU ms/frame':>12} {'frames/CPU-s':>12} {'dbscan':>7} {'mask':>6}")
    for over in VARIANTS:
        r = run_core(model, work, overrides=over)
        st = r["stage_ms"]
        label = " ".join(f"{k}={v}" for k, v in over.items()) or "(defaults)"
        rows.append({"overrides": over, **{k: r[k] for k in ("cpu_ms_per_frame", "fps_cpu", "ms_per_frame")}})
        print(f"{label:<56} {r['cpu_ms_per_frame']:>12.1f} {r['fps_cpu']:>12.1f} {st.get('lift.dbscan', 0):>7.1f} "
              f"{st.get('lift.mask', 0) + st.get('observe.mask', 0):>6.1f}")
    return {"core_variants": rows}


KERNEL_VARIANTS = [{}, {"lift.kernels": "numpy"}, {"lift.kernels": "numpy", "lift.threads": 1}]


def bench_kernels(work: Path, repeats: int = 3) -> dict[str, Any]:
    """The tracker core with the DBSCAN implementations, interleaved runs in one process (median of 3)."""
    from mtmc3d.lift.kernels import HAVE_NUMBA

    model = make_model(8, 20, 40, seed=1)
    variants = KERNEL_VARIANTS if HAVE_NUMBA else KERNEL_VARIANTS[1:]
    runs: dict[int, list[dict[str, Any]]] = {i: [] for i in range(len(variants))}
    for _ in range(repeats):
        for i, over in enumerate(variants):
            runs[i].append(run_core(model, work, overrides=over))
    print("\n## Tracker core by DBSCAN implementation (8 x 20, 1920x1080, 30 timed frames after 10, interleaved)")
    print(f"{'overrides':<48} {'wall ms':>8} {'frames/s':>9} {'CPU ms':>7} {'dbscan':>7}")
    rows = []
    for i, over in enumerate(variants):
        med = sorted(runs[i], key=lambda r: r["ms_per_frame"])[len(runs[i]) // 2]
        label = " ".join(f"{k}={v}" for k, v in over.items()) or "(defaults: lift.kernels=auto -> numba)"
        rows.append({"overrides": over, **{k: med[k] for k in ("ms_per_frame", "fps", "cpu_ms_per_frame")},
                     "dbscan_ms": med["stage_ms"].get("lift.dbscan", 0.0)})
        print(f"{label:<48} {med['ms_per_frame']:>8.1f} {med['fps']:>9.1f} {med['cpu_ms_per_frame']:>7.1f} "
              f"{med['stage_ms'].get('lift.dbscan', 0.0):>7.1f}")
    return {"kernels": rows}


def bench_detections(work: Path) -> dict[str, Any]:
    """Opening and reading a 9000-frame x 20-row camera file with 512-D embeddings: table vs stream."""
    from mtmc3d.io.detstream import open_detections
    from mtmc3d.io.motdet import read_detections, write_detections

    root = work / "detfile_9000x20_512"
    txt = root / "Camera_0001.txt"
    if not (root / ".complete").is_file():
        root.mkdir(parents=True, exist_ok=True)
        rng = np.random.default_rng(0)
        pairs = []
        for f in range(9000):
            xy = rng.uniform(0, 1800, (20, 2))
            pairs.append((f, Detections(xyxy=np.column_stack([xy, xy + 50]), score=rng.uniform(0.3, 1, 20),
                                        class_id=rng.integers(0, 6, 20),
                                        embedding=rng.normal(size=(20, 512)).astype(np.float32))))
        write_detections(txt, pairs)
        (root / ".complete").write_text("ok\n")
    print("\n## Detection file: 9000 frames x 20 rows, 512-D embeddings (files in the page cache)")
    print(f"{'reader':<28} {'open s':>7} {'us/frame':>9}")
    rows = []
    for name, fn in (("table (read_detections)", lambda: read_detections(txt)),
                     ("stream (open_detections)", lambda: open_detections(txt))):
        t0 = time.perf_counter()
        obj = fn()
        t_open = time.perf_counter() - t0
        t0 = time.perf_counter()
        for f in range(9000):
            obj.frame(f)
        per = (time.perf_counter() - t0) / 9000
        rows.append({"reader": name, "open_s": t_open, "us_per_frame": 1e6 * per})
        print(f"{name:<28} {t_open:>7.2f} {1e6 * per:>9.0f}")
    return {"detections": rows}


# ============================================================================================ end to end
E2E_VARIANTS = {  # label -> overrides; interleaved in one process (the ratios are what a loaded machine keeps)
    "embeddings, in step": {"run.decode_ahead": False},
    "embeddings, ahead": {"run.decode_ahead": True},
    "classic appearance, in step": {"perception.embedder": "classic", "run.decode_ahead": False},
    "classic appearance, ahead": {"perception.embedder": "classic", "run.decode_ahead": True},
}


def run_track(root: Path, out: Path, overrides: dict[str, Any]) -> dict[str, Any]:
    """``Pipeline.run`` on a scene as ``mtmc3d track`` does: wall and CPU time, main and worker stages, sha."""
    import hashlib

    from mtmc3d.config import PipelineConfig
    from mtmc3d.io.scene import Scene
    from mtmc3d.pipeline import Pipeline

    cfg = PipelineConfig().with_overrides(overrides)
    with Pipeline(cfg, Scene.open(root), root / "detections", scene_id=1) as pipe:
        c0 = time.process_time()
        summary = pipe.run(out, progress=False)
        cpu = time.process_time() - c0
        backend = pipe.inflate_backend
    n = summary.frames
    return {"fps": n / summary.seconds, "ms_per_frame": 1000 * summary.seconds / n, "cpu_ms_per_frame": 1000 * cpu / n,
            "frames": n, "stages_ms": summary.timings["ms_per_frame"], "inflate": backend,
            "worker_ms": summary.timings["worker"]["ms_per_frame"], "sha": hashlib.sha256(out.read_bytes()).hexdigest()}


def bench_e2e(work: Path, repeats: int = 1) -> dict[str, Any]:
    """``track`` on files (detections + embeddings or video, gzip depth), 8 cameras x 20 objects at 1920x1080,
    60 frames, with the bench's clean depth and with AIC25-sized depth (the simulator's sensor model)."""
    from mtmc3d.lift.kernels import HAVE_NUMBA, ensure_compiled

    if HAVE_NUMBA:  # a one-time cost per process (import + cached kernel), not per frame: reported apart
        t0 = time.perf_counter()
        ensure_compiled()
        print(f"(numba kernel loaded in {time.perf_counter() - t0:.2f} s, once per process)")
    model = make_model(8, 20, 60, seed=1)
    roots = {"clean": cached_scene("e2e_video_c8_o20_f60_1080", lambda r: write_scene(r, model, video=True), work),
             "AIC25-like": cached_scene("e2e_video_aic25_c8_o20_f60_1080",
                                        lambda r: write_scene(r, model, video=True, sensor=True), work)}
    runs: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for _ in range(repeats):
        for dk, root in roots.items():
            for label, over in E2E_VARIANTS.items():
                runs.setdefault((dk, label), []).append(run_track(root, work / "e2e.txt", over))
    full = run_track(roots["AIC25-like"], work / "e2e.txt", {"run.depth_regions": False, "run.decode_ahead": False,
                                                             "perception.embedder": "files"})
    print(f"\n## End-to-end track: 8 cameras x 20 objects, 1920x1080, gzip depth + detection files, 60 frames, "
          f"median of {repeats}")
    print(f"{'depth':<11} {'MiB/frame':>9} {'variant':<30} {'frames/s':>8} {'ms/frame':>8} {'CPU ms':>7}  "
          "main thread (ms/frame) | worker")
    out: dict[str, Any] = {}
    for (dk, label), rs in runs.items():
        r = sorted(rs, key=lambda x: x["ms_per_frame"])[len(rs) // 2]
        mib = (roots[dk] / "depth_maps" / "Camera.h5").stat().st_size / 2**20 / 60
        top = {k: v for k, v in r["stages_ms"].items() if "." not in k or k.endswith(".depth_read")}
        worker = {k: v for k, v in r["worker_ms"].items() if k != "ahead"}
        out[f"{dk} / {label}"] = {**r, "mib_per_frame": mib, "runs_fps": [x["fps"] for x in rs]}
        print(f"{dk:<11} {mib:>9.2f} {label:<30} {r['fps']:>8.1f} {r['ms_per_frame']:>8.1f} "
              f"{r['cpu_ms_per_frame']:>7.1f}  "
              + ", ".join(f"{k} {v:.1f}" for k, v in sorted(top.items(), key=lambda kv: -kv[1]))
              + " | " + ", ".join(f"{k} {v:.1f}" for k, v in sorted(worker.items(), key=lambda kv: -kv[1])))
    # in step and ahead give the same bytes for each depth kind and appearance source
    groups: dict[tuple[str, str], set[str]] = {}
    for (dk, label), rs in runs.items():
        groups.setdefault((dk, label.split(",")[0]), set()).update(r["sha"] for r in rs)
    same = all(len(v) == 1 for v in groups.values())
    full_same = full["sha"] in groups[("AIC25-like", "embeddings")]
    print(f"inflate backend: {full['inflate']}; submission bytes identical in step / ahead (each depth kind and "
          f"appearance source): {same}; whole frames (run.depth_regions=false, in step): {full['fps']:.1f} "
          f"frames/s, same bytes as region reads: {full_same}")
    if not (same and full_same):
        raise SystemExit("e2e: outputs differ between variants")
    out["whole frames"] = full
    return {"e2e": out}


# ============================================================================================ cost curves
def bench_curves(work: Path) -> dict[str, Any]:
    rows = []
    print("\n## Cost curves (tracker core, 1920x1080, depth in memory, 30 timed frames after 10)")
    print(f"{'cameras':>7} {'objects':>7} {'ms/frame':>9} {'CPU ms':>7} {'sct':>6} {'mtmc':>6} {'lift':>7}")
    for cams, objs in [(2, 20), (4, 20), (8, 20), (12, 20), (8, 5), (8, 50)]:
        r = run_core(make_model(cams, objs, 40, seed=2), work)
        st = r["stage_ms"]
        rows.append({"cameras": cams, "objects": objs, **{k: r[k] for k in ("ms_per_frame", "cpu_ms_per_frame")},
                     "stage_ms": st})
        print(f"{cams:>7} {objs:>7} {r['ms_per_frame']:>9.1f} {r['cpu_ms_per_frame']:>7.1f} {st.get('sct', 0):>6.1f} "
              f"{st.get('mtmc', 0):>6.1f} {st.get('lift', 0):>7.1f}")
    # frames: per-window cost over one long run (does the cost per frame drift with the sequence length?)
    model = make_model(4, 20, 600, width=960, height=540, seed=3)
    tag = "frames_c4_o20_f600_960"
    root = cached_scene(tag, lambda r: write_scene(r, model, depth=False), work)
    from mtmc3d.config import PipelineConfig
    from mtmc3d.io.scene import Scene
    from mtmc3d.pipeline import Pipeline

    rend = {c.id: DepthRenderer(c) for c in model.cameras}
    win: dict[int, float] = {}
    with Pipeline(PipelineConfig(), Scene.open(root), root / "detections", scene_id=1) as pipe:
        for f in range(model.frames):
            depth = {cid: r.render(model.centre[f], model.size, model.yaw[f]) for cid, r in rend.items()}
            pipe.depth_source = lambda frame, boxes=None, d=depth: (lambda cam, roi=None: d.get(cam))  # type: ignore
            c0 = time.process_time()
            pipe.step(f)
            win[f // 100] = win.get(f // 100, 0.0) + time.process_time() - c0
    print("\nframes window (4 cameras x 20 objects, 960x540): CPU ms/frame per 100-frame window: "
          + ", ".join(f"{100 * k}-{100 * k + 99}: {10 * v:.1f}" for k, v in sorted(win.items())))
    return {"curves": rows, "frames_windows_cpu_ms": {str(k): 10 * v for k, v in win.items()}}


# ============================================================================================ memory
RSS_RUNS = [  # (cameras, objects, frames) at 640x360, gzip depth
    (2, 10, 300), (2, 10, 3000), (4, 10, 300), (8, 10, 300), (2, 40, 300)]


def peak_rss_of_track(scene: Path, out: Path, extra: tuple[str, ...] = ()) -> tuple[float, float]:
    """``(peak RSS MiB, seconds)`` of ``mtmc3d track`` run as a child process (ru_maxrss of the children)."""
    code = ("import resource, subprocess, sys, time; t = time.perf_counter(); "
            "r = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL); "
            "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, time.perf_counter() - t, r.returncode)")
    cmd = [PY, "-c", code, PY, "-m", "mtmc3d.cli", "track", str(scene), "-o", str(out), "--no-progress", *extra]
    kb, secs, rc = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout.split()
    if rc != "0":
        raise RuntimeError(f"track failed on {scene}")
    return int(kb) / 1024, float(secs)


def proc_status() -> dict[str, float]:
    """VmHWM (peak RSS), VmRSS, RssAnon, RssFile of this process in MiB (Linux /proc)."""
    out = {}
    for line in Path("/proc/self/status").read_text().splitlines():
        key, _, val = line.partition(":")
        if key in ("VmHWM", "VmRSS", "RssAnon", "RssFile"):
            out[key] = int(val.split()[0]) / 1024
    return out


def rss_child(scene: str) -> None:
    """(child process) Memory after opening the inputs and along the run of one scene, as JSON on stdout."""
    from mtmc3d.config import PipelineConfig
    from mtmc3d.io.scene import Scene
    from mtmc3d.pipeline import Pipeline

    root = Path(scene)
    doc: dict[str, Any] = {"start": proc_status()}
    with Pipeline(PipelineConfig(), Scene.open(root), root / "detections", scene_id=1) as pipe:
        doc["inputs_open"] = proc_status()
        n = pipe.frame_count()
        marks = {n // 4, n // 2, 3 * n // 4, n - 1}
        anon_max = 0.0
        for f in range(n):
            pipe.step(f)
            if f % 50 == 0 or f in marks:
                st = proc_status()
                anon_max = max(anon_max, st["RssAnon"])
                if f in marks:
                    doc[f"frame_{f}"] = st
        doc["anon_max_sampled"] = anon_max
    print(json.dumps(doc))


def bench_rss_breakdown(work: Path) -> dict[str, Any]:
    """Where the memory is: after opening the inputs (detection tables) vs growth along the run."""
    rows = []
    print("\n## Memory along the run (in-process /proc/self/status, MiB): inputs opened -> last frame")
    print(f"{'cameras':>7} {'objects':>7} {'frames':>7} {'start':>6} {'inputs':>7} {'1/2 run':>8} {'end':>6} "
          f"{'anon end':>9} {'file end':>9} {'peak':>6}")
    for cams, objs, frames in RSS_RUNS:
        root = work / f"rss_c{cams}_o{objs}_f{frames}"
        if not (root / ".complete").is_file():
            continue
        doc = json.loads(subprocess.run([PY, __file__, "_rss_child", str(root)], check=True, capture_output=True,
                                        text=True).stdout.strip().splitlines()[-1])
        half = doc[f"frame_{frames // 2}"]
        end = doc[f"frame_{frames - 1}"]
        rows.append({"cameras": cams, "objects": objs, "frames": frames, **{k: v for k, v in doc.items()}})
        print(f"{cams:>7} {objs:>7} {frames:>7} {doc['start']['VmRSS']:>6.0f} {doc['inputs_open']['VmRSS']:>7.0f} "
              f"{half['VmRSS']:>8.0f} {end['VmRSS']:>6.0f} {end['RssAnon']:>9.0f} {end['RssFile']:>9.0f} "
              f"{end['VmHWM']:>6.0f}")
    return {"rss_breakdown": rows}


def bench_rss(work: Path) -> dict[str, Any]:
    rows = []
    print("\n## Peak RSS of `mtmc3d track` (child process, 640x360, gzip depth)")
    print(f"{'cameras':>7} {'objects':>7} {'frames':>7} {'peak RSS MiB':>13} {'seconds':>8} {'input MiB':>10}")
    for cams, objs, frames in RSS_RUNS:
        model = make_model(cams, objs, frames, width=640, height=360, seed=4)
        root = cached_scene(f"rss_c{cams}_o{objs}_f{frames}", lambda r, m=model: write_scene(r, m), work)
        mib, secs = peak_rss_of_track(root, work / f"rss_c{cams}_o{objs}_f{frames}.txt")
        size = sum(p.stat().st_size for p in root.rglob("*") if p.is_file()) / 2**20
        rows.append({"cameras": cams, "objects": objs, "frames": frames, "peak_rss_mib": mib, "seconds": secs,
                     "input_mib": size})
        print(f"{cams:>7} {objs:>7} {frames:>7} {mib:>13.0f} {secs:>8.1f} {size:>10.1f}")
    print("with --set lift.kernels=numpy (numba not imported):")
    for cams, objs, frames in RSS_RUNS[:2]:
        root = work / f"rss_c{cams}_o{objs}_f{frames}"
        mib, secs = peak_rss_of_track(root, work / f"rss_c{cams}_o{objs}_f{frames}_np.txt",
                                      ("--set", "lift.kernels=numpy"))
        rows.append({"cameras": cams, "objects": objs, "frames": frames, "peak_rss_mib": mib, "seconds": secs,
                     "kernels": "numpy"})
        print(f"{cams:>7} {objs:>7} {frames:>7} {mib:>13.0f} {secs:>8.1f}")
    return {"rss": rows}


# ============================================================================================ depth I/O
def _direct_gzip_read(ds: Any) -> np.ndarray:
    """Prototype: read the raw gzip chunks (h5py, under its lock) and inflate them with zlib (GIL released)."""
    import zlib

    h, w = ds.shape
    ch, cw = ds.chunks
    out = np.empty((h, w), dtype=ds.dtype)
    for y in range(0, h, ch):
        for x in range(0, w, cw):
            _, raw = ds.id.read_direct_chunk((y, x))
            block = np.frombuffer(zlib.decompress(raw), dtype=ds.dtype).reshape(ch, cw)
            out[y:y + ch, x:x + cw] = block[:min(ch, h - y), :min(cw, w - x)]
    return out


def bench_depth(work: Path, frames: int = 12) -> dict[str, Any]:
    from concurrent.futures import ThreadPoolExecutor

    from mtmc3d.io.depth import DepthReader

    model = make_model(8, 20, frames, seed=5)
    paths = {}
    for comp in ("gzip", None):
        name = f"depth_{comp or 'none'}"
        paths[comp] = cached_scene(name, lambda r, c=comp: write_scene(r, model, compression=c), work)
    cam = model.cameras[0].id
    _, boxes = project_boxes(model.cameras[0], model.centre[0], model.size, model.yaw[0])
    per_frame = [project_boxes(model.cameras[0], model.centre[f], model.size, model.yaw[f])[1] for f in range(frames)]
    person = tuple(int(v) for v in boxes[0])
    union = (int(boxes[:, 0].min()), int(boxes[:, 1].min()), int(boxes[:, 2].max()), int(boxes[:, 3].max()))
    rows = []
    print(f"\n## Depth read, one 1920x1080 uint16 frame (h5py, 256x256 chunks), median over {frames} frames")
    print(f"{'file':<6} {'MiB/frame':>9} {'read':<34} {'ms/frame':>9}")
    for comp, root in paths.items():
        p = root / "depth_maps" / f"{cam}.h5"
        mib = p.stat().st_size / 2**20 / frames
        with DepthReader(p) as r:
            cases: list[tuple[str, Callable[[int], Any]]] = [
                ("raw full frame (uint16)", lambda f: r.read_raw(f)),
                ("full frame -> float32 m", lambda f: r.read(f)),
                (f"ROI one box {person[2] - person[0]}x{person[3] - person[1]}", lambda f: r.read(f, person)),
                (f"ROI union of boxes {union[2] - union[0]}x{union[3] - union[1]}", lambda f: r.read(f, union)),
                (f"read_regions, the frame's {len(boxes)} boxes", lambda f: r.read_regions(f, per_frame[f])),
            ]
            if comp == "gzip":
                ds0 = r._dataset(0)
                if ds0.chunks and ds0.compression == "gzip" and not ds0.shuffle:
                    cases.append(("direct chunks + zlib (prototype)", lambda f: _direct_gzip_read(r._dataset(f))))
            for label, fn in cases:
                fn(0)
                ts = []
                for f in range(frames):
                    t0 = time.perf_counter()
                    fn(f)
                    ts.append(time.perf_counter() - t0)
                ms = 1000 * median(ts)
                rows.append({"file": comp or "none", "read": label, "ms": ms, "mib_per_frame": mib})
                print(f"{comp or 'none':<6} {mib:>9.2f} {label:<34} {ms:>9.2f}")
    # the 8 cameras of one frame: serially vs 2 threads (h5py serialises on its global lock)
    print("\n8 cameras x one frame (gzip), wall ms per scene-frame:")
    gz = paths["gzip"] / "depth_maps"
    readers = [DepthReader(gz / f"{c.id}.h5") for c in model.cameras]
    par = {}
    try:
        for label, fn in [("h5py read", lambda rd, f: rd.read_raw(f)),
                          ("direct chunks + zlib", lambda rd, f: _direct_gzip_read(rd._dataset(f)))]:
            for threads in (1, 2):
                ex = ThreadPoolExecutor(threads) if threads > 1 else None
                ts = []
                for f in range(frames):
                    t0 = time.perf_counter()
                    if ex is None:
                        for rd in readers:
                            fn(rd, f)
                    else:
                        list(ex.map(lambda rd, f=f, fn=fn: fn(rd, f), readers))
                    ts.append(time.perf_counter() - t0)
                if ex is not None:
                    ex.shutdown()
                par[f"{label}, {threads} thread(s)"] = 1000 * median(ts)
                print(f"  {label:<22} {threads} thread(s): {1000 * median(ts):8.1f}")
    finally:
        for rd in readers:
            rd.close()
    return {"depth": rows, "depth_8cams": par}


def bench_appearance(work: Path, frames: int = 30) -> dict[str, Any]:
    """Classic appearance from the video: decoding a 1920x1080 mp4v camera-frame (as decoded, BGR; and the
    former RGB read + flip back to BGR), and the descriptor's cost per box (crops vs histograms)."""
    from mtmc3d.io.video import VideoReader
    from mtmc3d.perception.classic import ClassicAppearance

    model = make_model(8, 20, 60, seed=1)
    root = cached_scene("e2e_video_c8_o20_f60_1080", lambda r: write_scene(r, model, video=True), work)
    path = root / "videos" / "Camera.mp4"
    res: dict[str, Any] = {}
    for label, read in (("read_bgr (as decoded)", lambda v, f: v.read_bgr(f)),
                        ("read RGB + flip to BGR (before)", lambda v, f: np.ascontiguousarray(v.read(f)[..., ::-1]))):
        with VideoReader(path) as v:
            ts = []
            for f in range(frames):
                t0 = time.perf_counter()
                read(v, f)
                ts.append(time.perf_counter() - t0)
        res[label] = 1000 * median(ts)
    emb = ClassicAppearance()
    per_box, crops_ms, n_boxes = [], [], []
    with VideoReader(path) as v:
        for f in range(frames):
            img = v.read_bgr(f)
            _, xyxy = project_boxes(model.cameras[0], model.centre[f], model.size, model.yaw[f])
            t0 = time.perf_counter()
            emb.crops(img, xyxy, None)
            t1 = time.perf_counter()
            emb.describe(img, xyxy)
            t2 = time.perf_counter()
            per_box.append((t2 - t1) / max(len(xyxy), 1))
            crops_ms.append((t1 - t0) / max(len(xyxy), 1))
            n_boxes.append(len(xyxy))
    res.update({"descriptor_us_per_box": 1e6 * median(per_box), "crops_us_per_box": 1e6 * median(crops_ms),
                "boxes_per_frame": float(np.mean(n_boxes))})
    print(f"\n## Classic appearance, 1920x1080 mp4v video of the e2e scene, median over {frames} frames")
    for k in ("read_bgr (as decoded)", "read RGB + flip to BGR (before)"):
        print(f"decode one camera-frame, {k:<32} {res[k]:6.2f} ms")
    print(f"descriptor ({emb.dim}-D, {emb.config.classic_crop_height}x{emb.config.classic_crop_width} crops): "
          f"{res['descriptor_us_per_box']:.0f} us per box, of which crops {res['crops_us_per_box']:.0f} us "
          f"({res['boxes_per_frame']:.1f} boxes per camera-frame)")
    return {"appearance": res}


INFLATE_FILES = {  # label -> write_scene options: the bench's files (gzip 4) and the simulator's (shuffle + gzip 1)
    "bench gzip-4, clean": {}, "bench gzip-4, AIC25-like": {"sensor": True},
    "sim shuffle+gzip-1, clean": {"sim_format": True}, "sim shuffle+gzip-1, AIC25-like": {"sim_format": True,
                                                                                          "sensor": True}}


def bench_inflate(work: Path, frames: int = 8) -> dict[str, Any]:
    """Inflate backends on both kinds of file, clean and AIC25-sized: whole-frame raw-chunk inflate and the
    region read of the frame's boxes for camera 0, and the 8 cameras' region reads on 1 and 2 threads."""
    from concurrent.futures import ThreadPoolExecutor

    from mtmc3d.io.depth import DepthReader
    from mtmc3d.io.inflate import available, resolve

    model = make_model(8, 20, frames, seed=5)
    boxes = [[project_boxes(c, model.centre[f], model.size, model.yaw[f])[1] for f in range(frames)]
             for c in model.cameras]
    backends = [*available(), "auto"]  # auto: zlib-ng or libdeflate chunk by chunk when both are installed
    rows = []
    print(f"\n## Inflate backends (installed: {', '.join(backends[:-1])}; and auto = {resolve('auto')[0]}), "
          f"1920x1080 depth, median over {frames} frames")
    print(f"{'file':<32} {'MiB/frame':>9} {'backend':<11} {'whole ms':>9} {'regions ms':>10} {'8 cams 1 thr':>12} "
          f"{'8 cams 2 thr':>12}")
    for label, kw in INFLATE_FILES.items():
        tag = "inflate_" + "_".join(f"{k}" for k in kw) if kw else "inflate_clean"
        root = cached_scene(tag, lambda r, kw=kw: write_scene(r, model, **kw), work)
        paths = [root / "depth_maps" / f"{c.id}.h5" for c in model.cameras]
        mib = paths[0].stat().st_size / 2**20 / frames
        ref: list[np.ndarray] | None = None
        for backend in backends:
            _, fn = resolve(backend)
            readers = [DepthReader(p, inflate=backend) for p in paths]
            try:
                ds0 = readers[0]._dataset(0)
                ch, cw = ds0.chunks
                whole, regions, serial, pair = [], [], [], []
                outs = []
                for f in range(frames):
                    ds = readers[0]._dataset(f)
                    raw = [ds.id.read_direct_chunk((y, x))[1] for y in range(0, ds.shape[0], ch)
                           for x in range(0, ds.shape[1], cw)]
                    t0 = time.perf_counter()
                    for b in raw:
                        fn(b, ch * cw * 2)
                    whole.append(time.perf_counter() - t0)
                    t0 = time.perf_counter()
                    outs.append(readers[0].read_regions(f, boxes[0][f]))
                    regions.append(time.perf_counter() - t0)
                    t0 = time.perf_counter()
                    for k, rd in enumerate(readers):
                        rd.read_regions(f, boxes[k][f])
                    serial.append(time.perf_counter() - t0)
                    with ThreadPoolExecutor(1) as ex:
                        t0 = time.perf_counter()
                        theirs = ex.submit(lambda f=f, rs=readers: [rs[k].read_regions(f, boxes[k][f])
                                                                    for k in range(1, 8, 2)])
                        for k in range(0, 8, 2):
                            readers[k].read_regions(f, boxes[k][f])
                        theirs.result()
                        pair.append(time.perf_counter() - t0)
            finally:
                for rd in readers:
                    rd.close()
            if ref is None:
                ref = outs
            exact = all(np.array_equal(a, b, equal_nan=True) for a, b in zip(ref, outs, strict=True))
            if not exact:
                raise SystemExit(f"inflate: {backend} decodes {label} differently from {backends[0]}")
            row = {"file": label, "mib_per_frame": mib, "backend": backend, "whole_ms": 1000 * median(whole),
                   "regions_ms": 1000 * median(regions), "cams8_1thread_ms": 1000 * median(serial),
                   "cams8_2threads_ms": 1000 * median(pair)}
            rows.append(row)
            print(f"{label:<32} {mib:>9.2f} {backend:<11} {row['whole_ms']:>9.2f} {row['regions_ms']:>10.2f} "
                  f"{row['cams8_1thread_ms']:>12.1f} {row['cams8_2threads_ms']:>12.1f}")
    print("(region reads bit-identical across backends: checked)")
    return {"inflate": rows}


# ============================================================================================ batch
def bench_batch(work: Path) -> dict[str, Any]:
    import hashlib

    from mtmc3d.batch.runner import run_batch

    scenes = []
    for k in range(1, 5):
        model = make_model(4, 10, 150, width=640, height=360, seed=10 + k)
        scenes.append(cached_scene(f"batch/scene_{k:03d}", lambda r, m=model: write_scene(r, m, gt=True), work))
    res = {}
    print("\n## Batch: 4 scenes (4 cameras x 10 objects, 640x360, 150 frames, gzip depth), 2 workers")
    print(f"{'executor':<24} {'wall s':>7} {'scene s (sum)':>14} {'track1.txt sha256':<20}")
    for executor in ("local", "dask"):
        with tempfile.TemporaryDirectory(dir=work) as tmp:
            t0 = time.perf_counter()
            b = run_batch(scenes, None, tmp, executor=executor, workers=2, timeout=900)
            wall = time.perf_counter() - t0
            digest = hashlib.sha256((Path(tmp) / "track1.txt").read_bytes()).hexdigest()
            res[executor] = {"wall_s": wall, "scene_s": sum(s.seconds for s in b.scenes), "sha256": digest,
                             "ok": b.ok, "HOTA": b.evaluation.final["HOTA"] if b.evaluation else None}
            label = "local (process pool)" if executor == "local" else "dask (LocalCluster(2))"
            print(f"{label:<24} {wall:>7.1f} {res[executor]['scene_s']:>14.1f} {digest[:16]:<20}")
    same = res["local"]["sha256"] == res["dask"]["sha256"]
    print(f"identical output bytes: {same}; HOTA {100 * (res['local']['HOTA'] or 0):.2f}")
    if not same:
        raise SystemExit("batch: local and dask outputs differ")
    return {"batch": res}


# ============================================================================================ main
PARTS = {"core": bench_core, "presets": bench_presets, "core_variants": bench_core_variants,
         "kernels": bench_kernels, "e2e": bench_e2e, "inflate": bench_inflate, "appearance": bench_appearance,
         "detections": bench_detections, "curves": bench_curves,
         "rss": bench_rss, "rss_breakdown": bench_rss_breakdown, "depth": bench_depth, "batch": bench_batch}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["_rss_child"]:
        rss_child(argv[1])
        return 0
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("parts", nargs="*", default=["all"], help=f"any of: all {' '.join(PARTS)}")
    ap.add_argument("--work", default=os.path.join(tempfile.gettempdir(), "mtmc3d-bench-scale"),
                    help="folder for the generated inputs (kept and reused)")
    ap.add_argument("--repeats", type=int, default=3, help="repeats of the core benchmark (median)")
    ap.add_argument("--json", help="also write all numbers to this JSON file")
    args = ap.parse_args(argv)
    parts = list(PARTS) if "all" in args.parts else args.parts
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1)  # as the batch workers: no BLAS threads spinning into the CPU-time figures
    print(f"# bench_scale: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f} at start, work {work}")
    results: dict[str, Any] = {"load_at_start": os.getloadavg()}
    for name in parts:
        t0 = time.perf_counter()
        kw = {"repeats": args.repeats} if name in ("core", "kernels", "presets", "e2e") else {}
        results.update(PARTS[name](work, **kw))
        print(f"({name}: {time.perf_counter() - t0:.0f} s, load average {os.getloadavg()[0]:.1f})")
    results["peak_rss_self_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
