"""Similarities of aligned row pairs (pair k = GT row k with prediction row k), screened before exact work.

These are the callables :func:`mtmc3d.eval.sequence.build_sequence` evaluates on every same-frame pair:
the 3D IoU rejects pairs whose bounding circles or z intervals do not overlap before clipping polygons
(in a warehouse frame most pairs are far apart), so the exact clipping runs on a few percent of the pairs.
"""

from __future__ import annotations

import numpy as np

from mtmc3d.core.types import FloatArray
from mtmc3d.geometry.boxes import iou_2d_xyxy, pair_intersection_volume


def iou_3d_pairs(ca: FloatArray, sa: FloatArray, ya: FloatArray, cb: FloatArray, sb: FloatArray,
                 yb: FloatArray) -> FloatArray:
    """(K,) exact rotated 3D IoU of K aligned pairs; centres (K, 3), sizes (K, 3) w/l/h, yaw (K,)."""
    out = np.zeros(ca.shape[0])
    dz = np.minimum(ca[:, 2] + sa[:, 2] / 2, cb[:, 2] + sb[:, 2] / 2) - np.maximum(ca[:, 2] - sa[:, 2] / 2,
                                                                                 cb[:, 2] - sb[:, 2] / 2)
    reach = 0.5 * (np.hypot(sa[:, 0], sa[:, 1]) + np.hypot(sb[:, 0], sb[:, 1]))
    d2 = (ca[:, 0] - cb[:, 0]) ** 2 + (ca[:, 1] - cb[:, 1]) ** 2
    cand = np.flatnonzero((dz > 0) & (d2 <= reach * reach))
    if cand.size:
        inter = pair_intersection_volume(ca[cand], sa[cand], ya[cand], cb[cand], sb[cand], yb[cand])
        union = np.prod(sa[cand], axis=1) + np.prod(sb[cand], axis=1) - inter
        ok = union > np.finfo(np.float64).eps
        out[cand[ok]] = np.clip(inter[ok] / union[ok], 0.0, 1.0)
    return out


def location_pairs(ca: FloatArray, cb: FloatArray, zero_distance: float = 2.0, dims: int = 3) -> FloatArray:
    """(K,) ``max(0, 1 - d / zero_distance)`` with d the Euclidean distance of the first ``dims`` coordinates."""
    d = np.sqrt(((ca[:, :dims] - cb[:, :dims]) ** 2).sum(axis=1))
    return np.maximum(0.0, 1.0 - d / zero_distance)


def iou_2d_pairs(a: FloatArray, b: FloatArray) -> FloatArray:
    """(K,) IoU of K aligned axis-aligned boxes ``[x1, y1, x2, y2]`` (TrackEval's eps conventions)."""
    if a.shape[0] == 0:
        return np.zeros(0)
    eps = np.finfo(np.float64).eps
    inter = (np.maximum(np.minimum(a[:, 2], b[:, 2]) - np.maximum(a[:, 0], b[:, 0]), 0.0)
             * np.maximum(np.minimum(a[:, 3], b[:, 3]) - np.maximum(a[:, 1], b[:, 1]), 0.0))
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    union = area_a + area_b - inter
    bad = (area_a <= eps) | (area_b <= eps) | (union <= eps)
    inter = np.where(bad, 0.0, inter)
    union = np.where(union <= eps, 1.0, union)
    return inter / union


__all__ = ["iou_2d_pairs", "iou_2d_xyxy", "iou_3d_pairs", "location_pairs"]
