"""``mtmc3d track SCENE -o track1.txt``: the online 3D multi-camera tracker on one scene."""

from __future__ import annotations

import argparse
import sys

from mtmc3d.commands.common import (
    add_config_arguments,
    add_format_argument,
    add_scene_arguments,
    check_output_dir,
    check_output_file,
    load_from_args,
    parse_frames,
    scene_id_of,
)
from mtmc3d.errors import ConfigError

HELP = "run the online 3D multi-camera tracker on a scene"


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_scene_arguments(p)
    add_config_arguments(p)
    p.add_argument("-o", "--out", required=True, metavar="TXT", help="AIC25 submission file to write")
    p.add_argument("--sct-out", metavar="DIR", help="also write the single-camera tracks (<cam>.txt, local ids)")
    p.add_argument("--mtmc-out", metavar="DIR", help="also write per-camera tracks with global ids")
    add_format_argument(p, "--sct-out / --mtmc-out track files")
    p.add_argument("--profile", action="store_true", help="print the full per-stage timing table")
    p.add_argument("--timings-json", metavar="JSON", help="write timings and counters as JSON")
    p.add_argument("--eval", action="store_true", help="score the result against SCENE/ground_truth.json")


def run(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from mtmc3d.pipeline import track_scene

    cfg, priors = load_from_args(args)
    sid = scene_id_of(args.scene, args.scene_id)
    check_output_file(args.out, "-o")  # every output is checked before the run, not at its end
    if args.timings_json:
        check_output_file(args.timings_json, "--timings-json")
    for opt, d in (("--sct-out", args.sct_out), ("--mtmc-out", args.mtmc_out)):
        if d:
            check_output_dir(d, opt)
    extra = {}
    if args.sct_out:
        extra["sct"] = Path(args.sct_out)
    if args.mtmc_out:
        extra["mtmc"] = Path(args.mtmc_out)
    frames = parse_frames(args.frames)
    if frames is not None:  # never materialise more frames than the run may process (run.max_frame)
        cap = cfg.run.max_frame
        if frames.start >= cap:
            raise ConfigError(f"--frames {args.frames}: starts at or beyond run.max_frame = {cap}; nothing to do")
        if frames.stop > cap:
            print(f"mtmc3d track: note: --frames {args.frames} capped to {frames.start}:{cap} (run.max_frame)",
                  file=sys.stderr)
            frames = range(frames.start, cap)
    summary = track_scene(cfg, args.scene, args.out, detections=args.detections, scene_id=sid, priors=priors,
                          frames=frames, progress=False if args.no_progress else None, extra_outputs=extra,
                          file_format=args.file_format)
    if frames is not None and summary.frames < len(frames):
        print(f"mtmc3d track: note: --frames {args.frames}: {summary.frames} of the {len(frames)} frames asked for "
              "were processed (the scene's detections end before the rest)", file=sys.stderr)
    counters = summary.timings["counters"]
    if counters.get("lift_depth_lost_views"):
        why = ", ".join(f"{k.split('.', 1)[1].replace('.', ' ')} {v}" for k, v in sorted(counters.items())
                        if k.startswith("lift_depth_lost_views."))
        print(f"mtmc3d track: warning: {counters['lift_depth_lost_views']} camera views went without depth "
              f"because a depth file could not be used (run.on_bad_depth=skip): {why}", file=sys.stderr)
    if frames is not None and summary.rows == 0:
        print(f"mtmc3d track: warning: --frames {args.frames} gave no boxes (past the end of the scene's "
              "detections?)", file=sys.stderr)
    fps = summary.frames / max(summary.seconds, 1e-9)
    inp = summary.inputs
    given = "" if args.scene_id is not None else " (from the folder name; set it with --scene-id)"
    print(f"scene id {inp['scene_id']}{given}; {inp['cameras']} cameras; detections {inp['detections']}, "
          f"embeddings {inp['embeddings']}, keypoints {inp['keypoints']}; temporal {inp['temporal']}, "
          f"lift {inp['lift']} (segmenter {inp['segmenter']})")
    print(f"tracked {summary.frames} frames in {summary.seconds:.1f} s ({fps:.1f} frames/s), "
          f"{summary.rows} boxes -> {args.out}")
    timings = summary.timings
    ms = timings["ms_per_frame"]
    main = ", ".join(f"{k} {v:.1f}" for k, v in sorted(ms.items(), key=lambda kv: -kv[1])[:6])
    print(f"ms per frame: {main}")
    if timings["counters"]:
        print("counters: " + ", ".join(f"{k}={v}" for k, v in sorted(timings["counters"].items())))
    if args.profile:
        from mtmc3d.profiling import StageTimer

        t = StageTimer(seconds=dict(timings["seconds"]), calls=dict(timings["calls"]))
        print(t.table(summary.frames))
    if args.timings_json:
        from mtmc3d.io.atomic import atomic_write

        with atomic_write(args.timings_json) as fh:
            json.dump(timings, fh, indent=1)
    if args.eval:
        from mtmc3d.ablation import score_submission

        gt = Path(args.scene) / "ground_truth.json"
        if not gt.is_file():
            print(f"--eval: {gt} not found", file=sys.stderr)
            return 2
        res = score_submission(gt, args.out, scene_id=sid)
        print(res.headline())
    return 0
