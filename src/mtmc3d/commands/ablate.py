"""``mtmc3d ablate SCENE``: the paper's Table 2 rows on one scene, scored with the official metric."""

from __future__ import annotations

import argparse

from mtmc3d.commands.common import (
    add_config_arguments,
    add_scene_arguments,
    load_from_args,
    parse_frames,
    scene_id_of,
)

HELP = "run the paper's ablation rows (Table 2) on a scene"


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_scene_arguments(p)
    add_config_arguments(p)
    p.add_argument("--out", metavar="DIR", help="keep each row's submission file here (default: a temp folder)")
    p.add_argument("--json", metavar="OUT.json", help="write {\"rows\": [{name, HOTA, DetA, AssA, LocA, submission}]}")
    p.add_argument("--metric", choices=("iou", "location"), default="iou",
                   help="similarity: official rotated 3D IoU, or the centre-distance location variant")


def run(args: argparse.Namespace) -> int:
    import json
    import tempfile
    from pathlib import Path

    from mtmc3d.ablation import BEYOND_ROWS, TABLE2_ROWS, format_table, run_ablation
    from mtmc3d.io.atomic import atomic_write

    cfg, priors = load_from_args(args)
    sid = scene_id_of(args.scene, args.scene_id)
    with tempfile.TemporaryDirectory(prefix="mtmc3d-ablate-") as tmp:
        out = Path(args.out) if args.out else Path(tmp)

        def show(row: dict) -> None:
            print(f"{row['name']:<30} HOTA={row['HOTA']:.2f} DetA={row['DetA']:.2f} AssA={row['AssA']:.2f} "
                  f"LocA={row['LocA']:.2f} ({row['seconds']:.1f} s)", flush=True)

        rows = run_ablation(cfg, args.scene, out, detections=args.detections, scene_id=sid, priors=priors,
                            frames=parse_frames(args.frames), metric=args.metric,
                            progress=False if args.no_progress else None, on_row=show,
                            rows=TABLE2_ROWS + BEYOND_ROWS)
        print()
        print(format_table(rows))
        if args.json:
            keep = [{k: r[k] for k in ("name", "HOTA", "DetA", "AssA", "LocA", "submission", "overrides")}
                    for r in rows]
            if not args.out:
                for r in keep:
                    r["submission"] = None
            with atomic_write(args.json) as fh:
                json.dump({"scene": str(args.scene), "scene_id": sid, "metric": args.metric, "rows": keep}, fh,
                          indent=1)
    return 0
