"""``mtmc3d refine SUBMISSION --scene SCENE -o REFINED``: the offline pass over a finished online run.

Relinks tracklets across gaps, smooths centres and yaws, fixes one size per track, fills short gaps, trims
coasted ends and extends track starts by the online confirmation delay (:mod:`mtmc3d.refine.refiner`), using
the evidence file the online run wrote beside the submission (``track --evidence``) when there is one, and
the scene's detections (``--detections``) to keep only the start-extension frames a detection supports.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

from mtmc3d.commands.common import (
    add_config_arguments,
    add_json_argument,
    add_out_argument,
    check_json_target,
    check_output_file,
    json_to_stdout,
    load_from_args,
    write_json_doc,
)
from mtmc3d.core.errors import ConfigError

if TYPE_CHECKING:
    from mtmc3d.refine.refiner import RefineSummary

HELP = "offline refinement of a submission: relink, smooth, fill, extend (when latency does not matter)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("submission", help="the online run's submission text (one scene)")
    p.add_argument("--scene", required=True, help="the scene folder (its cameras: frame rate, fields of view)")
    add_out_argument(p, metavar="TXT", help="refined submission file to write")
    p.add_argument("--evidence", metavar="FILE", default=None,
                   help="the online run's evidence (default: SUBMISSION.evidence when it exists; without it every "
                        "row counts as observed and there is no appearance)")
    p.add_argument("--detections", metavar="DIR", default=None,
                   help="the scene's per-camera detection files (the folder `track --detections` reads): a start "
                        "extension keeps only the frames they support (turns refine.head_support on; with "
                        "refine.head_support=true and no DIR: SCENE/detections when it exists)")
    add_config_arguments(p)
    add_json_argument(p, "what the pass did and learned (and with --eval the scores)")
    p.add_argument("--eval", action="store_true",
                   help="score the submission and the refined one against SCENE/ground_truth.json")


def run(args: argparse.Namespace) -> int:
    from mtmc3d.refine.evidence import default_evidence_path
    from mtmc3d.refine.refiner import refine_from_pipeline_config

    cfg, priors = load_from_args(args)
    sub = Path(args.submission)
    if not sub.is_file():
        raise ConfigError(f"{sub}: submission not found")
    if Path(args.out).resolve() == sub.resolve():
        raise ConfigError(f"-o {args.out}: would overwrite the submission being refined")
    check_output_file(args.out, "-o")
    check_json_target(args)
    evidence = Path(args.evidence) if args.evidence else default_evidence_path(sub)
    if args.evidence and not evidence.is_file():
        raise ConfigError(f"--evidence {evidence}: not found")
    if not evidence.is_file():
        evidence = None
    detections = resolve_detections(args.scene, args.detections)
    if args.detections and not cfg.refine.head_support:  # asked for by name: check the start extensions
        cfg = dataclasses.replace(cfg, refine=dataclasses.replace(cfg.refine, head_support=True))
    summary = refine_from_pipeline_config(sub, args.out, args.scene, cfg, evidence=evidence, priors=priors,
                                          detections=detections)
    out = sys.stderr if json_to_stdout(args) else sys.stdout
    print_summary(summary, args.out, evidence, out, detections if cfg.refine.head_support else None)
    doc = summary.as_dict()
    if args.eval:
        doc["eval"] = score_pair(args.scene, sub, Path(args.out), out)
    if args.json:
        write_json_doc(args.json, doc)
    return 0


def resolve_detections(scene: str | Path, detections: str | Path | None) -> Path | None:
    """The detections folder of a refinement: ``detections`` (must exist), else SCENE/detections when it
    exists, else None (start extensions unchecked)."""
    if detections is not None:
        d = Path(detections)
        if not d.is_dir():
            raise ConfigError(f"--detections {d}: folder not found")
        return d
    d = Path(scene) / "detections"
    return d if d.is_dir() else None


def print_summary(s: RefineSummary, out_path: Any, evidence: Any, out: IO[str], detections: Any = None) -> None:
    """The two lines every refinement prints: what went in and out, and what each step did."""
    print(f"refined {s.tracks_in} tracks ({s.rows_in} rows) into {s.tracks_out} ({s.rows_out} rows) in "
          f"{s.seconds:.2f} s -> {out_path}; evidence {evidence or 'none'}; detections {detections or 'none'}",
          file=out)
    print(f"merged rows {s.merged_rows} (tracks emptied {s.emptied}), duplicates dropped {s.duplicate_rows}, "
          f"links {s.links}, filled {s.filled}, trimmed {s.trimmed}, dropped {s.dropped_rows}, "
          f"start rows {s.head_rows} (unsupported cut {s.head_cut_rows}), held rows {s.held_rows}, "
          f"moves carried on unseen {s.unseen_move_rows}, motion heading's lag taken out "
          f"{s.learned.get('yaw_lag_frames', 0)} frames", file=out)


def score_pair(scene: str, sub: Path, refined: Path, out: IO[str]) -> dict[str, Any]:
    """Score the online and the refined submission on the scene's ground truth (printed and returned)."""
    from mtmc3d.eval.scoring import score_submission
    from mtmc3d.io.submission import read_submission

    gt = Path(scene) / "ground_truth.json"
    if not gt.is_file():
        raise ConfigError(f"--eval: {gt} not found")
    rows = read_submission(sub)
    sid = int(rows.scene_id[0]) if len(rows) else 0
    doc = {}
    for name, p in (("online", sub), ("refined", refined)):
        res = score_submission(gt, p, scene_id=sid)
        print(f"{name:<8} {res.headline()}", file=out)
        doc[name] = res.to_json()
    return doc
