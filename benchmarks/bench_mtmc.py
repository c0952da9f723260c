"""Multi-camera association: cost per frame by size, and Table-1-style quality on simulated scenes.

    .venv/bin/python benchmarks/bench_mtmc.py cost [--frames 60] [--repeats 3]
    .venv/bin/python benchmarks/bench_mtmc.py quality [--seeds 3 4 5] [--agents 12] [--sim-frames 900]
                                                      [--workdir /tmp/mtmc_sim] [--set k=v ...]

quality: generates (once, cached in --workdir) simulated scenes of the ``small`` preset at medium detector
noise with embeddings and keypoints (no video / masks), runs Deep OC-SORT per camera once, then each
``mtmc.temporal`` variant on the same single-camera tracks, writes the baseline 3D output (fixed class-size
boxes at the ground points) and scores it with the location-variant AIC25 HOTA (``metric="location"``).
Scenes are weighted by GT rows as in the official protocol.

cost:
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

from mtmc3d.core.types import Detections
from mtmc3d.geometry.camera import Camera
from mtmc3d.mtmc.config import MTMCConfig
from mtmc3d.mtmc.observations import gather
from mtmc3d.mtmc.spatial import cluster
from mtmc3d.mtmc.tracker import make_associator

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


def scene_dir(workdir: str, seed: int, frames: int, agents: int = 12) -> str:
    from pathlib import Path

    from mtmc3d.sim.generate import generate_scene, preset_config

    out = Path(workdir) / (f"small_s{seed}_f{frames}" + ("" if agents == 12 else f"_a{agents}"))
    if not (out / "ground_truth.json").is_file():
        cfg = preset_config("small", seed=seed, num_frames=frames, num_agents=agents, video=False, masks=False,
                            det_noise="medium")
        generate_scene(out, cfg)
    return str(out)


def single_camera_tracks(root: str) -> tuple[dict, list[tuple[int, dict]]]:
    """Deep OC-SORT (default SCTConfig) over every camera's simulated detections."""
    from pathlib import Path

    from mtmc3d.io.motdet import read_detections
    from mtmc3d.io.scene import Scene
    from mtmc3d.sct import make_tracker

    scene = Scene.open(root)
    tables = {c: read_detections(Path(root) / "detections" / f"{c}.txt") for c in scene.camera_ids}
    trackers = {c: make_tracker(camera=c) for c in scene.camera_ids}
    last = max(max(t.frames, default=0) for t in tables.values())
    frames = []
    for f in range(last + 1):
        frames.append((f, {c: trackers[c].update(tables[c].frame(f)) for c in scene.camera_ids}))
    return scene.cameras, frames


def quality(args: argparse.Namespace) -> None:
    from pathlib import Path

    from mtmc3d.eval.aic25 import evaluate_aic25, load_ground_truth_table
    from mtmc3d.eval.eval2d import Boxes2DTable, evaluate_2d, gt_2d_tables
    from mtmc3d.io.ground_truth import iter_ground_truth
    from mtmc3d.io.submission import BoxTable
    from mtmc3d.mtmc import MTMCRecorder, MultiCameraTracker

    overrides = {}
    for kv in args.set:
        k, v = kv.split("=", 1)
        overrides[k] = type(getattr(MTMCConfig(), k))(v) if not isinstance(getattr(MTMCConfig(), k), tuple) \
            else tuple(float(x) for x in v.split(","))
    scenes = []
    for i, seed in enumerate(args.seeds):
        root = scene_dir(args.workdir, seed, args.sim_frames, args.agents)
        t0 = time.perf_counter()
        cams, frames = single_camera_tracks(root)
        print(f"scene seed {seed}: {len(cams)} cameras, {len(frames)} frames, SCT {time.perf_counter() - t0:.1f} s",
              flush=True)
        scenes.append((i + 1, root, cams, frames))
    gt = BoxTable.concat([load_ground_truth_table(Path(r) / "ground_truth.json", sid) for sid, r, _, _ in scenes])
    gt2d = {sid: gt_2d_tables(iter_ground_truth(Path(r) / "ground_truth.json")) for sid, r, _, _ in scenes}
    print("location-variant 3D HOTA of the fixed-box output | 2D multi-camera HOTA (per-camera boxes, global ids)")
    print(f"{'temporal':>18} {'HOTA':>6} {'DetA':>6} {'AssA':>6} {'LocA':>6} {'IDSW':>6} | {'HOTA':>6} {'DetA':>6} "
          f"{'AssA':>6} | {'ms/frame':>8}")
    variants = [("hungarian", {"temporal": "hungarian"}),
                ("hungarian/minmax", {"temporal": "hungarian", "hungarian_normalisation": "minmax",
                                      "hungarian_max_cost": 0.999}),
                ("consistency", {"temporal": "consistency"}),
                ("consistency+split", {"temporal": "consistency+split"})]
    for temporal, kw in variants:
        cfg = MTMCConfig(**{**overrides, **kw})
        tables, spent, n, r2 = [], 0.0, 0, []
        for sid, _, cams, frames in scenes:
            tr = MultiCameraTracker(cfg, cams)
            rec = MTMCRecorder(list(cams))
            rows: dict[str, list] = {c: [] for c in cams}
            for f, tracked in frames:
                t0 = time.perf_counter()
                out = tr.update(f, tracked)
                spent += time.perf_counter() - t0
                n += 1
                rec.add(out, tracked)
                for c, g in out.global_ids.items():
                    k = g >= 0
                    rows[c].append((np.full(int(k.sum()), f), g[k], tracked[c].xyxy[k]))
            tables.append(rec.table(sid))
            pred2d = {c: Boxes2DTable(*(np.concatenate([x[i] for x in v]) for i in range(3)))
                      for c, v in rows.items() if v}
            r2.append(evaluate_2d(gt2d[sid], pred2d, multi_camera=True).multi_camera)
        res = evaluate_aic25(gt, BoxTable.concat(tables), metric="location")
        r = res.final
        m2 = {k: float(np.mean([x[k] for x in r2])) for k in ("HOTA", "DetA", "AssA")}
        idsw = sum(v.get("IDSW", 0.0) for v in res.per_scene.values())
        print(f"{temporal:>18} {100 * r['HOTA']:>6.2f} {100 * r['DetA']:>6.2f} {100 * r['AssA']:>6.2f} "
              f"{100 * r['LocA']:>6.2f} {idsw:>6.0f} | {100 * m2['HOTA']:>6.2f} {100 * m2['DetA']:>6.2f} "
              f"{100 * m2['AssA']:>6.2f} | {1e3 * spent / max(n, 1):>8.2f}", flush=True)


def cost(args: argparse.Namespace) -> None:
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="what", required=True)
    c = sub.add_parser("cost")
    c.add_argument("--frames", type=int, default=60)
    c.add_argument("--repeats", type=int, default=3)
    q = sub.add_parser("quality")
    q.add_argument("--seeds", type=int, nargs="+", default=[3, 4, 5])
    q.add_argument("--sim-frames", type=int, default=900)
    q.add_argument("--agents", type=int, default=12, help="identities per scene (the small preset has 12)")
    q.add_argument("--workdir", default="/tmp/mtmc_sim")
    q.add_argument("--set", action="append", default=[], help="MTMCConfig field=value (tuples: a,b,c)")
    args = ap.parse_args()
    (cost if args.what == "cost" else quality)(args)


if __name__ == "__main__":
    main()
