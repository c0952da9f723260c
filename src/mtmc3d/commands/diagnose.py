"""``mtmc3d diagnose --gt GT --pred track1.txt``: why a submission scores what it does, per class.

Matches predictions to GT per frame and class (CLEAR's matching on centre distance within ``--max-distance``)
and prints three tables, one row per class plus an ``all`` row: identity (ids per GT object, id switches,
fragments, teleports), rows (missed GT rows and false predicted rows by cause) and errors (centre, size, yaw
percentiles over matched rows). ``--json`` writes every figure, ``--html`` a self-contained page with plots.
The algorithm and its definitions: :mod:`mtmc3d.eval.diagnose`.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any

from mtmc3d.commands.common import add_json_argument, check_json_target, json_to_stdout, scene_id_arg, write_json_doc

HELP = "explain a submission's score per class: id switches, misses and false rows by cause, errors, jumps"


def add_arguments(p: argparse.ArgumentParser) -> None:
    from mtmc3d.core.types import CLASS_NAMES
    from mtmc3d.eval.diagnose import DEFAULT_MAX_SPEED

    speeds = ", ".join(f"{n} {v:g}" for n, v in zip(CLASS_NAMES, DEFAULT_MAX_SPEED, strict=True))
    p.add_argument("--gt", required=True, help="the scene's ground_truth.json (or its scene folder)")
    p.add_argument("--pred", required=True, help="submission text (scene class id frame x y z w l h yaw)")
    p.add_argument("--scene-id", type=scene_id_arg, default=None,
                   help="scene whose submission rows are diagnosed (default: the only scene id present)")
    p.add_argument("--max-distance", type=float, default=1.0, metavar="M",
                   help="matching gate in metres between GT and predicted centres (default 1.0)")
    p.add_argument("--dims", type=int, choices=(2, 3), default=3,
                   help="distance over (x, y, z) centres (3, default) or the ground plane (2)")
    p.add_argument("--min-matched-frames", type=int, default=15, metavar="N",
                   help="GT objects matched in at least N frames count in 'ids per object' (default 15)")
    p.add_argument("--confirmation-frames", type=int, default=10, metavar="K",
                   help="misses within K frames of an object becoming visible are 'confirmation delay' "
                        "(default 10)")
    p.add_argument("--fps", type=float, default=30.0, help="frames per second (default 30)")
    p.add_argument("--moving-speed", type=float, default=0.2, metavar="M/S",
                   help="GT objects faster than this are 'moving' in the yaw split (default 0.2)")
    p.add_argument("--max-speed", action="append", default=[], metavar="CLASS=M/S",
                   help=f"maximum plausible speed of a predicted track of a class (repeatable, or comma "
                        f"separated; class name or id); faster jumps are teleports. Defaults: {speeds}")
    p.add_argument("--teleport-slack", type=float, default=0.0, metavar="M",
                   help="metres a jump may exceed max speed x time before it counts (default 0; e.g. 0.3 "
                        "ignores box jitter)")
    add_json_argument(p, "every figure")
    p.add_argument("--html", metavar="FILE", default=None, help="also write a self-contained HTML page with plots")


def parse_max_speed(items: list[str]) -> tuple[float, ...]:
    """``["Person=2.5", "1=5,NovaCarter=2"]`` -> the per-class tuple over the defaults."""
    from mtmc3d.core.errors import ConfigError
    from mtmc3d.core.types import NUM_CLASSES, class_id
    from mtmc3d.eval.diagnose import DEFAULT_MAX_SPEED

    out = list(DEFAULT_MAX_SPEED)
    for item in items:
        for part in filter(None, (s.strip() for s in item.split(","))):
            name, eq, value = part.partition("=")
            try:
                c = int(name) if name.strip().isdigit() else class_id(name)
                if not 0 <= c < NUM_CLASSES or not eq:
                    raise KeyError(name)
                v = float(value)
            except (KeyError, ValueError):
                raise ConfigError(f"--max-speed {part!r}: expected CLASS=M/S with a class name or id "
                                  f"0..{NUM_CLASSES - 1} and a number") from None
            out[c] = v
    return tuple(out)


def _config(args: argparse.Namespace) -> Any:
    from mtmc3d.eval.diagnose import DiagnoseConfig

    return DiagnoseConfig(max_distance=args.max_distance, dims=args.dims, min_matched_frames=args.min_matched_frames,
                          confirmation_frames=args.confirmation_frames, fps=args.fps, moving_speed=args.moving_speed,
                          max_speed=parse_max_speed(args.max_speed), teleport_slack=args.teleport_slack)


def _num(v: Any, fmt: str = ".2f") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    return format(v, fmt)


def _text_table(headers: list[str], rows: list[list[str]]) -> str:
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(headers)]
    line = (lambda cells: "  ".join(c.ljust(w) if i == 0 else c.rjust(w)  # noqa: E731
                                    for i, (c, w) in enumerate(zip(cells, widths, strict=True))))
    return "\n".join([line(headers), *(line(r) for r in rows)])


def report_tables(summaries: list[dict[str, Any]], yaw_threshold: float = 30.0) -> list[tuple[str, list[str],
                                                                                            list[list[str]]]]:
    """``(title, headers, rows)`` of the three report tables, one row per summary (see module docstring)."""
    ident, rows, errs = [], [], []
    for s in summaries:
        ipo, tel = s["ids_per_object"], s["teleports"]
        ident.append([s["class"], str(s["gt_objects"]), str(s["pred_ids"]), _num(ipo["mean"]), str(ipo["max"]),
                      str(ipo["objects"]), str(s["id_switches"]), str(s["fragments"]), str(tel["events"]),
                      str(tel["ids"]), _num(tel["largest"]["jump_m"] if tel["largest"] else None)])
        m, f = s["missed"], s["false"]
        rows.append([s["class"], str(s["gt_rows"]), str(s["matched_rows"]), str(m["total"]), str(m["invisible"]),
                     str(m["confirmation_delay"]), str(m["no_track"]), str(s["pred_rows"]), str(f["total"]),
                     str(f["duplicate"]), str(f["no_object"])])
        c, z, y = s["centre_error_m"], s["size_error_m"]["l1"], s["yaw_error_deg"]
        pct = (lambda d: f"{_num(d['p50'])}/{_num(d['p90'])}")  # noqa: E731
        errs.append([s["class"], pct(c), pct(z), pct(y["all"]),
                     f"{pct(y['moving'])} ({_num(_share(y['moving']['gross_fraction']), '.0f')}%)",
                     f"{pct(y['still'])} ({_num(_share(y['still']['gross_fraction']), '.0f')}%)"])
    g = f">{yaw_threshold:g}"
    return [
        ("identity (ids/obj over GT objects matched >= N frames; jump = largest teleport, m)",
         ["class", "GT obj", "pred ids", "ids/obj", "max", "N obj", "IDSW", "frag", "teleports", "tele ids",
          "jump"], ident),
        ("rows (missed GT rows and false predicted rows by cause)",
         ["class", "GT rows", "matched", "missed", "invisible", "conf delay", "no track", "pred rows", "false",
          "duplicate", "no object"], rows),
        (f"errors over matched rows, p50/p90: centre (m), size L1 (m), yaw (deg); in brackets the share of yaw "
         f"errors {g} deg",
         ["class", "centre", "size L1", "yaw", f"yaw moving ({g})", f"yaw still ({g})"], errs),
    ]


def _share(x: Any) -> float | None:
    return None if x is None else 100.0 * x


def format_report(data: dict[str, Any]) -> str:
    """The text report of a :meth:`Diagnosis.to_json` dict."""
    summaries = [*data["classes"], data["overall"]]
    out = []
    for title, headers, rows in report_tables(summaries, data["config"]["yaw_threshold"]):
        out += [title, _text_table(headers, rows), ""]
    big = data["overall"]["teleports"]["largest"]
    if big:
        out.append(f"largest teleport: {big['class']} {big['object_id']} moved {big['jump_m']:.2f} m between "
                   f"frames {big['prev_frame']} and {big['frame']}")
    else:
        out.append("no teleports")
    return "\n".join(out)


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from mtmc3d.core.errors import SceneFormatError
    from mtmc3d.eval.diagnose import diagnose, gt_table_with_visibility
    from mtmc3d.io.ground_truth import read_ground_truth
    from mtmc3d.io.submission import read_submission
    from mtmc3d.viz.common import select_scene

    cfg = _config(args)
    check_json_target(args)
    gt_path = Path(args.gt)
    if gt_path.is_dir():
        gt_path = gt_path / "ground_truth.json"
    if gt_path.suffix.lower() != ".json":
        raise SceneFormatError(f"{gt_path}: diagnose needs a ground_truth.json (it uses the per-camera "
                               "'2d bounding box visible' entries)")
    t0 = time.perf_counter()
    pred_all = read_submission(args.pred)
    present = np.unique(pred_all.scene_id).tolist()
    if args.scene_id is not None and present and args.scene_id not in present:
        raise SceneFormatError(f"{args.pred}: no rows of scene {args.scene_id}; scene ids present: "
                               f"{', '.join(map(str, present))}")
    pred = select_scene(pred_all, args.scene_id, str(args.pred))
    scene_id = args.scene_id if args.scene_id is not None else (present[0] if present else 0)
    gt, visible = gt_table_with_visibility(read_ground_truth(gt_path), scene_id)
    t1 = time.perf_counter()
    diag = diagnose(gt, visible, pred, cfg, gt_source=str(gt_path), pred_source=str(args.pred))
    t2 = time.perf_counter()
    print(f"read {len(gt)} GT rows and {len(pred)} prediction rows (scene {scene_id}) in {t1 - t0:.1f} s; "
          f"diagnosed in {t2 - t1:.1f} s (gate {cfg.max_distance:g} m)", file=sys.stderr)
    data = {"gt": str(gt_path), "pred": str(args.pred), "scene_id": int(scene_id), **diag.to_json()}
    if not json_to_stdout(args):
        print(format_report(data))
    if args.json:
        write_json_doc(args.json, data)
    if args.html:
        from mtmc3d.viz.diagnose_page import write_diagnose_page

        write_diagnose_page(args.html, diag, subtitle=f"{gt_path} vs {args.pred} (scene {scene_id})")
    return 0
