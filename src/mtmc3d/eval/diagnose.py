"""Why a submission scores what it does: per-class identity, miss, false-positive, error and jump figures.

Algorithm, per class (rows of one class on both sides; a track is a (class, object id) pair):

1. **Matching** — CLEAR MOT's per-frame matching (:func:`mtmc3d.eval.clear.clear_matches`) on the similarity
   ``1 - d / max_distance`` (d = centre distance over ``dims`` coordinates), so a pair matches only within the
   gate, the Hungarian minimises the summed distance, and a pair that continues the previous frame's match
   wins over any other (the 1000 bonus of CLEAR), which is what makes id switches count properly.
2. **Identity** — per GT object, in frame order: *id switches* (a match whose predicted id differs from the
   object's previous matched id, as CLEAR's IDSW), *fragments* (a matched run of the object's rows that
   follows an unmatched row after an earlier matched run: runs - 1), *ids per object* (distinct predicted
   ids matched to it, over objects matched in at least ``min_matched_frames`` frames).
3. **Missed GT rows** by cause: ``invisible`` (no camera has a "2d bounding box visible" entry for it),
   ``confirmation_delay`` (visible, and fewer than ``confirmation_frames`` frames after its visibility onset:
   the first visible row of a run of visible rows in consecutive frames, i.e. its first visible frame or its
   reappearance after being invisible or absent), ``no_track`` (the rest).
4. **False predicted rows** by cause: ``duplicate`` (within the gate of a same-class GT object that is matched
   to another prediction in that frame), ``no_object`` (the rest).
5. **Errors** over matched rows: centre distance (metres, ``dims`` coordinates), absolute size error per
   dimension (w, l, h) and its L1 sum, yaw error modulo 180 degrees (``min(|dy|, pi - |dy|)`` with dy wrapped,
   in degrees), split by whether the GT object moves: its ground speed from the GT centre ``speed_window``
   frames before and after (clamped to its rows) exceeds ``moving_speed``.
6. **Teleports** — per predicted track, between consecutive frames in which it appears (f1 < f2): a ground
   (x, y) jump longer than ``max_speed[class] * (f2 - f1) / fps + teleport_slack`` metres.

Everything is vectorised over rows: cost O((G + T) log(G + T)) for the sorts plus O(P) for the P same-frame
pairs within the gate (a ground grid finds them, :func:`mtmc3d.eval.sequence.near_pairs`) and one small
Hungarian per ambiguous group of pairs — on the order of a second for a 9000-frame scene.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from mtmc3d.core.errors import SceneFormatError
from mtmc3d.core.params import param, validate
from mtmc3d.core.types import CLASS_NAMES, NUM_CLASSES, BoolArray, FloatArray, IntArray
from mtmc3d.eval.clear import clear_matches
from mtmc3d.eval.sequence import build_sequence, duplicate_rows, near_pairs
from mtmc3d.eval.similarity import location_pairs
from mtmc3d.io.submission import BoxTable

MISS_CAUSES = ("invisible", "confirmation_delay", "no_track")
FALSE_CAUSES = ("duplicate", "no_object")
#: documented default maximum ground speeds (m/s) per class id, used to flag teleports (not learned from GT).
DEFAULT_MAX_SPEED = (3.0, 4.0, 3.0, 3.0, 2.0, 2.0)
FORMAT = "mtmc3d-diagnose/1"


@dataclass(frozen=True, kw_only=True)
class DiagnoseConfig:
    """Settings of :func:`diagnose` (each a decision threshold; see the module docstring for its use)."""

    max_distance: float = param(1.0, "matching gate in metres: a prediction further than this from a GT centre "
                                "never matches it; larger forgives more position error", lo=0.0, lo_open=True)
    dims: int = param(3, "coordinates of the matching / centre-error distance: 3 = (x, y, z), 2 = ground (x, y)",
                      choices=(2, 3))
    min_matched_frames: int = param(15, "a GT object counts in 'ids per object' once matched in this many "
                                    "frames; lower counts briefly seen objects too", lo=1)
    confirmation_frames: int = param(10, "a visible GT row missed within this many frames of its visibility "
                                     "onset is a 'confirmation_delay' miss, else 'no_track'", lo=0)
    fps: float = param(30.0, "frames per second (turns frame gaps into seconds for speeds)", lo=0.0,
                       lo_open=True)
    speed_window: int = param(5, "GT speed from the centre this many frames before and after", lo=1)
    moving_speed: float = param(0.2, "a GT object faster than this (m/s, ground plane) is 'moving' for the "
                                "yaw-error split", lo=0.0)
    yaw_threshold: float = param(30.0, "yaw errors above this many degrees are counted as gross", lo=0.0,
                                 hi=90.0)
    max_speed: tuple[float, ...] = param(DEFAULT_MAX_SPEED, "per-class maximum plausible ground speed (m/s) of a "
                                         "predicted track; faster jumps are teleports", lo=0.0, lo_open=True,
                                         per_class=True)
    teleport_slack: float = param(0.0, "metres a jump may exceed max_speed * dt before it is a teleport; raise "
                                  "it (e.g. 0.3) to ignore box jitter and keep only real jumps", lo=0.0)

    def __post_init__(self) -> None:
        validate(self, "diagnose")


@dataclass(frozen=True, eq=False)
class ClassDiagnosis:
    """Figures of one class (``class_id`` -1: all classes pooled). Arrays are per matched row unless noted.

    Attributes:
        ids_per_object: (O,) distinct predicted ids matched to each GT object matched in at least
            ``min_matched_frames`` frames.
        centre_error: (M,) metres; size_error: (M, 3) absolute w, l, h error in metres; yaw_error: (M,)
            degrees in [0, 90]; gt_moving: (M,) whether the matched GT object is moving.
        teleport_*: (E,) per teleport event: class, predicted id, frame of arrival, previous frame, jump (m).
        speed_*: (S,) per consecutive pair of rows of a predicted track: class, id, later frame, ground
            speed (m/s) — the data of the speed plot.
    """

    class_id: int
    gt_objects: int
    pred_ids: int
    gt_rows: int
    pred_rows: int
    matched_rows: int
    id_switches: int
    fragments: int
    missed: dict[str, int]
    false: dict[str, int]
    ids_per_object: IntArray
    centre_error: FloatArray
    size_error: FloatArray
    yaw_error: FloatArray
    gt_moving: BoolArray
    teleport_class: IntArray
    teleport_id: IntArray
    teleport_frame: IntArray
    teleport_prev_frame: IntArray
    teleport_jump: FloatArray
    speed_class: IntArray
    speed_id: IntArray
    speed_frame: IntArray
    speed: FloatArray

    @property
    def name(self) -> str:
        return CLASS_NAMES[self.class_id] if 0 <= self.class_id < NUM_CLASSES else "all"

    def summary(self, yaw_threshold: float = 30.0) -> dict[str, Any]:
        """Every figure as plain numbers (NaN where there is nothing to measure)."""
        ipo = self.ids_per_object
        ymov, ystill = self.yaw_error[self.gt_moving], self.yaw_error[~self.gt_moving]
        hist = np.bincount(ipo) if ipo.size else np.zeros(0, dtype=np.int64)
        if self.teleport_jump.size:
            k = int(np.argmax(self.teleport_jump))
            largest: dict[str, Any] | None = {
                "jump_m": float(self.teleport_jump[k]), "class": CLASS_NAMES[int(self.teleport_class[k])],
                "object_id": int(self.teleport_id[k]), "frame": int(self.teleport_frame[k]),
                "prev_frame": int(self.teleport_prev_frame[k])}
        else:
            largest = None
        tracks = np.unique(self.teleport_class * (1 << 40) + self.teleport_id).size
        l1 = self.size_error.sum(axis=1)
        return {
            "class": self.name, "class_id": self.class_id,
            "gt_objects": self.gt_objects, "pred_ids": self.pred_ids, "gt_rows": self.gt_rows,
            "pred_rows": self.pred_rows, "matched_rows": self.matched_rows,
            "ids_per_object": {"objects": int(ipo.size), "mean": _mean(ipo), "max": int(ipo.max(initial=0)),
                               "histogram": {str(k): int(n) for k, n in enumerate(hist) if k and n}},
            "id_switches": self.id_switches, "fragments": self.fragments,
            "missed": {"total": sum(self.missed.values()), **self.missed},
            "false": {"total": sum(self.false.values()), **self.false},
            "centre_error_m": _pcts(self.centre_error),
            "size_error_m": {"l1": _pcts(l1), **{d: _pcts(self.size_error[:, i]) for i, d in enumerate("wlh")}},
            "yaw_error_deg": {"all": _pcts(self.yaw_error),
                              "moving": {**_pcts(ymov), "rows": int(ymov.size),
                                         "gross_fraction": _frac(ymov > yaw_threshold)},
                              "still": {**_pcts(ystill), "rows": int(ystill.size),
                                        "gross_fraction": _frac(ystill > yaw_threshold)}},
            "teleports": {"events": int(self.teleport_jump.size), "ids": int(tracks), "largest": largest},
        }


@dataclass(frozen=True, eq=False)
class Diagnosis:
    """Result of :func:`diagnose`: one :class:`ClassDiagnosis` per class present on either side, and all pooled."""

    per_class: dict[int, ClassDiagnosis]
    overall: ClassDiagnosis
    config: DiagnoseConfig = field(default_factory=DiagnoseConfig)

    def to_json(self) -> dict[str, Any]:
        thr = self.config.yaw_threshold
        return _finite({"format": FORMAT, "config": asdict(self.config),
                        "classes": [d.summary(thr) for d in self.per_class.values()],
                        "overall": self.overall.summary(thr)})

    def write_json(self, path: str | Path, **extra: Any) -> None:
        """Write :meth:`to_json` (plus ``extra`` top-level keys, e.g. the input paths) atomically."""
        from mtmc3d.io.atomic import atomic_write

        with atomic_write(path) as fh:
            json.dump({**extra, **self.to_json()}, fh, indent=1)
            fh.write("\n")


def _mean(a: npt.NDArray[Any]) -> float:
    return float(np.mean(a)) if a.size else float("nan")


def _frac(mask: BoolArray) -> float:
    return float(np.mean(mask)) if mask.size else float("nan")


def _pcts(a: FloatArray) -> dict[str, float]:
    if not a.size:
        return {"p50": float("nan"), "p90": float("nan")}
    p50, p90 = np.percentile(a, [50, 90])
    return {"p50": float(p50), "p90": float(p90)}


def _finite(x: Any) -> Any:
    """NaN / inf -> None, recursively (JSON has no NaN)."""
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_finite(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


# --------------------------------------------------------------------------------------------------------------
# inputs
# --------------------------------------------------------------------------------------------------------------


def gt_table_with_visibility(gt: Any, scene_id: int = 0) -> tuple[BoxTable, BoolArray]:
    """A :class:`~mtmc3d.io.ground_truth.GroundTruth` as ``(BoxTable, visible (G,))``.

    ``visible[i]`` is true when GT row i has a "2d bounding box visible" entry in at least one camera (rows are
    in the order of ``gt.to_table``: frame order, file order within a frame).
    """
    vis = []
    for _, fr in gt.items():
        seen = [ids for ids, _ in fr.visible.values()]
        ids = np.concatenate(seen) if seen else np.zeros(0, dtype=np.int64)
        vis.append(np.isin(fr.boxes.track_id, ids))
    visible = np.concatenate(vis) if vis else np.zeros(0, dtype=bool)
    return gt.to_table(scene_id), visible


def _check_unique(table: BoxTable, source: str) -> None:
    dup = duplicate_rows(table.frame * NUM_CLASSES + table.class_id, table.object_id)
    if dup.size:
        r = int(dup[0])
        raise SceneFormatError(f"{source}: frame {table.frame[r]}: field 'object id': {CLASS_NAMES[table.class_id[r]]} "
                               f"{table.object_id[r]} appears more than once ({dup.size} rows in total)")


# --------------------------------------------------------------------------------------------------------------
# the algorithm
# --------------------------------------------------------------------------------------------------------------


def _segments(key: IntArray) -> BoolArray:
    """(N,) sorted keys -> True where a new key starts."""
    first = np.ones(key.shape[0], dtype=bool)
    first[1:] = key[1:] != key[:-1]
    return first


def _match(gt: BoxTable, pred: BoxTable, cfg: DiagnoseConfig) -> tuple[IntArray, IntArray, Any]:
    """CLEAR matching within the gate: ``(gt_match (G,), pred_match (T,), sequence)``, -1 = unmatched."""
    gate, dims = cfg.max_distance, cfg.dims

    def sim(gr: IntArray, tr: IntArray) -> FloatArray:
        return location_pairs(gt.centre[gr], pred.centre[tr], gate, dims)

    pairs = near_pairs(gt.frame, gt.centre[:, :2], pred.frame, pred.centre[:, :2], gate)
    seq = build_sequence(gt.frame, gt.object_id, pred.frame, pred.object_id, sim, pairs=pairs)
    hit = np.flatnonzero(clear_matches(seq, threshold=0.0))
    gt_match = np.full(len(gt), -1, dtype=np.int64)
    pred_match = np.full(len(pred), -1, dtype=np.int64)
    gt_match[seq.pair_gt[hit]] = seq.pair_tr[hit]
    pred_match[seq.pair_tr[hit]] = seq.pair_gt[hit]
    return gt_match, pred_match, seq


def _identity(gt: BoxTable, pred: BoxTable, gt_match: IntArray, cfg: DiagnoseConfig) -> tuple[int, int, IntArray]:
    """``(id switches, fragments, ids per counted object)`` from the matches of each GT object in frame order."""
    o = np.lexsort((gt.frame, gt.object_id))
    gid, m = gt.object_id[o], gt_match[o]
    start = _segments(gid)
    hit = m >= 0
    # fragments: matched runs after the first, within each object's rows
    after_miss = np.ones(gid.shape[0], dtype=bool)
    after_miss[1:] = ~hit[:-1]
    run_start = hit & (start | after_miss)
    runs = np.bincount(np.cumsum(start) - 1, weights=run_start, minlength=int(start.sum()))
    fragments = int(np.maximum(runs - 1, 0).sum())
    # id switches: consecutive matches of one object with different predicted ids
    mg, mp = gid[hit], pred.object_id[m[hit]]
    same = mg[1:] == mg[:-1]
    switches = int(np.sum(same & (mp[1:] != mp[:-1])))
    # ids per object, over objects matched often enough
    objs, matched_frames = np.unique(mg, return_counts=True)
    counted = objs[matched_frames >= cfg.min_matched_frames]
    pairs = np.unique(np.stack([mg, mp]), axis=1) if mg.size else np.zeros((2, 0), dtype=np.int64)
    pairs = pairs[:, np.isin(pairs[0], counted)]
    _, ids_per_object = np.unique(pairs[0], return_counts=True)
    return switches, fragments, ids_per_object.astype(np.int64)


def _miss_causes(gt: BoxTable, visible: BoolArray, gt_match: IntArray, cfg: DiagnoseConfig) -> dict[str, int]:
    o = np.lexsort((gt.frame, gt.object_id))
    gid, f, v, miss = gt.object_id[o], gt.frame[o], visible[o], gt_match[o] < 0
    cont = np.zeros(gid.shape[0], dtype=bool)  # the previous row is the same object, the previous frame, visible
    cont[1:] = (gid[1:] == gid[:-1]) & (f[1:] == f[:-1] + 1) & v[:-1]
    onset = v & ~cont
    idx = np.where(onset, np.arange(gid.shape[0]), -1)
    last_onset = np.maximum.accumulate(idx) if idx.size else idx
    since = f - f[np.maximum(last_onset, 0)]
    early = v & (since < cfg.confirmation_frames)
    return {"invisible": int(np.sum(miss & ~v)), "confirmation_delay": int(np.sum(miss & early)),
            "no_track": int(np.sum(miss & v & ~early))}


def _false_causes(pred_match: IntArray, gt_match: IntArray, seq: Any) -> dict[str, int]:
    unmatched = pred_match < 0
    near_taken = np.zeros(pred_match.shape[0], dtype=bool)
    near_taken[seq.pair_tr[gt_match[seq.pair_gt] >= 0]] = True
    dup = unmatched & near_taken
    return {"duplicate": int(dup.sum()), "no_object": int(np.sum(unmatched & ~near_taken))}


def _gt_speed(gt: BoxTable, cfg: DiagnoseConfig) -> FloatArray:
    """(G,) ground speed (m/s) of every GT row from its object's centre ``speed_window`` frames around it."""
    n = len(gt)
    if n == 0:
        return np.zeros(0)
    o = np.lexsort((gt.frame, gt.object_id))
    _, obj = np.unique(gt.object_id[o], return_inverse=True)
    span = int(gt.frame.max()) + 2 * cfg.speed_window + 2
    key = obj.astype(np.int64) * span + gt.frame[o] + cfg.speed_window
    a = np.searchsorted(key, key - cfg.speed_window, side="left")
    b = np.searchsorted(key, key + cfg.speed_window, side="right") - 1
    xy = gt.centre[o, :2]
    dt = (gt.frame[o][b] - gt.frame[o][a]) / cfg.fps
    dist = np.linalg.norm(xy[b] - xy[a], axis=1)
    speed = np.zeros(n)
    speed[o] = np.where(dt > 0, dist / np.where(dt > 0, dt, 1.0), 0.0)
    return speed


