"""Viewer and report benchmark: cost of drawing, of the bird's-eye figure / video and of the HTML report.

    .venv/bin/python benchmarks/bench_viz.py            # full sizes
    .venv/bin/python benchmarks/bench_viz.py --quick    # fewer frames and repeats

Synthetic data made here: N objects walking random smooth paths on a 30 x 20 m floor for F frames (boxes of
the default person size), 4 cameras 6 m high at the corners looking at the middle, 1920 x 1080 images.
No scene files are read: "render (grey canvas)" is draw + mp4 encode without decoding a video.
Prints one table row per case: median over the repeats, from wall time and from this process's CPU time
(on a shared, loaded machine the CPU column is the stable one; OpenCV's encoder threads count in it).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from mtmc3d.geometry.camera import Camera
from mtmc3d.io.scene import Scene
from mtmc3d.io.submission import BoxTable
from mtmc3d.viz.bev import bev_video, draw_bev_frame, save_bev_png, video_canvas
from mtmc3d.viz.common import FrameIndex
from mtmc3d.viz.config import VizConfig
from mtmc3d.viz.overlay import draw_boxes, render_video
from mtmc3d.viz.report import write_report

W, H = 1920, 1080


def make_table(n_obj: int, n_frames: int, seed: int = 0) -> BoxTable:
    rng = np.random.default_rng(seed)
    f = np.arange(n_frames)
    start = rng.uniform([2, 2], [28, 18], size=(n_obj, 2))
    phase = rng.uniform(0, 2 * np.pi, size=(n_obj, 1))
    xy = start[:, None, :] + 3.0 * np.stack([np.sin(f / 90 + phase), np.cos(f / 70 + phase)], axis=-1)
    n = n_obj * n_frames
    centre = np.concatenate([xy.reshape(-1, 2), np.full((n, 1), 0.95)], axis=1)
    return BoxTable(np.zeros(n, int), np.zeros(n, int), np.repeat(np.arange(1, n_obj + 1), n_frames),
                    np.tile(f, n_obj), centre, np.tile([0.6, 0.46, 1.9], (n, 1)), rng.uniform(-3, 3, n))


def cameras() -> list[Camera]:
    pos = [(0, 0, 6), (30, 0, 6), (30, 20, 6), (0, 20, 6)]
    return [Camera.look_at(f"Camera_{i:02d}" if i else "Camera", p, (15, 10, 0), width=W, height=H, hfov_deg=80)
            for i, p in enumerate(pos)]


def median_time(fn: Callable[[], object], repeats: int) -> tuple[float, float]:
    """(median wall seconds, median CPU seconds of this process) over ``repeats`` calls."""
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return statistics.median(wall), statistics.median(cpu)


def per_ms(t: tuple[float, float], k: float = 1.0) -> tuple[float, float]:
    return t[0] * 1e3 / k, t[1] * 1e3 / k


def per_s(t: tuple[float, float], frames: int) -> tuple[float, float]:
    return frames / t[0], frames / max(t[1], 1e-9)


def bench_size(scene: Scene, tmp: Path, n_obj: int, n_frames: int, video_frames: int, repeats: int
               ) -> list[tuple[str, float, float, str]]:
    """All cases for one object count."""
    cfg = VizConfig()
    cams = list(scene.cameras.values())
    table = make_table(n_obj, n_frames)
    idx = FrameIndex(table)
    f_mid = n_frames // 2
    frame_rows = idx.rows(f_mid)
    img = np.full((H, W, 3), 90, np.uint8)
    rows = []
    t = median_time(lambda: [draw_boxes(img, c, frame_rows, config=cfg) for c in cams], repeats)
    rows.append((f"draw_boxes, {n_obj} boxes, 1920x1080", *per_ms(t, len(cams)), "ms / camera frame"))
    canvas = video_canvas(scene, [table], cfg)
    window = idx.window(f_mid - cfg.trail_frames, f_mid)
    t = median_time(lambda: draw_bev_frame(canvas, window, f_mid, None, cfg), repeats * 4)
    rows.append((f"draw_bev_frame, {n_obj} ids, {cfg.trail_frames}-frame trails, "
                 f"{canvas.image.shape[1]}x{canvas.image.shape[0]}", *per_ms(t), "ms / frame"))
    t = median_time(lambda: save_bev_png(tmp / "bev.png", scene, table, table, frame=f_mid), repeats)
    rows.append((f"bev PNG (GT + pred), {n_obj} ids x {n_frames} frames", *per_ms(t), "ms"))
    sub = table[table.frame < video_frames]
    t = median_time(lambda: bev_video(scene, sub, tmp / "bev.mp4", frames=range(video_frames)), 1)
    rows.append((f"bev_video, {n_obj} ids, {video_frames} frames", *per_s(t, video_frames), "frames / s"))
    t = median_time(lambda: render_video(scene, sub, "Camera", tmp / "r.mp4", frames=range(video_frames)), 1)
    rows.append((f"render_video (grey canvas), {n_obj} boxes, 1920x1080", *per_s(t, video_frames), "frames / s"))
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    n_frames = 120 if args.quick else 900
    video_frames = 30 if args.quick else 150
    repeats = 3 if args.quick else 5
    rows: list[tuple[str, float, float, str]] = []
    with tempfile.TemporaryDirectory() as tmp_s:
        tmp = Path(tmp_s)
        from mtmc3d.io.calibration import write_calibration

        write_calibration(tmp / "calibration.json", cameras())
        scene = Scene.open(tmp)
        for n_obj in (20, 100):
            rows += bench_size(scene, tmp, n_obj, n_frames, video_frames, repeats)
        table = make_table(20, n_frames)
        imgs = [(f"img {i}", save_bev_png(tmp / f"i{i}.png", scene, table, frame=10)) for i in range(4)]
        metrics = [{"name": f"row {i}", "HOTA": 50.0 + i, "DetA": 55.0, "AssA": 45.0 + i, "LocA": 80.0}
                   for i in range(4)]
        per_class = {c: {"HOTA": 50.0, "DetA": 55.0, "AssA": 45.0, "LocA": 80.0} for c in ("Person", "Forklift")}
        t = median_time(lambda: write_report(tmp / "rep", title="bench", metrics_rows=metrics, per_class=per_class,
                                             timings={"a": 1.0, "b": 2.0}, images=imgs), repeats)
        rows.append(("write_report (3 charts + 4 figures, embedded)", *per_ms(t), "ms"))
    width = max(len(r[0]) for r in rows)
    print(f"{'case':<{width}}  {'wall':>9}  {'cpu':>9}  unit")
    for name, v, c, unit in rows:
        print(f"{name:<{width}}  {v:>9.1f}  {c:>9.1f}  {unit}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
