"""2D evaluation of the single-camera and 2D multi-camera stages against ``2d bounding box visible``.

- Per camera: one TrackEval sequence per camera (timestep = frame, GT = the camera's visible 2D boxes with
  their object ids, predictions = that camera's MOT track file), similarity = 2D box IoU (TrackEval's
  ``_calculate_box_ious`` conventions); HOTA (+ CLEAR, Identity) per camera, and all cameras combined as
  TrackEval's ``COMBINED_SEQ`` (summed counts, TP-weighted association scores).
- Multi-camera: every (camera, frame) is one timestep of a single sequence, so a prediction id must denote
  the same object in every camera to score association: an object tracked perfectly in each camera but
  under different ids per camera gets AssA well below 1.

Class-agnostic: all classes of a camera are one sequence (single-camera trackers keep ids unique per camera).
Frames follow the protocol window of :class:`~mtmc3d.eval.config.EvalConfig` (``min_frame <= f < max_frame``).
Duplicate ids within a camera frame raise :class:`SceneFormatError` naming the rows.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from mtmc3d.core.errors import SceneFormatError
from mtmc3d.core.types import FloatArray, IntArray
from mtmc3d.eval import clear, hota, identity
from mtmc3d.eval.config import EvalConfig
from mtmc3d.eval.sequence import Sequence, build_sequence
from mtmc3d.eval.similarity import iou_2d_pairs


@dataclass(frozen=True)
class Boxes2DTable:
    """2D boxes of one camera over frames: ``frame (N,)``, ``ids (N,)``, ``xyxy (N, 4)`` pixels."""

    frame: IntArray
    ids: IntArray
    xyxy: FloatArray

    @classmethod
    def empty(cls) -> Boxes2DTable:
        return cls(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 4)))

    def window(self, cfg: EvalConfig) -> Boxes2DTable:
        k = (self.frame >= cfg.min_frame) & (self.frame < cfg.max_frame)
        return Boxes2DTable(self.frame[k], self.ids[k], self.xyxy[k])


@dataclass
class Eval2DResult:
    """Per-camera scores, the all-camera combination and (optionally) the multi-camera score; values in [0, 1]."""

    per_camera: dict[str, dict[str, float]]
    combined: dict[str, float]
    multi_camera: dict[str, float] | None = None
    skipped: list[str] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        """Every number, metric values on the 0-100 scale (counts unscaled), like the 3D result."""

        def scale(d: dict[str, float] | None) -> dict[str, float] | None:
            counts = ("IDSW", "GT_rows", "pred_rows")
            return None if d is None else {k: (v if k in counts else v * 100) for k, v in d.items()}

        return {"per_camera": {c: scale(v) for c, v in self.per_camera.items()}, "combined": scale(self.combined),
                "multi_camera": scale(self.multi_camera), "skipped": self.skipped}

    def headline(self, which: str = "combined") -> str:
        d = self.multi_camera if which == "multi_camera" and self.multi_camera is not None else self.combined
        return " ".join(f"{k}={d.get(k, 0.0) * 100:.2f}" for k in ("HOTA", "DetA", "AssA", "LocA"))


def gt_2d_tables(frames: Iterable[tuple[int, Any]], cameras: Iterable[str] | None = None) -> dict[str, Boxes2DTable]:
    """Collect ``2d bounding box visible`` per camera from ``(frame, GTFrame)`` pairs (streams once)."""
    want = None if cameras is None else set(cameras)
    acc: dict[str, tuple[list, list, list]] = {}
    for f, fr in frames:
        for cam, (ids, xyxy) in fr.visible.items():
            if want is not None and cam not in want:
                continue
            a = acc.setdefault(cam, ([], [], []))
            a[0].append(np.full(len(ids), f, dtype=np.int64))
            a[1].append(np.asarray(ids, dtype=np.int64))
            a[2].append(np.asarray(xyxy, dtype=np.float64).reshape(-1, 4))
    return {cam: Boxes2DTable(np.concatenate(a[0]), np.concatenate(a[1]), np.concatenate(a[2]))
            for cam, a in sorted(acc.items())}


def track_table(table: Any) -> Boxes2DTable:
    """A :class:`~mtmc3d.io.motdet.DetectionTable` of a track file as a :class:`Boxes2DTable`."""
    return Boxes2DTable(np.asarray(table.frame_of_row, np.int64), np.asarray(table.ids, np.int64),
                        np.asarray(table.xyxy, np.float64))


def _sequence(gt: Boxes2DTable, pred: Boxes2DTable, time_gt: IntArray, time_pr: IntArray,
              num_timesteps: int) -> Sequence:
    def sim(gr: IntArray, tr: IntArray) -> FloatArray:
        return iou_2d_pairs(gt.xyxy[gr], pred.xyxy[tr])

    return build_sequence(time_gt, gt.ids, time_pr, pred.ids, sim, num_timesteps=num_timesteps)


def _scores(seq: Sequence, cfg: EvalConfig) -> tuple[dict[str, float], hota.HotaResult, dict, dict]:
    h = hota.hota_sequence(seq)
    c = clear.clear_sequence(seq, cfg.clear_threshold)
    i = identity.identity_sequence(seq, cfg.identity_threshold)
    return _merge(h, c, i, seq.num_gt, seq.num_tr), h, c, i


def _merge(h: hota.HotaResult, c: dict, i: dict, n_gt: int, n_tr: int) -> dict[str, float]:
    out = h.summary()
    out.update(MOTA=c["MOTA"], MOTP=c["MOTP"], IDSW=c["IDSW"], IDF1=i["IDF1"], IDP=i["IDP"], IDR=i["IDR"],
               GT_rows=float(n_gt), pred_rows=float(n_tr))
    return out


def evaluate_2d(gt: Mapping[str, Boxes2DTable], pred: Mapping[str, Boxes2DTable], *,
                config: EvalConfig | None = None, multi_camera: bool = False) -> Eval2DResult:
    """Score per-camera 2D tracks; cameras present on one side only are listed in ``skipped``."""
    cfg = config or EvalConfig()
    check_tables(gt, "ground truth")
    check_tables(pred, "prediction")
    per_camera: dict[str, dict[str, float]] = {}
    parts: list[tuple[hota.HotaResult, dict, dict]] = []
    skipped = []
    cams = sorted(set(gt) & set(pred))
    skipped += [f"{c}: no prediction file" for c in sorted(set(gt) - set(pred))]
    skipped += [f"{c}: no ground truth" for c in sorted(set(pred) - set(gt))]
    windowed = {c: (gt[c].window(cfg), pred[c].window(cfg)) for c in cams}
    for cam, (g, p) in windowed.items():
        seq = _sequence(g, p, g.frame, p.frame, cfg.max_frame)
        seq.check_unique_ids(f"camera {cam}")
        per_camera[cam], h, c, i = _scores(seq, cfg)
        parts.append((h, c, i))
    if parts:
        combined = _merge(hota.combine_sequences([x[0] for x in parts]),
                          clear.combine_sequences([x[1] for x in parts]),
                          identity.combine_sequences([x[2] for x in parts]),
                          sum(int(v["GT_rows"]) for v in per_camera.values()),
                          sum(int(v["pred_rows"]) for v in per_camera.values()))
    else:
        combined = {k: 0.0 for k in ("HOTA", "DetA", "AssA", "LocA")}
        warnings.warn("evaluate_2d: no camera has both ground truth and predictions; every score is 0",
                      stacklevel=2)
    result = Eval2DResult(per_camera, combined, None, skipped)
    if multi_camera and windowed:
        span = cfg.max_frame
        gs = [g for g, _ in windowed.values()]
        ps = [p for _, p in windowed.values()]
        g_all = Boxes2DTable(*(np.concatenate([getattr(x, k) for x in gs]) for k in ("frame", "ids", "xyxy")))
        p_all = Boxes2DTable(*(np.concatenate([getattr(x, k) for x in ps]) for k in ("frame", "ids", "xyxy")))
        tg = np.concatenate([np.full(len(x.frame), k) for k, x in enumerate(gs)]) * span + g_all.frame
        tp = np.concatenate([np.full(len(x.frame), k) for k, x in enumerate(ps)]) * span + p_all.frame
        seq = _sequence(g_all, p_all, tg, tp, span * len(gs))
        result.multi_camera = _scores(seq, cfg)[0]
    return result


def check_tables(tables: Mapping[str, Boxes2DTable], what: str) -> None:
    """Raise :class:`SceneFormatError` for NaN or inverted boxes, naming the camera and row."""
    for cam, t in tables.items():
        bad = ~np.all(np.isfinite(t.xyxy), axis=1) | (t.xyxy[:, 2] < t.xyxy[:, 0]) | (t.xyxy[:, 3] < t.xyxy[:, 1])
        if bad.any():
            r = int(np.flatnonzero(bad)[0])
            raise SceneFormatError(f"{what}: camera {cam}: row {r} (frame {t.frame[r]}, id {t.ids[r]}): "
                                   f"box {t.xyxy[r].tolist()} is NaN or has negative size")


# ------------------------------------------------------------------------------------ flat rows (tests, benchmarks)
def rows(frame: int, ids: npt.ArrayLike, classes: npt.ArrayLike, xyxy: FloatArray) -> FloatArray:
    """(N, 7) rows ``(frame, id, class, x1, y1, x2, y2)`` for :func:`score_2d`."""
    ids = np.asarray(ids).reshape(-1)
    return np.column_stack([np.full(ids.size, frame), ids, np.asarray(classes).reshape(-1), xyxy.reshape(-1, 4)])


def score_2d(gt_rows: FloatArray, tr_rows: FloatArray) -> dict[str, float]:
    """HOTA, DetA, AssA (alpha-averaged), IDF1, MOTA in [0, 1] and IDSW of (N, 7) track rows vs GT rows."""
    g, t = gt_rows.reshape(-1, 7), tr_rows.reshape(-1, 7)

    def sim(gr: IntArray, tr: IntArray) -> FloatArray:
        return iou_2d_pairs(g[gr, 3:7], t[tr, 3:7]) * (g[gr, 2] == t[tr, 2])

    seq = build_sequence(g[:, 0], g[:, 1], t[:, 0], t[:, 1], sim)
    h = hota.hota_sequence(seq).summary()
    clr = clear.clear_sequence(seq)
    return {"HOTA": h["HOTA"], "DetA": h["DetA"], "AssA": h["AssA"], "IDF1": identity.identity_sequence(seq)["IDF1"],
            "MOTA": clr["MOTA"], "IDSW": clr["IDSW"]}
