"""``mtmc3d bev SCENE --pred track1.txt -o bev.mp4|bev.png [--gt] [--frame F]``: bird's-eye view on map.png.

A ``.png`` output is a matplotlib figure of the trajectories (GT and prediction side by side with ``--gt``,
or overlaid with ``--layout overlay``) with the box footprints of frame ``--frame`` (default the last frame);
a ``.mp4`` output is a per-frame video with trails. Without map.png (or its transform in the calibration)
world axes in metres are used.
"""

from __future__ import annotations

import argparse
from pathlib import Path

HELP = "bird's-eye view of tracks on the scene map"


def add_arguments(p: argparse.ArgumentParser) -> None:
    from mtmc3d.commands.render import add_common

    add_common(p, "output .png figure (trajectories + footprints at --frame) or .mp4 video (per frame, trails)")
    p.add_argument("--frame", type=int, default=None, help="png: frame whose box footprints are drawn")
    p.add_argument("--layout", choices=("side", "overlay"), default="side",
                   help="png with --gt: panels side by side (default) or one overlaid panel")
    p.add_argument("--no-cameras", action="store_true", help="do not draw the cameras and their fields of view")


def run(args: argparse.Namespace) -> int:
    from mtmc3d.commands.render import load_tables, viz_config
    from mtmc3d.core.errors import ConfigError
    from mtmc3d.viz.bev import bev_video, save_bev_png
    from mtmc3d.viz.common import frame_range

    cfg = viz_config(args.overrides)
    scene, pred, gt, (a, b) = load_tables(args)
    out = Path(args.out)
    suffix = out.suffix.lower()
    if suffix == ".png":
        save_bev_png(out, scene, pred, gt, frame=args.frame, layout=args.layout,
                     cameras=not args.no_cameras, title=f"{scene.root.name}", config=cfg)
        print(f"wrote {out}")
        return 0
    if suffix != ".mp4":
        raise ConfigError(f"-o {out}: expected a .png or .mp4 file name")
    from mtmc3d.io.submission import BoxTable

    table = pred if pred is not None else BoxTable.empty()
    rng = frame_range(table, gt)
    if rng is None and (a is None or b is None):
        raise ConfigError("nothing to draw: no boxes in the chosen frames")
    lo = a if a is not None else rng[0]  # type: ignore[index]
    hi = b if b is not None else rng[1] + 1  # type: ignore[index]
    bev_video(scene, table, out, gt=gt, frames=range(lo, hi), cameras=not args.no_cameras, config=cfg)
    print(f"wrote {out} (frames {lo}..{hi - 1}, {len(table)} predicted boxes)")
    return 0
