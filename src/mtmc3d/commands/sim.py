"""``mtmc3d sim OUT``: generate a synthetic AIC25-format warehouse scene with simulated perception.

Example: ``mtmc3d sim out/scene --cameras 6 --agents 20 --frames 900 --seed 3 --det-noise medium --masks
--embeddings --keypoints --classes person=14,forklift=2,novacarter=2,transporter=2``. Options given on the
command line override the chosen ``--preset`` (``tiny``: 3 cameras, 60 frames, 640x360).
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

from mtmc3d.errors import ConfigError

HELP = "generate a synthetic AIC25-format scene with simulated perception"


def parse_classes(text: str) -> tuple[int, ...]:
    """``person=14,forklift=2`` -> counts per class id (unnamed classes 0). Raises ConfigError."""
    from mtmc3d.types import NUM_CLASSES, class_id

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

    p.add_argument("out", help="output scene folder (created)")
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
    p.add_argument("--workers", type=int, help="processes rendering cameras in parallel")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="show a progress bar (default: when stderr is a terminal)")


def config_from_args(args: argparse.Namespace) -> Any:
    from mtmc3d.sim.generate import preset_config

    keys = ("num_cameras", "num_agents", "num_frames", "width", "height", "fps", "seed", "det_noise", "masks",
            "embeddings", "keypoints", "video", "detections", "depth_noise", "depth_hole_fraction", "workers")
    over = {k: getattr(args, k) for k in keys if getattr(args, k, None) is not None}
    if args.classes:
        over["class_counts"] = parse_classes(args.classes)
    return preset_config(args.preset, **over)


def run(args: argparse.Namespace) -> int:
    from mtmc3d.progress import make_bar
    from mtmc3d.sim.generate import generate_scene

    cfg = config_from_args(args)
    t0 = time.perf_counter()
    bar = make_bar(total=cfg.num_cameras * cfg.num_frames, desc="sim", enabled=args.progress, unit="frame")
    try:
        out = generate_scene(args.out, cfg, on_frame=bar.update)
    finally:
        bar.close()
    summary = {"scene": str(out), "cameras": cfg.num_cameras, "frames": cfg.num_frames,
               "size": f"{cfg.width}x{cfg.height}", "agents_per_class": list(cfg.counts()), "seed": cfg.seed,
               "det_noise": cfg.det_noise, "seconds": round(time.perf_counter() - t0, 1)}
    print(json.dumps(summary))
    return 0
