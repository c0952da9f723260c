"""Cost (similarity) functions and the assignment step of SORT / OC-SORT / Deep OC-SORT.

Every function here is a pure array function with one orientation: **rows are tracks, columns are
detections**. Boxes are ``[x1, y1, x2, y2]`` in image pixels of one camera. Nothing mutates its inputs.

* :func:`box_similarity` — IoU, or the GIoU / DIoU / CIoU variants rescaled from [-1, 1] to [0, 1] as in the
  OC-SORT reference (so one ``iou_threshold`` works for all).
* :func:`direction_consistency` — OC-SORT's Observation-Centric Momentum term: how well the direction from
  a track's observation ``delta_t`` frames back to each detection agrees with the track's observed
  direction, in [-0.5, 0.5], times the detection score and the ``inertia`` weight.
* :func:`adaptive_appearance` — Deep OC-SORT's appearance term: cosine similarity times the Adaptive
  Weighting ``w_emb + min(gap_row, cap) / 2 + min(gap_col, cap) / 2`` where ``gap`` is the top-1 minus top-2
  similarity within the row (track) or column (detection). Only same-class pairs compete.
* :func:`assign` — maximum-similarity assignment (``scipy.optimize.linear_sum_assignment``) restricted to
  allowed pairs, then the reference's acceptance test on the box similarity.

Complexity: O(T N) array work per call (O(T N D) for the appearance product) plus the O((T + N)^3) worst
case of the assignment (speed: benchmarks/bench_sct.py, docs/benchmarks/sct.md).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from mtmc3d.core.types import BoolArray, FloatArray, IntArray

_FORBIDDEN = 1.0e6     # cost of a disallowed pair: larger than any sum of allowed similarities
_DIR_EPS = 1.0e-6      # added to a displacement norm (as the reference) so a zero displacement gives 0


def _pairwise(tracks: FloatArray, dets: FloatArray) -> tuple[FloatArray, ...]:
    a = tracks[:, None, :]
    b = dets[None, :, :]
    # np.clip(x, 0.0, None) is np.maximum(x, 0.0) (numpy's own definition), without its Python wrapper
    iw = np.maximum(np.minimum(a[..., 2], b[..., 2]) - np.maximum(a[..., 0], b[..., 0]), 0.0)
    ih = np.maximum(np.minimum(a[..., 3], b[..., 3]) - np.maximum(a[..., 1], b[..., 1]), 0.0)
    inter = iw * ih
    area_a = (a[..., 2] - a[..., 0]) * (a[..., 3] - a[..., 1])
    area_b = (b[..., 2] - b[..., 0]) * (b[..., 3] - b[..., 1])
    union = area_a + area_b - inter
    # np.where(union > 0, inter / union, 0.0), dividing only where the union is positive (no warnings to mute)
    iou = np.zeros_like(inter)
    np.divide(inter, union, out=iou, where=union > 0)
    return a, b, inter, iou


def iou(tracks: FloatArray, dets: FloatArray) -> FloatArray:
    """(T, 4) x (N, 4) -> (T, N) intersection over union (0 where the union is empty)."""
    return _pairwise(tracks, dets)[3]


def box_similarity(tracks: FloatArray, dets: FloatArray, kind: str = "iou") -> FloatArray:
    """(T, N) similarity in [0, 1]: ``iou``, or ``(g + 1) / 2`` for ``g`` = GIoU, DIoU or CIoU."""
    if kind == "iou" or tracks.shape[0] == 0 or dets.shape[0] == 0:
        return iou(tracks, dets) if kind == "iou" else np.zeros((tracks.shape[0], dets.shape[0]))
    a, b, inter, io = _pairwise(tracks, dets)
    ex1 = np.minimum(a[..., 0], b[..., 0])
    ey1 = np.minimum(a[..., 1], b[..., 1])
    ex2 = np.maximum(a[..., 2], b[..., 2])
    ey2 = np.maximum(a[..., 3], b[..., 3])
    with np.errstate(invalid="ignore", divide="ignore"):
        if kind == "giou":
            enclose = (ex2 - ex1) * (ey2 - ey1)
            area_a = (a[..., 2] - a[..., 0]) * (a[..., 3] - a[..., 1])
            area_b = (b[..., 2] - b[..., 0]) * (b[..., 3] - b[..., 1])
            union = area_a + area_b - inter
            g = io - np.where(enclose > 0, (enclose - union) / enclose, 0.0)
        else:
            dcx = 0.5 * (a[..., 0] + a[..., 2] - b[..., 0] - b[..., 2])
            dcy = 0.5 * (a[..., 1] + a[..., 3] - b[..., 1] - b[..., 3])
            diag = (ex2 - ex1) ** 2 + (ey2 - ey1) ** 2
            g = io - np.where(diag > 0, (dcx ** 2 + dcy ** 2) / diag, 0.0)
            if kind == "ciou":
                # +1 px on the heights as the reference, so a zero height cannot divide by zero
                wa, ha = a[..., 2] - a[..., 0], a[..., 3] - a[..., 1] + 1.0
                wb, hb = b[..., 2] - b[..., 0], b[..., 3] - b[..., 1] + 1.0
                v = (4.0 / np.pi ** 2) * (np.arctan(wb / hb) - np.arctan(wa / ha)) ** 2
                denom = (1.0 - io) + v
                alpha = np.where(denom > 0, v / denom, 0.0)
                g = g - alpha * v
            elif kind != "diou":
                raise ValueError(f"unknown box similarity {kind!r}")
    return (g + 1.0) * 0.5


def centres(xyxy: FloatArray) -> FloatArray:
    """(N, 4) boxes -> (N, 2) centres ``(cx, cy)``."""
    return 0.5 * (xyxy[:, 0:2] + xyxy[:, 2:4])


def direction(from_xyxy: FloatArray, to_xyxy: FloatArray) -> FloatArray:
    """(N, 4), (N, 4) -> (N, 2) unit direction ``(dy, dx)`` of the centre displacement (0 for no motion).

    The ``(dy, dx)`` order is the OC-SORT reference's ``velocity`` convention."""
    d = centres(to_xyxy) - centres(from_xyxy)
    norm = np.sqrt((d ** 2).sum(axis=1, keepdims=True)) + _DIR_EPS
    return (d / norm)[:, ::-1]


