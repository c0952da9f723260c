"""``mtmc3d demo [--out DIR]``: simulate a small scene, track it, score it and write report.html."""

from __future__ import annotations

import argparse

HELP = "simulate a small scene, track it, score it and write a report"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default="demo_out", metavar="DIR", help="output folder (default: demo_out)")
    p.add_argument("--seed", type=int, default=3, help="simulation seed (same seed -> same files)")
    p.add_argument("--quick", action="store_true", help="a much smaller scene (for smoke tests)")
    p.add_argument("--workers", type=int, default=2, help="processes rendering cameras (default 2)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")


def run(args: argparse.Namespace) -> int:
    import logging

    from mtmc3d.demo import run_demo

    logging.basicConfig(level=logging.ERROR)
    run_demo(args.out, seed=args.seed, quick=args.quick, workers=args.workers,
             progress=False if args.no_progress else None)
    return 0
