"""``mtmc3d batch SCENES... --detections-root DIR -o OUT_DIR``: many scenes into one AIC25 submission.

One online pipeline per scene on a process pool (``--executor local``, the default) or a dask.distributed
cluster (``--executor dask``: a LocalCluster of ``--workers`` processes, or the scheduler at ``--address``).
Writes ``OUT_DIR/scenes/<name>.txt`` + ``<name>.json`` per scene, ``OUT_DIR/track1.txt`` (all finished scenes,
in scene-id order) and, when the scenes have ground truth, ``OUT_DIR/eval.json``. Re-running skips the scenes
whose outputs are current; a failed scene is reported and the others still finish (exit status 1).
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from mtmc3d.commands.common import (
    DEFAULT_SCENE_ID,
    add_config_arguments,
    add_out_argument,
    add_progress_argument,
    check_output_dir,
    load_from_args,
    parse_frames,
)

HELP = "track many scenes (process pool or dask) into one submission"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenes", nargs="+", metavar="SCENE",
                   help="scene folders (AIC25 layout), or folders holding scene folders")
    p.add_argument("--detections-root", metavar="DIR",
                   help="per-scene detections DIR/<scene name>/<cam>.txt (default: SCENE/detections)")
    add_out_argument(p, metavar="OUT_DIR", help="output folder")
    p.add_argument("--executor", choices=("local", "dask"), default="local",
                   help="local process pool (default) or dask.distributed")
    p.add_argument("--address", metavar="tcp://HOST:PORT",
                   help="dask scheduler to use (default: start a LocalCluster); workers must share the paths")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes (default: CPU count, at most the number of scenes)")
    p.add_argument("--frames", metavar="A:B",
                   help="process frames A <= f < B of every scene (the scores then cover only those frames)")
    p.add_argument("--force", action="store_true", help="recompute scenes whose outputs are current")
    p.add_argument("--no-eval", action="store_true", help="do not score against ground truth")
    p.add_argument("--timeout", type=float, default=None, metavar="S",
                   help="give up on scenes unfinished after S seconds (they are reported as failed)")
    add_progress_argument(p)
    add_config_arguments(p)


def _line(res: Any, k: int, n: int) -> str:
    head = f"[{k}/{n}] {res.name} (scene {res.scene_id}):"
    if res.state == "skipped":
        return f"{head} up to date, {res.rows} boxes ({res.frames} frames)"
    if res.state == "done":
        fps = res.frames / max(res.seconds, 1e-9)
        return f"{head} done, {res.frames} frames in {res.seconds:.1f} s ({fps:.1f} frames/s), {res.rows} boxes"
    return f"{head} FAILED: {res.error.type}: {res.error.message}"


def run(args: argparse.Namespace) -> int:
    from mtmc3d.batch.runner import expand_scenes, run_batch
    from mtmc3d.core.progress import make_bar

    cfg, priors = load_from_args(args)
    check_output_dir(args.out, "-o")
    frames = parse_frames(args.frames)
    scenes = expand_scenes(args.scenes)
    count = {"k": 0, "n": len(scenes)}
    bar = make_bar(total=len(scenes), desc="batch", enabled=args.progress, unit="scene")

    def on_plan(tasks: list, todo: list) -> None:
        where = args.address or f"{args.executor}, workers {args.workers or 'auto'}"
        bar.write(f"batch: {len(tasks)} scenes, {len(tasks) - len(todo)} up to date, {len(todo)} to run "
                  f"({where}) -> {args.out}; scene ids from the folder names (Warehouse_017 -> 17, else "
                  f"{DEFAULT_SCENE_ID})", file=sys.stdout)

    def on_result(res: Any) -> None:
        count["k"] += 1
        bar.write(_line(res, count["k"], count["n"]), file=sys.stdout)
        bar.update(1)

    with bar:
        result = run_batch(scenes, args.detections_root, args.out, executor=args.executor, address=args.address,
                           workers=args.workers, config=cfg, priors=priors, frames=frames, force=args.force,
                           evaluate=not args.no_eval, timeout=args.timeout, on_result=on_result,
                           on_plan=on_plan)
    for res in result.failed:
        print(f"\nscene {res.name} failed: {res.error.type}: {res.error.message}\n{res.error.traceback}",
              file=sys.stderr)
    rows = sum(r.rows for r in result.scenes if r.ok)
    ok = sum(1 for r in result.scenes if r.ok)
    if result.submission is not None:
        print(f"merged {ok}/{len(result.scenes)} scenes, {rows} boxes -> {result.submission} "
              f"({result.seconds:.1f} s)")
    else:
        print(f"no scene finished ({result.seconds:.1f} s)")
    if result.evaluation is not None:
        from mtmc3d.commands.eval import print_report

        if frames is not None:
            print(f"scored only the frames each scene processed of --frames {args.frames} (ground truth outside "
                  "them is left out)")
        print_report(result.evaluation)
    if result.evaluation_error:
        print(f"batch: not scored: {result.evaluation_error}", file=sys.stderr)
    if result.failed:
        print(f"batch: {len(result.failed)} scene(s) failed: {', '.join(r.name for r in result.failed)}",
              file=sys.stderr)
        return 1
    return 0
