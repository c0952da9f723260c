"""``mtmc3d ablate SCENE``: the paper's Table 2 rows on one scene, scored with the official metric."""

from __future__ import annotations

import argparse

from mtmc3d.commands.common import (
    add_config_arguments,
    add_json_argument,
    add_out_argument,
    add_scene_arguments,
    check_json_target,
    json_to_stdout,
    load_from_args,
    parse_frames,
    scene_id_of,
    scene_id_story,
    write_json_doc,
)

HELP = "run the paper's ablation rows (Table 2) on a scene"


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_scene_arguments(p)
    add_config_arguments(p)
    add_out_argument(p, metavar="DIR", required=False,
                     help="keep each row's submission file here (default: a temporary folder)")
    add_json_argument(p, '{"rows": [{name, HOTA, DetA, AssA, LocA, submission, overrides}]}')
    p.add_argument("--metric", choices=("iou", "location"), default="iou",
                   help="similarity: official rotated 3D IoU, or the centre-distance location variant")


def run(args: argparse.Namespace) -> int:
    import sys
    import tempfile
    from pathlib import Path

    from mtmc3d.apps.ablation import BEYOND_ROWS, REFINE_ROWS, TABLE2_ROWS, format_table, run_ablation

    cfg, priors = load_from_args(args)
    sid = scene_id_of(args.scene, args.scene_id)
    check_json_target(args)
    text = sys.stderr if json_to_stdout(args) else sys.stdout
    frames = parse_frames(args.frames)
    print(scene_id_story(args.scene, args.scene_id)
          + ("" if frames is None else f"; each row is scored on the frames it processed of --frames {args.frames}"
             " only"), file=text)
    with tempfile.TemporaryDirectory(prefix="mtmc3d-ablate-") as tmp:
        out = Path(args.out) if args.out else Path(tmp)

        width = max(len(r.name) for r in TABLE2_ROWS + BEYOND_ROWS + REFINE_ROWS)  # the scores in one column

        def show(row: dict) -> None:
            print(f"{row['name']:<{width}} HOTA={row['HOTA']:.2f} DetA={row['DetA']:.2f} AssA={row['AssA']:.2f} "
                  f"LocA={row['LocA']:.2f} ({row['seconds']:.1f} s)", file=text, flush=True)

        rows = run_ablation(cfg, args.scene, out, detections=args.detections, scene_id=sid, priors=priors,
                            frames=frames, metric=args.metric, progress=args.progress, on_row=show,
                            rows=TABLE2_ROWS + BEYOND_ROWS + REFINE_ROWS)
        print(file=text)
        print(format_table(rows), file=text)
        if args.json:
            keep = [{k: r[k] for k in ("name", "HOTA", "DetA", "AssA", "LocA", "submission", "overrides")}
                    for r in rows]
            if not args.out:
                for r in keep:
                    r["submission"] = None
            write_json_doc(args.json, {"scene": str(args.scene), "scene_id": sid, "metric": args.metric,
                                       "rows": keep})
    return 0
