"""Relinking tracklets of one class across gaps, from per-track summaries learned on the output itself.

Candidates: every ordered pair (a, b) of tracks of one class with ``first[b] > last[a]`` and a gap of at most
``max_gap`` frames (so two tracklets that share a frame are never joined, and neither are the members of a
chain: each link goes forward in time). A pair is feasible when

* **kinematics** -- the distance between a's end and b's start is at most ``speed[class] * gap / fps +
  slack`` (``speed`` a high quantile of the class's smoothed speeds in the output), and b's start is closer
  to a's end extrapolated with a's end velocity than that bound too;
* **appearance** (when the run saved embeddings) -- the cosine distance between a's latest and b's first
  appearance is below a threshold learned from the output: a low quantile of the distances between
  tracklets of one class that share frames (certainly two objects);
* **zones** -- when a ends at an exit zone and b starts at an entry zone (both near the outermost starts /
  ends of the scene's tracks, :func:`border_points`) the object may have left and another one come in: the
  pair needs appearance evidence.

Feasible pairs are linked greedily by increasing cost (the normalised kinematic distance plus the
normalised appearance distance; links between pieces of one online track that :mod:`mtmc3d.refine` cut go
first), each track getting at most one successor and one predecessor; chains are
then read off the links. Cost: O(T log T) to sort, O(P log P) for the P candidate pairs (P <= T * the tracks
starting within ``max_gap`` of a track's end), O(D) per pair for D-dimensional appearance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mtmc3d.core.types import FloatArray, IntArray

PRIOR_BONUS = 10.0  # subtracted from the cost of a link between two pieces of one online track (costs are <= 3)


@dataclass(frozen=True, eq=False)
class TrackSummaries:
    """Per-track summaries (T rows): ``first`` / ``last`` frame, ``start_xy`` / ``end_xy`` (T, 2) metres and
    ``start_v`` / ``end_v`` (T, 2) m/s of the smoothed state there, ``observed`` frames; ``head`` / ``tail``
    (T, D) unit appearance vectors (D = 0 without appearance; a row of zeros = unknown)."""

    object_id: IntArray
    class_id: IntArray
    first: IntArray
    last: IntArray
    observed: IntArray
    start_xy: FloatArray
    end_xy: FloatArray
    start_v: FloatArray
    end_v: FloatArray
    head: FloatArray
    tail: FloatArray

    def __len__(self) -> int:
        return int(self.object_id.shape[0])


def border_points(xy: FloatArray, radius: float, points: FloatArray) -> npt.NDArray[np.bool_]:
    """(K,) whether each of ``points`` (K, 2) lies within ``radius`` metres of the boundary of the convex hull
    of ``xy`` (N, 2) (the floor area the scene's tracks cover) or outside it."""
    from scipy.spatial import ConvexHull, QhullError

    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(xy) < 3 or pts.size == 0:
        return np.ones(pts.shape[0], dtype=bool)
    try:
        hull = ConvexHull(xy)
    except QhullError:  # collinear points: everything is at the border
        return np.ones(pts.shape[0], dtype=bool)
    # hull.equations: n . x + d <= 0 inside; the distance to the boundary is min over facets of -(n . x + d)
    dist = -(pts @ hull.equations[:, :2].T + hull.equations[:, 2])
    return dist.min(axis=1) <= radius


def appearance_threshold(s: TrackSummaries, quantile: float) -> float:
    """The ``quantile`` of the appearance distances between tracks of one class that share frames (nan when
    there are no such pairs or no appearance)."""
    if s.head.shape[1] == 0:
        return float("nan")
    a, b = np.triu_indices(len(s), 1)
    share = (s.class_id[a] == s.class_id[b]) & (s.first[a] <= s.last[b]) & (s.first[b] <= s.last[a])
    known = (np.abs(s.tail).sum(1) > 0)
    share &= known[a] & known[b]
    if not share.any():
        return float("nan")
    a, b = a[share], b[share]
    mean = s.head + s.tail
    mean /= np.maximum(np.linalg.norm(mean, axis=1, keepdims=True), 1e-12)
    d = 1.0 - np.einsum("ij,ij->i", mean[a], mean[b])
    return float(np.quantile(d, quantile))


def candidate_pairs(s: TrackSummaries, max_gap: int) -> tuple[IntArray, IntArray]:
    """Index pairs (a, b): same class, ``0 < first[b] - last[a] <= max_gap``."""
    order = np.lexsort((s.first, s.class_id))
    key_c, key_f = s.class_id[order], s.first[order]
    # per a: the sorted range of b of its class starting in (last[a], last[a] + max_gap]
    big = np.int64(1) << 40
    keys = key_c * big + key_f
    lo = np.searchsorted(keys, s.class_id * big + s.last, side="right")
    hi = np.searchsorted(keys, s.class_id * big + s.last + max_gap, side="right")
    n = np.maximum(hi - lo, 0)
    a = np.repeat(np.arange(len(s)), n)
    starts = np.repeat(lo - np.concatenate([[0], np.cumsum(n)[:-1]]), n)
    b = order[np.arange(a.size) + starts]
    return a.astype(np.int64), b.astype(np.int64)


def relink(s: TrackSummaries, *, fps: float, speed: FloatArray, slack: float, max_gap: int,
           app_threshold: float, at_exit: npt.NDArray[np.bool_], at_entry: npt.NDArray[np.bool_],
           origin: IntArray | None = None,
           cut_ends: tuple[npt.NDArray[np.bool_], npt.NDArray[np.bool_]] | None = None) -> IntArray:
    """(T,) successor of each track (index, -1 = none); see the module docstring. ``speed`` (C,) m/s per
    class; ``at_exit`` / ``at_entry`` (T,) whether a track's end / start lies at a border zone; ``origin``
    (T,) the online track each one is a piece of (a feasible link between two pieces of one online track goes
    before every other link: the online association, which saw every frame, joined them)."""
    succ = np.full(len(s), -1, dtype=np.int64)
    if len(s) < 2:
        return succ
    a, b = candidate_pairs(s, max_gap)
    if a.size == 0:
        return succ
    gap_s = (s.first[b] - s.last[a]) / fps
    bound = speed[s.class_id[a]] * gap_s + slack
    d = np.linalg.norm(s.start_xy[b] - s.end_xy[a], axis=1)
    v = s.end_v[a]
    sp = np.linalg.norm(v, axis=1, keepdims=True)
    v = v * np.minimum(1.0, speed[s.class_id[a]][:, None] / np.maximum(sp, 1e-9))
    pred = np.linalg.norm(s.start_xy[b] - (s.end_xy[a] + v * gap_s[:, None]), axis=1)
    kin = np.minimum(d, pred) / bound
    ok = (d <= bound) & (kin <= 1.0)
    has_app = np.isfinite(app_threshold) and s.head.shape[1] > 0
    cost = kin.copy()
    if has_app:
        ka = np.abs(s.tail[a]).sum(1) > 0
        kb = np.abs(s.head[b]).sum(1) > 0
        known = ka & kb
        dist = 1.0 - np.einsum("ij,ij->i", s.tail[a], s.head[b])
        ok &= ~known | (dist <= app_threshold)
        cost += np.where(known, dist / max(app_threshold, 1e-6), 1.0)
        border = at_exit[a] & at_entry[b]
        ok &= ~border | known
    else:
        ok &= ~(at_exit[a] & at_entry[b])
    if origin is not None:
        same = origin[a] == origin[b]
        cost -= PRIOR_BONUS * same
        if cut_ends is not None:  # a cut end links only to the other side of its own cut
            ok &= same | ~(cut_ends[0][a] | cut_ends[1][b])
    a, b, cost = a[ok], b[ok], cost[ok]
    order = np.lexsort((b, a, cost))
    has_pred = np.zeros(len(s), dtype=bool)
    for i in order.tolist():  # greedy over the feasible pairs (P of them, not frames or points)
        ai, bi = int(a[i]), int(b[i])
        if succ[ai] < 0 and not has_pred[bi]:
            succ[ai] = bi
            has_pred[bi] = True
    return succ


def chains(succ: IntArray) -> list[IntArray]:
    """The chains of track indices the successor links form (each from a track without predecessor), ordered
    by their first track index."""
    has_pred = np.zeros(succ.size, dtype=bool)
    has_pred[succ[succ >= 0]] = True
    out = []
    for start in np.flatnonzero(~has_pred).tolist():
        c = [start]
        while succ[c[-1]] >= 0:
            c.append(int(succ[c[-1]]))
        out.append(np.asarray(c, dtype=np.int64))
    return out
