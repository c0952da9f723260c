"""``mtmc3d sim OUT``: generate a synthetic AIC25-format warehouse scene with simulated perception.

Example: ``mtmc3d sim out/scene --cameras 6 --agents 20 --frames 900 --seed 3 --det-noise medium --masks
--embeddings --keypoints --classes person=14,forklift=2,novacarter=2,transporter=2``. Options given on the
command line override the chosen ``--preset`` (``tiny``: 3 cameras, 60 frames, 640x360).

Before it starts, the command says the resolution, the expected size on disk and a rough time
(:func:`estimate`, a linear model of a measurement), and warns when the run is large.
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

from mtmc3d.commands.common import add_out_argument, add_progress_argument
from mtmc3d.core.errors import ConfigError

HELP = "generate a synthetic AIC25-format scene with simulated perception"

# Cost per camera-frame, a + b x pixels, fitted to two runs on this project's 2-core machine (2 cameras x 60
# frames of the default scene, one worker: 640x360 gave 18.1 MB in 9.4 s, 1280x720 45.7 MB in 13.6 s; the
# depth maps are 97 % of the bytes). Rough by nature: agents, masks and the machine change both.
BYTES_PER_CAMERA_FRAME = 74e3
BYTES_PER_PIXEL = 0.333
# With sensor texture / quantisation (--depth-like-aic25): depth of 0.80-0.89 MiB per 1080p frame at gzip 4
# instead of 0.12 (docs/benchmarks/scale.md), about 0.42 bytes per pixel more.
SENSOR_BYTES_PER_PIXEL = 0.42
SECONDS_PER_CAMERA_FRAME = 0.066
SECONDS_PER_PIXEL = 5.1e-8
# A run expected to be larger or longer than these is announced as a warning, with how to make it smaller.
LARGE_RUN_BYTES = 1e9
LARGE_RUN_SECONDS = 120.0


def parse_classes(text: str) -> tuple[int, ...]:
    """``person=14,forklift=2`` -> counts per class id (unnamed classes 0). Raises ConfigError."""
    from mtmc3d.core.types import NUM_CLASSES, class_id

    counts = [0] * NUM_CLASSES
    for item in filter(None, (s.strip() for s in text.split(","))):
        name, sep, num = item.partition("=")
        if not sep:
            raise ConfigError(f"--classes: expected NAME=COUNT, got {item!r}")
        try:
            cid = class_id(name)
            n = int(num)
        except KeyError as exc:
            raise ConfigError(f"--classes: {exc.args[0]}") from None
        except ValueError:
            raise ConfigError(f"--classes: count of {name!r} is not an integer: {num!r}") from None
        if n < 0:
            raise ConfigError(f"--classes: count of {name!r} is negative")
        counts[cid] = n
    return tuple(counts)


def add_arguments(p: argparse.ArgumentParser) -> None:
    from mtmc3d.sim.config import DET_NOISE_LEVELS
    from mtmc3d.sim.generate import PRESETS

    p.add_argument("scene_out", nargs="?", metavar="OUT", help="output scene folder (created); or -o OUT")
    add_out_argument(p, metavar="OUT", required=False, help="output scene folder (created)")
    p.add_argument("--preset", default="default", choices=sorted(PRESETS), help="base configuration")
    p.add_argument("--cameras", type=int, dest="num_cameras", help="number of cameras")
    p.add_argument("--agents", type=int, dest="num_agents", help="number of identities")
    p.add_argument("--frames", type=int, dest="num_frames", help="frames per camera")
    p.add_argument("--width", type=int, help="image width (pixels)")
    p.add_argument("--height", type=int, help="image height (pixels)")
    p.add_argument("--fps", type=float, help="frame rate")
    p.add_argument("--seed", type=int, help="random seed (same seed -> byte-identical scene)")
    p.add_argument("--det-noise", dest="det_noise", choices=DET_NOISE_LEVELS, help="simulated detector quality")
    p.add_argument("--classes", help="agents per class, e.g. person=14,forklift=2 (overrides --agents)")
    bool_opt = argparse.BooleanOptionalAction
    p.add_argument("--masks", action=bool_opt, default=None, help="write masks/<cam>.h5 instance maps")
    p.add_argument("--embeddings", action=bool_opt, default=None, help="write simulated ReID embeddings")
    p.add_argument("--keypoints", action=bool_opt, default=None, help="write simulated keypoints")
    p.add_argument("--video", action=bool_opt, default=None, help="write the mp4 videos (default: yes)")
    p.add_argument("--detections", action=bool_opt, default=None,
                   help="write the simulated detections (default: yes)")
    p.add_argument("--depth-noise", dest="depth_noise", type=float, help="multiplicative depth noise std")
    p.add_argument("--depth-holes", dest="depth_hole_fraction", type=float, help="fraction of missing depth")
    p.add_argument("--depth-quant", dest="depth_quant_rel", type=float,
                   help="relative depth quantisation step (0 = none)")
    p.add_argument("--depth-texture", dest="depth_texture_mm", type=float,
                   help="static surface relief of +-this many mm (0 = none)")
    p.add_argument("--depth-like-aic25", action="store_true",
                   help="sensor texture, noise and quantisation whose depth files have AIC25's size per frame "
                        "(about 1 MB per 1080p frame instead of 0.12; mtmc3d.sim.sensor.AIC25_LIKE)")
    p.add_argument("--workers", type=int, help="processes rendering cameras in parallel")
    add_progress_argument(p)


def config_from_args(args: argparse.Namespace) -> Any:
    from mtmc3d.sim.generate import preset_config

    keys = ("num_cameras", "num_agents", "num_frames", "width", "height", "fps", "seed", "det_noise", "masks",
            "embeddings", "keypoints", "video", "detections", "depth_noise", "depth_hole_fraction",
            "depth_quant_rel", "depth_texture_mm", "workers")
    over = {k: getattr(args, k) for k in keys if getattr(args, k, None) is not None}
    if getattr(args, "depth_like_aic25", False):
        from mtmc3d.sim.sensor import AIC25_LIKE

        over.setdefault("depth_noise", AIC25_LIKE["noise"])
        over.setdefault("depth_quant_rel", AIC25_LIKE["quant_rel"])
        over.setdefault("depth_texture_mm", AIC25_LIKE["texture_mm"])
    if args.classes:
        over["class_counts"] = parse_classes(args.classes)
    return preset_config(args.preset, **over)


def estimate(cfg: Any) -> tuple[float, float]:
    """``(bytes on disk, seconds)`` expected for a :class:`mtmc3d.sim.config.SimConfig` (rough, see above)."""
    import os

    cam_frames = cfg.num_cameras * cfg.num_frames
    pixels = cfg.width * cfg.height
    sensor = SENSOR_BYTES_PER_PIXEL if (cfg.depth_texture_mm > 0 or cfg.depth_quant_rel > 0) else 0.0
    size = cam_frames * (BYTES_PER_CAMERA_FRAME + (BYTES_PER_PIXEL + sensor) * pixels)
    parallel = max(1, min(cfg.workers, cfg.num_cameras, os.cpu_count() or 1))
    return size, cam_frames * (SECONDS_PER_CAMERA_FRAME + SECONDS_PER_PIXEL * pixels) / parallel


def announce(cfg: Any) -> list[str]:
    """The lines printed (to stderr) before a run: what it makes, how big and how long, and a warning when large."""
    size, seconds = estimate(cfg)
    lines = [f"mtmc3d sim: {cfg.num_cameras} cameras x {cfg.num_frames} frames at {cfg.width}x{cfg.height}, "
             f"{sum(cfg.counts())} agents; expect about {_bytes(size)} on disk and {_duration(seconds)} "
             f"({cfg.workers} worker{'s' if cfg.workers > 1 else ''})"]
    if size > LARGE_RUN_BYTES or seconds > LARGE_RUN_SECONDS:
        lines.append("mtmc3d sim: warning: a large run; --width/--height (e.g. 960x540), --frames or --cameras "
                     "make it smaller, --workers N faster")
    return lines


def _bytes(n: float) -> str:
    return f"{n / 1e9:.1f} GB" if n >= 1e9 else f"{n / 1e6:.0f} MB"


def _duration(s: float) -> str:
    return f"{s / 60:.0f} min" if s >= 90 else f"{max(s, 1):.0f} s"


def run(args: argparse.Namespace) -> int:
    import sys

    from mtmc3d.core.progress import make_bar
    from mtmc3d.sim.generate import generate_scene

    if args.scene_out is not None and args.out is not None and args.scene_out != args.out:
        raise ConfigError(f"sim: two output folders given ({args.scene_out} and -o {args.out}); give one")
    out_dir = args.out or args.scene_out
    if out_dir is None:
        raise ConfigError("sim: give the output scene folder (OUT or -o OUT)")
    cfg = config_from_args(args)
    for line in announce(cfg):
        print(line, file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    bar = make_bar(total=cfg.num_cameras * cfg.num_frames, desc="sim", enabled=args.progress, unit="frame")
    try:
        out = generate_scene(out_dir, cfg, on_frame=bar.update)
    finally:
        bar.close()
    summary = {"scene": str(out), "cameras": cfg.num_cameras, "frames": cfg.num_frames,
               "size": f"{cfg.width}x{cfg.height}", "agents_per_class": list(cfg.counts()), "seed": cfg.seed,
               "det_noise": cfg.det_noise, "seconds": round(time.perf_counter() - t0, 1)}
    print(json.dumps(summary))
    return 0
