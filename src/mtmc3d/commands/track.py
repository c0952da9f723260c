"""``mtmc3d track SCENE -o track1.txt``: the online 3D multi-camera tracker on one scene."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from mtmc3d.commands.common import (
    add_config_arguments,
    add_format_argument,
    add_json_argument,
    add_out_argument,
    add_scene_arguments,
    check_json_target,
    check_output_dir,
    check_output_file,
    json_to_stdout,
    load_from_args,
    note,
    parse_frames,
    scene_id_of,
    scene_id_story,
    warn,
    write_json_doc,
)
from mtmc3d.core.errors import ConfigError

HELP = "run the online 3D multi-camera tracker on a scene"


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_scene_arguments(p)
    add_config_arguments(p)
    add_out_argument(p, metavar="TXT", help="AIC25 submission file to write")
    p.add_argument("--sct-out", metavar="DIR", help="also write the single-camera tracks (<cam>.txt, local ids)")
    p.add_argument("--mtmc-out", metavar="DIR", help="also write per-camera tracks with global ids")
    add_format_argument(p, "--sct-out / --mtmc-out track files")
    p.add_argument("--evidence", metavar="FILE", nargs="?", const="auto", default=None,
                   help="also write the per-track evidence of the offline pass (default FILE: OUT.evidence; "
                        "the submission is the same with and without it)")
    p.add_argument("--offline", action="store_true",
                   help="then refine the run offline (`mtmc3d refine`, settings refine.*): OUT is the refined "
                        "submission, the online one is written to OUT's name with .online before its suffix, "
                        "with its evidence beside it (that online pass runs without the output speed bound "
                        "unless refine.unbounded_online = false)")
    p.add_argument("--profile", action="store_true", help="print the full per-stage timing table")
    add_json_argument(p, "the run's timings and counters (and with --eval its scores)")
    p.add_argument("--timings-json", dest="json", help=argparse.SUPPRESS)  # the old name of --json
    p.add_argument("--eval", action="store_true",
                   help="score the result against SCENE/ground_truth.json (only the frames processed)")


def run(args: argparse.Namespace) -> int:
    from mtmc3d.pipeline import track_scene

    cfg, priors = load_from_args(args)
    sid = scene_id_of(args.scene, args.scene_id)
    check_output_file(args.out, "-o")  # every output is checked before the run, not at its end
    check_json_target(args)
    for opt, d in (("--sct-out", args.sct_out), ("--mtmc-out", args.mtmc_out)):
        if d:
            check_output_dir(d, opt)
    extra = {}
    if args.sct_out:
        extra["sct"] = Path(args.sct_out)
    if args.mtmc_out:
        extra["mtmc"] = Path(args.mtmc_out)
    online_out = Path(args.out)
    if args.offline:
        online_out = online_path(args.out)
        check_output_file(online_out, "-o (online submission)")
        args.evidence = args.evidence or "auto"
    if args.evidence:
        from mtmc3d.refine.evidence import default_evidence_path

        extra["evidence"] = default_evidence_path(online_out) if args.evidence == "auto" else Path(args.evidence)
        check_output_file(extra["evidence"], "--evidence")
    frames = parse_frames(args.frames)
    if frames is not None:  # never materialise more frames than the run may process (run.max_frame)
        cap = cfg.run.max_frame
        if frames.start >= cap:
            raise ConfigError(f"--frames {args.frames}: starts at or beyond run.max_frame = {cap}; nothing to do")
        if frames.stop > cap:
            note("track", f"--frames {args.frames} capped to {frames.start}:{cap} (run.max_frame)")
            frames = range(frames.start, cap)
    run_cfg = cfg
    if args.offline:
        from mtmc3d.refine.refiner import online_config

        run_cfg = online_config(cfg)  # the online pass the refinement wants (refine.unbounded_online)
    summary = track_scene(run_cfg, args.scene, online_out, detections=args.detections, scene_id=sid, priors=priors,
                          frames=frames, progress=args.progress, extra_outputs=extra,
                          file_format=args.file_format)
    if frames is not None and summary.frames < len(frames):
        note("track", f"--frames {args.frames}: {summary.frames} of the {len(frames)} frames asked for were "
             "processed (the scene's detections end before the rest)")
    counters = summary.timings["counters"]
    if counters.get("lift_depth_lost_views"):
        why = ", ".join(f"{k.split('.', 1)[1].replace('.', ' ')} {v}" for k, v in sorted(counters.items())
                        if k.startswith("lift_depth_lost_views."))
        warn(f"{counters['lift_depth_lost_views']} camera views went without depth because a depth file could "
             f"not be used (run.on_bad_depth=skip): {why}")
    if frames is not None and summary.rows == 0:
        warn(f"--frames {args.frames} gave no boxes: no track was confirmed on those frames (a track is output "
             f"after {cfg.sct.min_hits + cfg.mtmc.confirm_hits} matched frames: sct.min_hits + mtmc.confirm_hits) "
             "or the scene's detections have none there")
    fps = summary.frames / max(summary.seconds, 1e-9)
    inp = summary.inputs
    # with --json - the JSON alone goes to stdout, the human lines to stderr
    out = sys.stderr if json_to_stdout(args) else sys.stdout
    print(f"{scene_id_story(args.scene, args.scene_id)}; {inp['cameras']} cameras; detections "
          f"{inp['detections']}, embeddings {inp['embeddings']}, keypoints {inp['keypoints']}; temporal "
          f"{inp['temporal']}, lift {inp['lift']} (segmenter {inp['segmenter']})", file=out)
    print(f"tracked {summary.frames} frames in {summary.seconds:.1f} s ({fps:.1f} frames/s), "
          f"{summary.rows} boxes -> {online_out}", file=out)
    timings = summary.timings
    ms = timings["ms_per_frame"]
    main = ", ".join(f"{k} {v:.1f}" for k, v in sorted(ms.items(), key=lambda kv: -kv[1])[:6])
    print(f"ms per frame: {main}", file=out)
    if timings["counters"]:
        print("counters: " + ", ".join(f"{k}={v}" for k, v in sorted(timings["counters"].items())), file=out)
    if args.profile:
        print_profile(summary, out)
    doc = {**timings, "scene_id": sid}
    if args.offline:
        from mtmc3d.commands.refine import print_summary, resolve_detections
        from mtmc3d.refine.refiner import refine_from_pipeline_config

        dets = resolve_detections(args.scene, args.detections)  # the folder the online run read
        rs = refine_from_pipeline_config(online_out, args.out, args.scene, cfg, evidence=extra["evidence"],
                                         priors=priors, detections=dets)
        print_summary(rs, args.out, extra["evidence"], out, dets if cfg.refine.head_support else None)
        doc["refine"] = rs.as_dict()
    if args.eval:
        from mtmc3d.eval.scoring import processed_window, score_submission

        gt = Path(args.scene) / "ground_truth.json"
        if not gt.is_file():
            raise ConfigError(f"--eval: {gt} not found")
        window = processed_window(frames, summary.frames)
        res = score_submission(gt, args.out, scene_id=sid, frames=window)
        if window is not None:
            print(f"scored frames {window.start} <= f < {window.stop} only, the frames processed (ground truth "
                  "outside them is left out)", file=out)
        print(res.headline(), file=out)
        doc["eval"] = res.to_json()
    if args.json:
        write_json_doc(args.json, doc)
    return 0


def online_path(out: str | Path) -> Path:
    """Where ``track --offline -o OUT`` writes the online submission: ``track1.txt`` -> ``track1.online.txt``."""
    p = Path(out)
    return p.with_name(f"{p.stem}.online{p.suffix}")


def print_profile(summary: Any, out: Any = None) -> None:
    """``--profile``: the stage tables of the main thread and of the worker, the time budget per frame and
    the estimated cost of a whole AIC25 test run at this speed (:mod:`mtmc3d.core.timing`)."""
    from mtmc3d.core.timing import StageTimer, budget, estimate_run

    timings, n = summary.timings, summary.frames
    print(StageTimer(seconds=dict(timings["seconds"]), calls=dict(timings["calls"])).table(n), file=out)
    worker = timings.get("worker", {})
    if worker.get("seconds"):
        print("worker thread (run.decode_ahead: frame t+1 prepared while frame t is tracked):", file=out)
        print(StageTimer(seconds=dict(worker["seconds"]), calls=dict(worker["calls"])).table(n), file=out)
    wall = 1000 * summary.seconds / max(n, 1)
    cpu = 1000 * timings.get("cpu_seconds", 0.0) / max(n, 1)
    print(f"time budget per frame: {wall:.1f} ms wall, {cpu:.1f} ms CPU (all threads)", file=out)
    for label, thread, ms in budget(timings):
        print(f"  {label:<40} {ms:>8.2f} ms  {thread}", file=out)
    import os

    cams, cores = summary.inputs.get("cameras", 1), os.cpu_count() or 1
    print(f"estimated AIC25 test run at this speed (23 scenes x 12 cameras x 9000 frames, cost linear in cameras "
          f"from this scene's {cams}; machines like this one ({cores} cores), one process per core):", file=out)
    for c in estimate_run(wall, cpu, cams, cores=cores):
        print(f"  {c.machines:>3} machine(s): {c.hours:7.2f} h  ({c.scenes_per_machine} scenes each: {c.note})",
              file=out)