def _track_pairs(pred: BoxTable) -> tuple[IntArray, IntArray]:
    """``(o, k)``: rows sorted by (class, id, frame), and the sorted positions k whose row follows row k - 1 of
    the same track (the later row of each consecutive pair)."""
    o = np.lexsort((pred.frame, pred.object_id, pred.class_id))
    cls, tid = pred.class_id[o], pred.object_id[o]
    return o, np.flatnonzero((tid[1:] == tid[:-1]) & (cls[1:] == cls[:-1])) + 1


def _track_jumps(pred: BoxTable, cfg: DiagnoseConfig) -> tuple[IntArray, IntArray, IntArray, FloatArray,
                                                                FloatArray, BoolArray]:
    """Per consecutive pair of rows of a predicted track: (id, frame, prev frame, jump m, speed m/s, teleport)."""
    o, k = _track_pairs(pred)
    cls, tid, f, xy = pred.class_id[o], pred.object_id[o], pred.frame[o], pred.centre[o, :2]
    jump = np.linalg.norm(xy[k] - xy[k - 1], axis=1)
    dt = (f[k] - f[k - 1]) / cfg.fps
    limit = np.asarray(cfg.max_speed, dtype=np.float64)[cls[k]] * dt + cfg.teleport_slack
    return tid[k], f[k], f[k - 1], jump, jump / dt, jump > limit


