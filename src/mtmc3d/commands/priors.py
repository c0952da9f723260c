"""``mtmc3d priors GT... -o priors.json``: learn per-class size and heading-to-yaw priors from ground truth."""

from __future__ import annotations

import argparse

from mtmc3d.commands.common import add_out_argument

HELP = "learn per-class size and heading-to-yaw priors from ground truth"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("gt", nargs="+", help="ground_truth.json files (or scene folders holding one)")
    add_out_argument(p, metavar="JSON", help="priors JSON to write (atomically)")
    p.add_argument("--interval", type=int, default=10,
                   help="frames between the two positions giving the motion heading (default 10)")
    p.add_argument("--min-displacement", type=float, default=0.15,
                   help="minimum motion in metres for a heading sample (default 0.15)")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    import numpy as np

    from mtmc3d.core.errors import SceneFormatError
    from mtmc3d.core.types import CLASS_NAMES
    from mtmc3d.lift.priors import learn_priors

    paths = []
    for g in args.gt:
        p = Path(g)
        if p.is_dir():
            p = p / "ground_truth.json"
        if not p.is_file():
            raise SceneFormatError(f"{p}: ground truth file not found")
        paths.append(p)
    if args.interval < 1 or args.min_displacement < 0:
        raise SceneFormatError("priors: --interval must be >= 1 and --min-displacement >= 0")
    priors = learn_priors(paths, interval=args.interval, min_displacement=args.min_displacement)
    priors.save(args.out)
    print(f"{'class':<14} {'boxes':>7} {'w':>6} {'l':>6} {'h':>6} {'volume':>7} {'moves':>7} {'yaw offset':>10} "
          f"{'2D-box yaw err':>14} {'w, l ~ h':>8} {'edge offsets':>13}")
    from mtmc3d.lift.config import LiftConfig
    scaled = priors.height_scaled() & ~priors.rigid(LiftConfig().rigid_size_cv)  # as the default lift
    for c, name in enumerate(CLASS_NAMES):
        w, l, h = priors.size[c]
        print(f"{name:<14} {priors.samples[c]:>7} {w:>6.2f} {l:>6.2f} {h:>6.2f} {priors.volume[c]:>7.3f} "
              f"{priors.heading_samples[c]:>7} {priors.yaw_offset[c]:>+10.3f} "
              + (f"{priors.box_yaw_error[c]:>12.1f} deg" if np.isfinite(priors.box_yaw_error[c]) else f"{'-':>14}")
              + f" {'yes' if scaled[c] else 'no':>8} "
              + " ".join(f"{v:+6.2f}" if np.isfinite(v) else f"{'-':>6}" for v in priors.edge_offset[c]))
    uf, um = priors.unseen_fraction, priors.unseen_move_seconds
    print(f"rows no camera sees: {f'{uf:.1%}' if np.isfinite(uf) else 'unknown (no visible boxes)'}"
          + (f"; moves while unseen into / out of the views: median {um:.1f} s" if np.isfinite(um) else ""))
    print(f"wrote {args.out}")
    return 0
