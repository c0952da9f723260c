"""Cost of the multi-camera association per frame: spatial (gather + clustering) and temporal, by size.

    .venv/bin/python benchmarks/bench_mtmc.py [--frames 60] [--repeats 3]

A synthetic stream: C cameras on a ring looking at the centre of a 16 m x 16 m floor, N people walking,
every person seen by every camera (the worst case: C x N rows per frame), perfect local ids, 128-d
embeddings with noise. The first 10 frames (track start-up) are not timed. Prints the median over repeats of
the mean per-frame time in milliseconds: wall clock and, in brackets, process CPU time (less sensitive to
other jobs on a shared machine). BLAS is limited to one thread (small matrices; as in a pipeline running
one process per core).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from threadpoolctl import threadpool_limits

from mtmc3d.geometry.camera import Camera
from mtmc3d.mtmc.config import MTMCConfig
from mtmc3d.mtmc.observations import gather
from mtmc3d.mtmc.spatial import cluster
from mtmc3d.mtmc.tracker import make_associator
from mtmc3d.types import Detections

DIM = 128


def stream(n_cam: int, n_obj: int, n_frames: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    ang = np.linspace(0, 2 * np.pi, n_cam, endpoint=False)
    cams = {f"Camera_{i:02d}": Camera.look_at(f"Camera_{i:02d}", [20 * np.cos(a), 20 * np.sin(a), 10], [0, 0, 0],
                                             width=1920, height=1080, hfov_deg=90)
            for i, a in enumerate(ang)}
    pos = rng.uniform(-8, 8, (n_obj, 2))
    app = rng.normal(size=(n_obj, DIM))
    app /= np.linalg.norm(app, axis=1, keepdims=True)
    frames = []
    for _ in range(n_frames):
        pos = pos + rng.normal(scale=0.03, size=pos.shape)
        tracked = {}
        for ci, (cid, cam) in enumerate(cams.items()):
            uv = cam.project_ground(pos + rng.normal(scale=0.15, size=pos.shape))
            e = app + 0.02 * rng.normal(size=app.shape)
            e /= np.linalg.norm(e, axis=1, keepdims=True)
            tracked[cid] = Detections(xyxy=np.column_stack([uv[:, 0] - 20, uv[:, 1] - 120, uv[:, 0] + 20, uv[:, 1]]),
                                      score=np.full(n_obj, 0.9), class_id=np.zeros(n_obj, dtype=np.int64),
                                      embedding=e.astype(np.float32), track_id=np.arange(n_obj) + 1000 * ci)
        frames.append(tracked)
    return cams, frames


def measure(n_cam: int, n_obj: int, temporal: str, n_frames: int, repeats: int, warm: int = 10):
    cams, frames = stream(n_cam, n_obj, n_frames)
    cfg = MTMCConfig(temporal=temporal)
    ids = tuple(cams)
    res = []
    for _ in range(repeats):
        assoc = make_associator(cfg, 30.0)
        acc = np.zeros(5)
        for f, tracked in enumerate(frames):
            t0, c0 = time.perf_counter(), time.process_time()
            obs, _ = gather(f, ids, cams, tracked, cfg)
            cl = cluster(obs, cfg)
            t1, c1 = time.perf_counter(), time.process_time()
            out = assoc.step(f, obs, cl)
            t2, c2 = time.perf_counter(), time.process_time()
            if f >= warm:
                acc += (t1 - t0, t2 - t1, c1 - c0, c2 - c1, len(out))
        k = n_frames - warm
        res.append(acc / k * np.array([1e3, 1e3, 1e3, 1e3, 1]))
    return np.median(np.array(res), axis=0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    print(f"{'cams':>4} {'objs':>4} {'rows':>5} {'temporal':>18} {'spatial ms (cpu)':>17} "
          f"{'temporal ms (cpu)':>18} {'total ms (cpu)':>15} {'tracks out':>10}")
    grid = [(8, 20, t) for t in ("hungarian", "consistency", "consistency+split")]
    grid += [(8, n, "consistency+split") for n in (5, 10, 40, 80)]
    grid += [(c, 20, "consistency+split") for c in (2, 4, 16)]
    with threadpool_limits(1):
        for c, n, t in grid:
            sp, tm, csp, ctm, out = measure(c, n, t, args.frames, args.repeats)
            print(f"{c:>4} {n:>4} {c * n:>5} {t:>18} {sp:>8.2f} ({csp:>6.2f}) {tm:>9.2f} ({ctm:>6.2f}) "
                  f"{sp + tm:>6.2f} ({csp + ctm:>6.2f}) {out:>10.1f}")


if __name__ == "__main__":
    main()