def _yaw_error_deg(a: FloatArray, b: FloatArray) -> FloatArray:
    """|a - b| modulo pi (a box's heading is ambiguous by 180 degrees), in degrees in [0, 90]."""
    d = np.mod(a - b, np.pi)
    return np.degrees(np.minimum(d, np.pi - d))


def diagnose_class(gt: BoxTable, visible: BoolArray, pred: BoxTable, class_id: int,
                   config: DiagnoseConfig | None = None) -> ClassDiagnosis:
    """Figures of one class: ``gt`` (G rows, with ``visible (G,)``) and ``pred`` (T rows) of that class only."""
    cfg = config or DiagnoseConfig()
    gt_match, pred_match, seq = _match(gt, pred, cfg)
    switches, fragments, ipo = _identity(gt, pred, gt_match, cfg)
    g = np.flatnonzero(gt_match >= 0)
    p = gt_match[g]
    speed = _gt_speed(gt, cfg)
    tid, tf, tpf, jump, tspeed, tele = _track_jumps(pred, cfg)
    ne = int(tele.sum())
    return ClassDiagnosis(
        class_id=class_id, gt_objects=int(np.unique(gt.object_id).size), pred_ids=int(np.unique(pred.object_id).size),
        gt_rows=len(gt), pred_rows=len(pred), matched_rows=int(g.size), id_switches=switches, fragments=fragments,
        missed=_miss_causes(gt, visible, gt_match, cfg), false=_false_causes(pred_match, gt_match, seq),
        ids_per_object=ipo,
        centre_error=np.linalg.norm(gt.centre[g, :cfg.dims] - pred.centre[p, :cfg.dims], axis=1),
        size_error=np.abs(gt.size[g] - pred.size[p]), yaw_error=_yaw_error_deg(pred.yaw[p], gt.yaw[g]),
        gt_moving=speed[g] > cfg.moving_speed,
        teleport_class=np.full(ne, class_id, dtype=np.int64), teleport_id=tid[tele], teleport_frame=tf[tele],
        teleport_prev_frame=tpf[tele], teleport_jump=jump[tele],
        speed_class=np.full(tid.size, class_id, dtype=np.int64), speed_id=tid, speed_frame=tf, speed=tspeed)


