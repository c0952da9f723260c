"""Benchmark of the scene generator: 8 cameras x 900 frames at 1920x1080 with 20 agents (target < 10 min).

Renders ``--frames`` frames of the ``bench`` preset (default 60; 900 = the full run), times the fixed part (world,
motion of all 900 frames, static renders) and the per-frame part, and extrapolates both time and size on disk
to 900 frames. Prints a table (median of ``--repeats``).

    python benchmarks/bench_sim.py --frames 60 --workers 2
"""

from __future__ import annotations

import argparse
import resource
import shutil
import statistics
import tempfile
import time
from pathlib import Path

from mtmc3d.sim.generate import SceneModel, generate_scene, preset_config

FULL_FRAMES = 900


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    c = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime + c.ru_utime + c.ru_stime


def _size(root: Path) -> dict[str, int]:
    out: dict[str, int] = {}
    for p in root.rglob("*"):
        if p.is_file():
            key = p.relative_to(root).parts[0] if len(p.relative_to(root).parts) > 1 else p.name
            out[key] = out.get(key, 0) + p.stat().st_size
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--cameras", type=int, default=8)
    ap.add_argument("--masks", action="store_true")
    args = ap.parse_args()
    from mtmc3d.sim.render import CameraRenderer

    c = time.process_time()
    full = SceneModel.build(preset_config("bench", num_frames=FULL_FRAMES, num_cameras=args.cameras))
    t_model_full = time.process_time() - c
    c = time.process_time()
    SceneModel.build(preset_config("bench", num_frames=args.frames, num_cameras=args.cameras))
    t_model_small = time.process_time() - c
    c = time.process_time()
    for cam in full.cameras[:2]:
        CameraRenderer(cam, full.world)
    t_static = (time.process_time() - c) / 2
    walls, cpus, sizes = [], [], []
    for _ in range(args.repeats):
        cfg = preset_config("bench", num_frames=args.frames, workers=args.workers, num_cameras=args.cameras,
                            masks=args.masks)
        tmp = Path(tempfile.mkdtemp(prefix="bench_sim_"))
        c0, w0 = _cpu(), time.perf_counter()
        generate_scene(tmp, cfg)
        walls.append(time.perf_counter() - w0)
        cpus.append(_cpu() - c0)
        sizes.append(_size(tmp))
        shutil.rmtree(tmp)
    wall, cpu = statistics.median(walls), statistics.median(cpus)
    n_cf = args.frames * args.cameras
    # the model is built once; each camera renders its static scene once
    fixed = t_model_small + args.cameras * t_static
    per_cf = max(cpu - fixed, 0.0) / n_cf
    est_cpu = t_model_full + args.cameras * t_static + per_cf * args.cameras * FULL_FRAMES
    est_wall_free = est_cpu / args.workers
    est_wall_measured = wall / args.frames * FULL_FRAMES
    size = sizes[len(sizes) // 2]
    per_frame = sum(v for k, v in size.items() if k in ("depth_maps", "videos", "masks")) / args.frames
    est_bytes = sum(size.values()) + per_frame * (FULL_FRAMES - args.frames)
    print("| quantity | value |\n|---|---|")
    print(f"| rendered | {args.cameras} cameras x {args.frames} frames at 1920x1080, 20 agents, "
          f"workers={args.workers}, masks={args.masks} |")
    print(f"| wall time (median of {args.repeats}) | {wall:.1f} s |")
    print(f"| CPU time, all processes | {cpu:.1f} s |")
    print(f"| CPU: world + motion of 900 frames | {t_model_full:.2f} s |")
    print(f"| CPU: static render per camera | {t_static:.2f} s |")
    print(f"| CPU per camera-frame (render + depth + video + detections) | {per_cf * 1000:.0f} ms |")
    print(f"| extrapolated CPU, {args.cameras} x 900 frames | {est_cpu / 60:.1f} min |")
    print(f"| extrapolated wall, {args.workers} free cores | {est_wall_free / 60:.1f} min |")
    print(f"| extrapolated wall at the measured (shared-machine) rate | {est_wall_measured / 60:.1f} min |")
    for k, v in sorted(size.items()):
        print(f"| size of {k} ({args.frames} frames) | {v / 1e6:.1f} MB |")
    print(f"| extrapolated size on disk, 900 frames | {est_bytes / 1e9:.2f} GB |")


if __name__ == "__main__":
    main()
