"""``mtmc3d demo [--out DIR]``: simulate a small scene, track it, score it and write report.html."""

from __future__ import annotations

import argparse

from mtmc3d.commands.common import add_out_argument, add_progress_argument

HELP = "simulate a small scene, track it, score it and write a report"


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_out_argument(p, metavar="DIR", required=False, default="demo_out", help="output folder (default: demo_out)")
    p.add_argument("--seed", type=int, default=3, help="simulation seed (same seed -> same files)")
    p.add_argument("--quick", action="store_true",
                   help="a smoke test: a much smaller scene, one object of most classes, so its scores are noise "
                        "and its rows need not keep the paper's order")
    p.add_argument("--workers", type=int, default=2,
                   help="processes rendering cameras and tracking the ablation rows (default 2)")
    add_progress_argument(p)


def run(args: argparse.Namespace) -> int:
    from mtmc3d.apps.demo import run_demo

    run_demo(args.out, seed=args.seed, quick=args.quick, workers=args.workers, progress=args.progress)
    return 0