def combine(parts: list[ClassDiagnosis]) -> ClassDiagnosis:
    """All classes pooled (class id -1): counts summed, per-row arrays concatenated."""
    kw: dict[str, Any] = {"class_id": -1}
    for f in fields(ClassDiagnosis):
        if f.name == "class_id":
            continue
        vals = [getattr(d, f.name) for d in parts]
        if f.name in ("missed", "false"):
            causes = MISS_CAUSES if f.name == "missed" else FALSE_CAUSES
            kw[f.name] = {c: sum(v[c] for v in vals) for c in causes}
        elif f.name == "size_error":
            kw[f.name] = np.concatenate(vals) if vals else np.zeros((0, 3))
        elif f.name in ("gt_objects", "pred_ids", "gt_rows", "pred_rows", "matched_rows", "id_switches",
                        "fragments"):
            kw[f.name] = int(sum(vals))
        else:
            dtype = {"gt_moving": bool}.get(f.name, np.float64 if "error" in f.name or f.name in
                                             ("teleport_jump", "speed") else np.int64)
            kw[f.name] = np.concatenate(vals).astype(dtype) if vals else np.zeros(0, dtype=dtype)
    return ClassDiagnosis(**kw)


@dataclass(frozen=True, eq=False)
class RowEvents:
    """Per predicted row of a whole scene (all classes), for pictures: the GT object it matches and where the
    identity events of :func:`diagnose` happen (same matching, same rules).

    Attributes:
        gt_object: (T,) object id of the GT row each predicted row is matched to, -1 = unmatched.
        switch_rows: indices of predicted rows at which a GT object changes predicted id (an id switch).
        teleport_rows: indices of predicted rows reached by a teleport, and ``teleport_from`` the index of the
            same track's row before the jump.
    """

    gt_object: IntArray
    switch_rows: IntArray
    teleport_rows: IntArray
    teleport_from: IntArray