def direction_consistency(prev_obs: FloatArray, prev_valid: BoolArray, velocity: FloatArray,
                          dets: FloatArray, det_score: FloatArray, inertia: float) -> FloatArray:
    """OCM term, (T, N).

    Args:
        prev_obs: (T, 4) each track's observation ``delta_t`` frames back (or its oldest in that window).
        prev_valid: (T,) False for tracks without any observation yet (term is 0).
        velocity: (T, 2) each track's unit direction ``(dy, dx)`` (0 if unknown).
        dets: (N, 4) detection boxes; det_score: (N,) their scores.
        inertia: weight of the term.
    Returns:
        ``inertia * score_j * (pi/2 - angle_ij) / pi`` where ``angle_ij`` is the angle between the track's
        direction and the direction from ``prev_obs_i`` to detection ``j``.
    """
    t, n = prev_obs.shape[0], dets.shape[0]
    if t == 0 or n == 0 or inertia == 0.0:
        return np.zeros((t, n))
    d = centres(dets)[None, :, :] - centres(prev_obs)[:, None, :]          # (T, N, 2) as (dx, dy)
    norm = np.sqrt((d ** 2).sum(axis=2)) + _DIR_EPS
    cos = (velocity[:, 1:2] * d[..., 0] + velocity[:, 0:1] * d[..., 1]) / norm
    angle = np.arccos(np.minimum(np.maximum(cos, -1.0), 1.0))  # np.clip's values, without its Python wrapper
    term = (0.5 * np.pi - angle) / np.pi
    return term * (prev_valid[:, None] * inertia) * det_score[None, :]


def _top_gap(masked: FloatArray, allowed: BoolArray, axis: int, cap: float) -> FloatArray:
    """Per row (axis=1) or column (axis=0): min(top1 - top2, cap) over allowed entries; 0 if < 2 allowed.

    ``masked`` is the similarity with the disallowed entries set to -inf."""
    if masked.shape[axis] < 2:
        return np.zeros(masked.shape[1 - axis])
    count = np.count_nonzero(allowed, axis=axis)
    part = np.sort(masked, axis=axis)  # the two largest values (as np.partition finds them)
    if axis == 1:
        top1, top2 = part[:, -1], part[:, -2]
    else:
        top1, top2 = part[-1], part[-2]
    # np.where(count >= 2, np.minimum(top1 - top2, cap), 0.0), computed only where two are allowed (elsewhere
    # top2 is -inf and the difference would be NaN: no warnings to mute)
    two = count >= 2
    gap = np.zeros(top1.shape)
    np.subtract(top1, top2, out=gap, where=two)
    np.minimum(gap, cap, out=gap, where=two)
    return gap


def adaptive_appearance(track_emb: FloatArray, det_emb: FloatArray, track_has_emb: BoolArray,
                        allowed: BoolArray, w_emb: float, aw_cap: float | None) -> FloatArray:
    """Deep OC-SORT appearance term, (T, N).

    Args:
        track_emb: (T, D) L2-normalised track embeddings (EMA); det_emb: (N, D) L2-normalised.
        track_has_emb: (T,) False for tracks without appearance (their row is 0).
        allowed: (T, N) pairs that may match (same class); others are 0 and do not compete.
        w_emb: base weight; aw_cap: Adaptive Weighting cap (``aw_param``), None = AW off.
    """
    t, n = track_emb.shape[0], det_emb.shape[0]
    if t == 0 or n == 0:
        return np.zeros((t, n))
    sim = (track_emb @ det_emb.T).astype(np.float64)
    ok = allowed & track_has_emb[:, None]
    sim = np.where(ok, sim, 0.0)
    if aw_cap is None:
        return w_emb * sim
    masked = np.where(ok, sim, -np.inf)   # one masked matrix for both directions
    w = w_emb + 0.5 * _top_gap(masked, ok, 1, aw_cap)[:, None] + 0.5 * _top_gap(masked, ok, 0, aw_cap)[None, :]
    return w * sim


def assign(similarity: FloatArray, allowed: BoolArray, gate: FloatArray,
           threshold: float) -> tuple[IntArray, IntArray]:
    """Maximum-total-similarity matching of tracks (rows) to detections (columns).

    Disallowed pairs are never returned. As the references, the assignment is solved on the full
    similarity and a matched pair is then rejected if its ``gate`` value (the box similarity) is below
    ``threshold``. Returns ``(track_rows, det_cols)`` int64 arrays sorted by track row.
    """
    if similarity.size == 0:
        e = np.zeros(0, dtype=np.int64)
        return e, e.copy()
    cost = np.where(allowed, -similarity, _FORBIDDEN)
    r, c = linear_sum_assignment(cost)
    keep = allowed[r, c] & (gate[r, c] >= threshold)
    return r[keep].astype(np.int64), c[keep].astype(np.int64)
