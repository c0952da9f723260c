"""The official AIC25 Track 1 protocol: 3D HOTA per (scene, class), class mean per scene, GT-weighted final.

Protocol (docs/formats.md, "Scoring"; as NVIDIA's TrackEval-based validation server):

1. keep rows with ``min_frame <= frame < max_frame`` (default 0 <= f < 9000) in GT and predictions;
   values are rounded to 5 decimals, as the server's '%.5f' rewrite does (``round_decimals``);
2. every (scene, class) pair with rows in *both* GT and predictions is one TrackEval sequence (timestep =
   frame, ids = object ids) scored with HOTA; similarity = exact rotated 3D IoU (pitch = roll = 0), or the
   location similarity ``max(0, 1 - d / 2 m)`` on box centres with ``metric="location"``; a class with GT but
   no prediction (or the reverse) is skipped, not scored 0;
3. per scene: the unweighted mean over its evaluated classes of the alpha-averaged HOTA, DetA, AssA, LocA
   (and, as extras, every other HOTA field, MOTA, MOTP, IDF1, ...);
4. final: the mean over evaluated scenes weighted by each scene's number of GT rows after step 1.

A repeated object id within one frame of one (scene, class) makes TrackEval fail; here it raises
:class:`SceneFormatError` listing the offending rows. Values are in [0, 1]; printing multiplies by 100.

Cost: per sequence, a (frame, ground cell) grid join yields the nearby pairs, a bounding-circle / z-interval
screen drops most of them, exact clipping runs on the rest, then the sparse engines of
:mod:`mtmc3d.eval.hota` (speed: docs/benchmarks/eval.md).
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mtmc3d.core.errors import SceneFormatError
from mtmc3d.core.types import CLASS_NAMES, NUM_CLASSES
from mtmc3d.eval.clear import clear_sequence
from mtmc3d.eval.config import EvalConfig
from mtmc3d.eval.hota import ALPHAS, ARRAY_FIELDS, hota_sequence
from mtmc3d.eval.identity import identity_sequence
from mtmc3d.eval.sequence import Sequence, build_sequence, duplicate_rows, near_pairs
from mtmc3d.eval.similarity import iou_3d_pairs, location_pairs
from mtmc3d.io.submission import BoxTable

#: the four numbers of the official leaderboard, in print order.
HEADLINE = ("HOTA", "DetA", "AssA", "LocA")
#: per-sequence fields carried through the aggregation (headline first).
FIELDS = (*HEADLINE, "DetRe", "DetPr", "AssRe", "AssPr", "OWTA", "MOTA", "MOTP", "IDF1", "IDP", "IDR")
COUNTS = ("IDSW", "HOTA_TP(0.5)", "GT_rows", "pred_rows", "weight")


@dataclass
class Aic25Result:
    """Scores of one evaluation (values in [0, 1]; counts as floats).

    Attributes:
        final: metric -> GT-row-weighted mean over evaluated scenes.
        per_scene: scene id -> metric -> unweighted mean over the scene's evaluated classes.
        per_class: (scene id, class id) -> metric -> value of that sequence (including counts).
        scene_weights: scene id -> number of GT rows after the frame window (the final's weights).
        skipped: (scene id, class id, reason) of pairs present on one side only.
        curves: (scene id, class id) -> HOTA field -> its 19 per-alpha values (alphas 0.05 .. 0.95).
        metric: "iou" or "location".
    """

    final: dict[str, float]
    per_scene: dict[int, dict[str, float]]
    per_class: dict[tuple[int, int], dict[str, float]]
    scene_weights: dict[int, int]
    skipped: list[tuple[int, int, str]] = field(default_factory=list)
    curves: dict[tuple[int, int], dict[str, list[float]]] = field(default_factory=dict)
    metric: str = "iou"
    config: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """Every number, JSON-ready (metric values on the 0-100 scale, counts unscaled)."""

        def scale(d: dict[str, float]) -> dict[str, float]:
            return {k: (v if k in COUNTS else v * 100) for k, v in d.items()}

        return {
            "metric": self.metric,
            "config": self.config,
            "final": scale(self.final),
            "per_scene": {str(s): {**scale(v), "weight": self.scene_weights.get(s, 0)}
                          for s, v in self.per_scene.items()},
            "per_class": [{"scene_id": s, "class_id": c, "class": CLASS_NAMES[c], **scale(v)}
                          for (s, c), v in self.per_class.items()],
            "skipped": [{"scene_id": s, "class_id": c, "reason": r} for s, c, r in self.skipped],
            "alphas": [round(float(a), 2) for a in ALPHAS],
            "curves": [{"scene_id": s, "class_id": c, **{k: [100 * x for x in v] for k, v in cv.items()}}
                       for (s, c), cv in self.curves.items()],
        }

    def write_json(self, path: str | Path) -> None:
        from mtmc3d.io.atomic import atomic_write

        with atomic_write(path) as fh:
            json.dump(self.to_json(), fh, indent=1, sort_keys=False)
            fh.write("\n")

    def headline(self) -> str:
        """``HOTA=xx.xx DetA=xx.xx AssA=xx.xx LocA=xx.xx`` (0-100)."""
        return " ".join(f"{k}={self.final.get(k, 0.0) * 100:.2f}" for k in HEADLINE)


def validate_table(table: BoxTable, what: str) -> None:
    """Raise :class:`SceneFormatError` naming the first bad row (NaN, negative size, unknown class...)."""
    checks = [
        (~np.all(np.isfinite(table.centre), axis=1), "centre is NaN or infinite"),
        (~np.all(np.isfinite(table.size), axis=1), "size is NaN or infinite"),
        (~np.isfinite(table.yaw), "yaw is NaN or infinite"),
        (np.any(table.size < 0, axis=1), "negative size"),
        ((table.class_id < 0) | (table.class_id >= NUM_CLASSES), f"class id outside 0..{NUM_CLASSES - 1}"),
        (table.frame < 0, "negative frame"),
    ]
    for bad, why in checks:
        if bad.any():
            r = int(np.flatnonzero(bad)[0])
            raise SceneFormatError(f"{what}: row {r} (scene {table.scene_id[r]}, class {table.class_id[r]}, "
                                   f"object {table.object_id[r]}, frame {table.frame[r]}): {why}; "
                                   f"{int(bad.sum())} bad row(s) in total")


def _prepare(table: BoxTable, cfg: EvalConfig) -> tuple[BoxTable, np.ndarray]:
    keep = (table.frame >= cfg.min_frame) & (table.frame < cfg.max_frame)
    rows = np.flatnonzero(keep)
    t = table[rows]
    if cfg.round_decimals >= 0:
        d = cfg.round_decimals
        t = BoxTable(t.scene_id, t.class_id, t.object_id, t.frame, np.round(t.centre, d), np.round(t.size, d),
                     np.round(t.yaw, d))
    return t, rows


def _groups(table: BoxTable) -> dict[tuple[int, int], np.ndarray]:
    """(scene, class) -> row indices, one argsort for all groups."""
    if len(table) == 0:
        return {}
    key = table.scene_id * NUM_CLASSES + table.class_id
    order = np.argsort(key, kind="stable")
    uk, starts = np.unique(key[order], return_index=True)
    ends = np.append(starts[1:], order.size)
    return {(int(k // NUM_CLASSES), int(k % NUM_CLASSES)): order[s:e] for k, s, e in zip(uk, starts, ends,
                                                                                            strict=True)}


def _duplicates(table: BoxTable, rows: np.ndarray, orig_rows: np.ndarray, what: str) -> str | None:
    """Message naming the rows whose (frame, object id) repeats within one (scene, class), or None."""
    dup = duplicate_rows(table.frame[rows], table.object_id[rows])
    if not dup.size:
        return None
    r = rows[dup]
    shown = ", ".join(f"row {orig_rows[i]} (frame {table.frame[i]}, object {table.object_id[i]})" for i in r[:10])
    more = f" and {r.size - 10} more" if r.size > 10 else ""
    return (f"{what}: scene {table.scene_id[r[0]]}, class {CLASS_NAMES[table.class_id[r[0]]]}: "
            f"the same object id appears more than once in a frame: {shown}{more}")


def sequence_of(gt: BoxTable, pred: BoxTable, cfg: EvalConfig) -> Sequence:
    """The TrackEval sequence of one (scene, class): timestep = frame, similarity per ``cfg.metric``.

    Candidate pairs come from a ground grid (:func:`~mtmc3d.eval.sequence.near_pairs`) whose cell is the
    largest distance at which a pair can still have a positive similarity (sum of the two largest bounding
    radii for IoU, the zero distance for the location similarity), so no positive pair is missed.
    """
    if cfg.metric == "iou":
        def sim(gr: np.ndarray, tr: np.ndarray) -> np.ndarray:
            return iou_3d_pairs(gt.centre[gr], gt.size[gr], gt.yaw[gr], pred.centre[tr], pred.size[tr],
                                pred.yaw[tr])

        radius = (lambda t: float(0.5 * np.hypot(t.size[:, 0], t.size[:, 1]).max(initial=0.0)))  # noqa: E731
        reach = radius(gt) + radius(pred)
    else:
        def sim(gr: np.ndarray, tr: np.ndarray) -> np.ndarray:
            return location_pairs(gt.centre[gr], pred.centre[tr], cfg.location_zero_distance, cfg.location_dims)

        reach = cfg.location_zero_distance
    pairs = near_pairs(gt.frame, gt.centre[:, :2], pred.frame, pred.centre[:, :2], reach)
    return build_sequence(gt.frame, gt.object_id, pred.frame, pred.object_id, sim, num_timesteps=cfg.max_frame,
                          pairs=pairs)


def score_sequence(seq: Sequence, cfg: EvalConfig) -> tuple[dict[str, float], dict[str, list[float]]]:
    """Alpha-averaged HOTA fields (+ CLEAR / Identity extras) of one sequence, and the per-alpha curves."""
    h = hota_sequence(seq)
    curves = {k: [float(x) for x in h[k]] for k in ARRAY_FIELDS}
    out = h.summary()
    out["HOTA_TP(0.5)"] = float(h["HOTA_TP"][9])
    if cfg.extra_metrics:
        c = clear_sequence(seq, cfg.clear_threshold)
        i = identity_sequence(seq, cfg.identity_threshold)
        out.update(MOTA=c["MOTA"], MOTP=c["MOTP"], IDSW=c["IDSW"], IDF1=i["IDF1"], IDP=i["IDP"], IDR=i["IDR"])
    out["GT_rows"] = float(seq.num_gt)
    out["pred_rows"] = float(seq.num_tr)
    return out, curves


def evaluate_aic25(gt: BoxTable, pred: BoxTable, *, config: EvalConfig | None = None, metric: str | None = None,
                   max_frame: int | None = None) -> Aic25Result:
    """Score ``pred`` against ``gt`` with the official AIC25 protocol (see module docstring).

    ``metric`` / ``max_frame`` override the corresponding fields of ``config`` (default :class:`EvalConfig`).
    An empty prediction gives zeros everywhere and a :class:`UserWarning`.
    """
    cfg = config or EvalConfig()
    if metric is not None or max_frame is not None:
        from dataclasses import replace

        cfg = replace(cfg, **({"metric": metric} if metric is not None else {}),
                      **({"max_frame": max_frame} if max_frame is not None else {}))
    validate_table(gt, "ground truth")
    validate_table(pred, "prediction")
    g, g_rows = _prepare(gt, cfg)
    p, p_rows = _prepare(pred, cfg)
    weights = {int(s): int(n) for s, n in zip(*np.unique(g.scene_id, return_counts=True), strict=True)}
    gg, pg = _groups(g), _groups(p)
    result = Aic25Result(final={}, per_scene={}, per_class={}, scene_weights=weights, metric=cfg.metric,
                         config={"min_frame": cfg.min_frame, "max_frame": cfg.max_frame, "metric": cfg.metric,
                                 "round_decimals": cfg.round_decimals})
    for key in sorted(set(gg) | set(pg)):
        if key not in pg:
            result.skipped.append((*key, "no prediction"))
            continue
        if key not in gg:
            result.skipped.append((*key, "no ground truth"))
            continue
        problem = _duplicates(g, gg[key], g_rows, "ground truth") or _duplicates(p, pg[key], p_rows, "prediction")
        if problem is not None:
            if cfg.on_duplicate == "error":
                raise SceneFormatError(problem)
            warnings.warn(f"evaluate_aic25: skipping a class: {problem}", stacklevel=2)
            result.skipped.append((*key, problem))
            continue
        seq = sequence_of(g[gg[key]], p[pg[key]], cfg)
        result.per_class[key], result.curves[key] = score_sequence(seq, cfg)
    fields = [f for f in FIELDS if any(f in v for v in result.per_class.values())]
    for s in sorted({s for s, _ in result.per_class}):
        vals = [v for (sc, _), v in result.per_class.items() if sc == s]
        result.per_scene[s] = {f: float(np.mean([v[f] for v in vals])) for f in fields}
        result.per_scene[s]["IDSW"] = float(sum(v.get("IDSW", 0.0) for v in vals))
    scored = [s for s in result.per_scene if weights.get(s, 0) > 0]
    total = sum(weights[s] for s in scored)
    result.final = {f: (sum(weights[s] * result.per_scene[s][f] for s in scored) / total if total else 0.0)
                    for f in (fields or list(HEADLINE))}
    if len(p) == 0 or not result.per_class:
        warnings.warn("evaluate_aic25: no (scene, class) pair has both ground truth and predictions "
                      f"({len(p)} prediction rows in the frame window); every score is 0", stacklevel=2)
    return result


def load_ground_truth_table(path: str | Path, scene_id: int | None = None) -> BoxTable:
    """GT as a :class:`BoxTable` from ``ground_truth.json`` (needs ``scene_id``) or an AIC25 text file."""
    path = Path(path)
    if path.suffix.lower() == ".json":
        if scene_id is None:
            raise SceneFormatError(f"{path}: a ground_truth.json holds one scene; give its scene id (--scene-id)")
        from mtmc3d.io.ground_truth import read_ground_truth

        return read_ground_truth(path).to_table(scene_id)
    from mtmc3d.io.submission import read_submission

    table = read_submission(path)
    if scene_id is not None:
        table = table[table.scene_id == scene_id]
    return table