def row_events(gt: BoxTable, pred: BoxTable, config: DiagnoseConfig | None = None) -> RowEvents:
    """:class:`RowEvents` of ``pred`` against ``gt`` (one scene), class by class. Cost as :func:`diagnose`."""
    cfg = config or DiagnoseConfig()
    gt_object = np.full(len(pred), -1, dtype=np.int64)
    switches, tele_to, tele_from = [], [], []
    for c in np.unique(pred.class_id).tolist():
        pi = np.flatnonzero(pred.class_id == c)
        gi = np.flatnonzero(gt.class_id == c)
        p, g = pred[pi], gt[gi]
        if len(g):
            gt_match, pred_match, _ = _match(g, p, cfg)
            hit = pred_match >= 0
            gt_object[pi[hit]] = g.object_id[pred_match[hit]]
            o = np.lexsort((g.frame, g.object_id))  # each object's matches in frame order, as _identity
            m = gt_match[o][gt_match[o] >= 0]
            gid = g.object_id[o][gt_match[o] >= 0]
            sw = (gid[1:] == gid[:-1]) & (p.object_id[m[1:]] != p.object_id[m[:-1]])
            switches.append(pi[m[1:][sw]])
        o, k = _track_pairs(p)
        *_, tele = _track_jumps(p, cfg)
        tele_to.append(pi[o[k[tele]]])
        tele_from.append(pi[o[k[tele] - 1]])

    def cat(parts: list[IntArray]) -> IntArray:
        return np.sort(np.concatenate(parts)).astype(np.int64) if parts else np.zeros(0, np.int64)

    order = np.argsort(np.concatenate(tele_to)) if tele_to else np.zeros(0, np.int64)
    return RowEvents(gt_object=gt_object, switch_rows=cat(switches),
                     teleport_rows=np.concatenate(tele_to)[order].astype(np.int64) if tele_to else order,
                     teleport_from=np.concatenate(tele_from)[order].astype(np.int64) if tele_from else order)


def diagnose(gt: BoxTable, gt_visible: npt.ArrayLike, pred: BoxTable, config: DiagnoseConfig | None = None, *,
             gt_source: str = "ground truth", pred_source: str = "prediction") -> Diagnosis:
    """Diagnose ``pred`` against ``gt`` (one scene; see module docstring).

    Args:
        gt: GT rows (G); gt_visible: (G,) whether each GT row is visible in some camera.
        pred: predicted rows (T) of the same scene (scene ids are ignored).
        gt_source, pred_source: names used in error messages (the file paths).
    Raises:
        SceneFormatError: an object id repeated within one frame and class, or a length mismatch.
    """
    cfg = config or DiagnoseConfig()
    visible = np.asarray(gt_visible, dtype=bool).reshape(-1)
    if visible.shape[0] != len(gt):
        raise SceneFormatError(f"{gt_source}: {visible.shape[0]} visibility flags for {len(gt)} rows")
    _check_unique(gt, gt_source)
    _check_unique(pred, pred_source)
    per_class: dict[int, ClassDiagnosis] = {}
    for c in sorted(set(np.unique(gt.class_id).tolist()) | set(np.unique(pred.class_id).tolist())):
        gs, ps = gt.class_id == c, pred.class_id == c
        per_class[int(c)] = diagnose_class(gt[gs], visible[gs], pred[ps], int(c), cfg)
    return Diagnosis(per_class=per_class, overall=combine(list(per_class.values())), config=cfg)
