"""Resolving tracks that follow one object at the same time: ids that alternate frame by frame, duplicates.

The online association can hand one object's box to track A on one frame and to track B on the next (both
tracks alive, each covering the object on alternate frames), or report the object twice. Relinking never joins
tracks that share frames, so this step works on rows:

1. **paths** -- every track's centre robustly smoothed (:func:`~mtmc3d.refine.smooth.robust_cv_smooth`) over
   its observed rows; per class the spread of the observed centres around their own smoothed path (a high
   quantile of the residuals) and the median of the tracks' smaller footprint side.
2. **distance bound** per class -- ``min(SPREAD_FACTOR * spread, 0.5 * footprint)``: a row within the spread
   of a track's own scatter from its path belongs to that path, and two distinct objects of the class cannot
   have centres closer than their smaller footprint side (rigid boxes do not overlap), so a row within half of
   it is nearer to this object than to any other one of the class.
3. **claims** -- for every pair (A, B) of one class whose frame spans overlap, B's observed rows on frames
   where A has no observed row but one within ``window`` frames (A's path there is interpolated over a short
   gap, not extrapolated) that lie within the bound of A's path: B's box on those frames is A's object.
   B's observed rows on frames where A has an observed row within the bound of both A's path and A's row are
   duplicates of A. Per unordered pair only one direction is kept: into the track with more observed rows
   (the one that holds the object longer), so two tracks that alternate on one object end up as one id
   there; a row claimed by several tracks goes to the nearest path.
4. the claimed rows move to A (replacing a coasted row of A on that frame), duplicates are dropped; the
   result is a :class:`Reassignment` that :func:`fetch` applies when a track is read, so the later steps
   (noise, relinking, smoothing, filling) see the cleaned tracks.

Cost: O(n) per track for the paths, O(P * (n_A + n_B)) for P pairs of overlapping tracks of one class
(pre-filtered by their paths' bounding boxes); memory O(T) summaries plus the moved rows' frames, the paths
read back one pair at a time (a small cache of the latest tracks).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from mtmc3d.core.histograms import quantile_edge
from mtmc3d.core.types import NUM_CLASSES, FloatArray, IntArray
from mtmc3d.refine.store import Track

SPREAD_QUANTILE = 0.9   # the spread of a class's centres around their own smoothed paths: this residual quantile
SPREAD_FACTOR = 2.0     # ... times this factor (at most half the class's footprint) is the distance bound
RES_BIN = 0.005         # metres per bin of the residual histograms
RES_BINS = 2000         # up to 10 m


DROP = -1  # destination of a row removed as a duplicate


@dataclass
class Reassignment:
    """Rows relabelled between tracks: ``moved[src]`` = (frames (k,), destination ids (k,)) of the rows of
    track ``src`` (as the submission has them) that belong to another track (:data:`DROP`: removed as a
    duplicate); ``into[dst]`` = the tracks giving ``dst`` rows. Later moves of a row override earlier ones, so
    steps compose (a row merged into A, then A cut in two, ends in the second piece)."""

    moved: dict[int, tuple[IntArray, IntArray]] = field(default_factory=dict)
    into: dict[int, set[int]] = field(default_factory=dict)
    kind: dict[str, int] = field(default_factory=dict)

    def move(self, src: int, frames: IntArray, dst: IntArray | int, kind: str) -> None:
        """Relabel the rows of ``src`` at ``frames`` to ``dst`` (counted under ``kind``)."""
        frames = np.asarray(frames, dtype=np.int64)
        if frames.size == 0:
            return
        dst_a = np.broadcast_to(np.asarray(dst, dtype=np.int64), frames.shape)
        self.kind[kind] = self.kind.get(kind, 0) + int(frames.size)
        if src in self.moved:
            f0, d0 = self.moved[src]
            for d in np.unique(d0).tolist():
                self.into.get(int(d), set()).discard(src)
            frames, dst_a = np.concatenate([frames, f0]), np.concatenate([dst_a, d0])  # new first: they win
        fr, first = np.unique(frames, return_index=True)
        self.moved[src] = (fr, dst_a[first].copy())
        for d in np.unique(self.moved[src][1]).tolist():
            if d not in (DROP, src):
                self.into.setdefault(int(d), set()).add(src)

    def count(self, kind: str) -> int:
        return self.kind.get(kind, 0)

    def __bool__(self) -> bool:
        return bool(self.moved)


def _rank(t: Track) -> FloatArray:
    """Per row, a key preferring observed rows, then more views, then higher score (larger is better)."""
    return t.observed.astype(np.float64) * 1e6 + t.views * 10.0 + t.score


def fetch(read: Callable[[int], Track], ids: Iterable[int], re: Reassignment | None, class_id: int,
          origin: bool = False) -> Track | tuple[Track, IntArray]:
    """The rows of tracks ``ids`` as one track with ``re`` applied (rows moved away removed, rows moved in
    added); where two rows share a frame the better-evidenced one (:func:`_rank`) stays. With ``origin`` also
    the (n,) id of the submission track each row comes from."""
    ids = [int(i) for i in ids]
    parts: list[Track] = []
    src_of: list[int] = []
    for i in ids:
        srcs = sorted({i} | (re.into.get(i, set()) if re is not None else set()))
        for src in srcs:
            s = read(src)
            if re is not None and src in re.moved:
                f, dst = re.moved[src]
                pos = np.searchsorted(f, s.frame)
                hit = pos < f.size
                hit[hit] = f[pos[hit]] == s.frame[hit]
                to = np.full(len(s), src, dtype=np.int64)
                to[hit] = dst[pos[hit]]
                s = s.select(to == i)
            elif src != i:
                continue
            if len(s):
                parts.append(s)
                src_of.append(src)
    if not parts:
        t = read(ids[0])
        t = Track(ids[0], class_id, *(getattr(t, k)[:0] for k in _FIELDS))
        return (t, np.zeros(0, np.int64)) if origin else t
    cat = {k: np.concatenate([getattr(p, k) for p in parts]) for k in _FIELDS}
    org = np.concatenate([np.full(len(p), o, dtype=np.int64) for p, o in zip(parts, src_of, strict=True)])
    rank = np.concatenate([_rank(p) for p in parts])
    order = np.lexsort((-rank, cat["frame"]))
    f = cat["frame"][order]
    first = np.ones(f.size, dtype=bool)
    first[1:] = f[1:] != f[:-1]
    keep = order[first]
    t = Track(ids[0], class_id, *(cat[k][keep] for k in _FIELDS))
    return (t, org[keep]) if origin else t


_FIELDS = ("frame", "centre", "size", "yaw", "observed", "views", "cameras", "score")


@dataclass
class PathStats:
    """Per class, a histogram of the residuals of observed centres around their track's smoothed path and the
    tracks' smaller footprint sides; per track the bounding box of its path and its frame span."""

    res_hist: npt.NDArray[np.int64] = field(default_factory=lambda: np.zeros((NUM_CLASSES, RES_BINS), np.int64))
    sides: list[list[float]] = field(default_factory=lambda: [[] for _ in range(NUM_CLASSES)])

    def add(self, cls: int, residual: FloatArray, size: FloatArray) -> None:
        k = np.minimum((residual / RES_BIN).astype(np.int64), RES_BINS - 1)
        np.add.at(self.res_hist[cls], k, 1)
        if size.size:
            self.sides[cls].append(float(np.median(np.min(size[:, :2], axis=1))))

    def bounds(self) -> FloatArray:
        """(C,) the distance bound per class (module docstring); 0 where a class has no rows."""
        out = np.zeros(NUM_CLASSES)
        for c in range(NUM_CLASSES):
            if self.res_hist[c].sum() == 0 or not self.sides[c]:
                continue
            spread = quantile_edge(self.res_hist[c], SPREAD_QUANTILE, RES_BIN)
            out[c] = min(SPREAD_FACTOR * spread, 0.5 * float(np.median(self.sides[c])))
        return out


class _Cache:
    """The latest ``size`` tracks read (paths and rows), least recently used dropped first."""

    def __init__(self, read: Callable[[int], tuple[Track, IntArray, FloatArray]], size: int = 256):
        self.read, self.size = read, size
        self._d: OrderedDict[int, tuple[Track, IntArray, FloatArray]] = OrderedDict()

    def __call__(self, i: int) -> tuple[Track, IntArray, FloatArray]:
        if i in self._d:
            self._d.move_to_end(i)
            return self._d[i]
        v = self.read(i)
        self._d[i] = v
        if len(self._d) > self.size:
            self._d.popitem(last=False)
        return v


def overlapping_pairs(cls: IntArray, first: IntArray, last: IntArray, lo: FloatArray, hi: FloatArray,
                      bound: FloatArray, window: int) -> tuple[IntArray, IntArray]:
    """Unordered pairs (a < b) of one class whose spans (widened by ``window``) overlap and whose paths'
    bounding boxes ``lo`` / ``hi`` (T, 2), widened by the class's bound, intersect."""
    order = np.argsort(first, kind="stable")
    out_a, out_b = [], []
    # sweep by start frame: each track against the later-starting ones that start before it ends (+ window)
    starts = first[order]
    ends = np.searchsorted(starts, last[order] + window, side="right")
    for k in range(order.size):
        cand = order[k + 1:ends[k]]
        if cand.size == 0:
            continue
        a = order[k]
        b = cand[(cls[cand] == cls[a]) & (last[cand] + window >= first[a])]
        w = bound[cls[a]]
        b = b[np.all((lo[b] <= hi[a] + w) & (hi[b] >= lo[a] - w), axis=1)]
        out_a.append(np.full(b.size, a))
        out_b.append(b)
    if not out_a:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    a, b = np.concatenate(out_a).astype(np.int64), np.concatenate(out_b).astype(np.int64)
    return np.minimum(a, b), np.maximum(a, b)


def _claims(a: tuple[Track, IntArray, FloatArray], b: tuple[Track, IntArray, FloatArray], bound: float,
            window: int) -> tuple[IntArray, FloatArray, IntArray]:
    """B's observed rows claimed by A: ``(frames moved, their distances, frames that duplicate A)``."""
    ta, fa, pa = a
    tb = b[0]
    obs = ta.frame[ta.observed]
    empty = (np.zeros(0, np.int64), np.zeros(0), np.zeros(0, np.int64))
    if obs.size == 0 or fa.size == 0:
        return empty
    sel = tb.observed & (tb.frame >= fa[0]) & (tb.frame <= fa[-1])
    if not sel.any():
        return empty
    f = tb.frame[sel]
    xy = tb.centre[sel, :2]
    d = np.linalg.norm(xy - pa[f - fa[0]], axis=1)
    k = np.searchsorted(obs, f)
    nxt = obs[np.minimum(k, obs.size - 1)]
    prv = obs[np.maximum(k - 1, 0)]
    has = nxt == f
    near = np.minimum(np.abs(nxt - f), np.abs(f - prv)) <= window
    move = ~has & near & (d <= bound)
    dup = np.zeros_like(move)
    if has.any():
        rows = np.searchsorted(ta.frame, f[has])
        da = np.linalg.norm(xy[has] - ta.centre[rows, :2], axis=1)
        dup[has] = (d[has] <= bound) & (da <= bound)
    return f[move], d[move], f[dup]


def reassign(read: Callable[[int], tuple[Track, IntArray, FloatArray]], ids: IntArray, cls: IntArray,
             first: IntArray, last: IntArray, lo: FloatArray, hi: FloatArray, rows: IntArray, bound: FloatArray,
             window: int) -> Reassignment:
    """The :class:`Reassignment` of the module docstring over T tracks (``ids``, ``cls``, spans, path bounding
    boxes, row counts); ``read(object_id)`` gives ``(track, path frames (m,), path xy (m, 2))``."""
    a_idx, b_idx = overlapping_pairs(cls, first, last, lo, hi, bound, window)
    cache = _Cache(read)
    # per source track: frame -> (distance, destination)
    best: dict[int, dict[int, tuple[float, int]]] = {}
    dups: dict[int, set[int]] = {}
    for ia, ib in zip(a_idx.tolist(), b_idx.tolist(), strict=True):
        w = float(bound[cls[ia]])
        if w <= 0:
            continue
        A, B = cache(int(ids[ia])), cache(int(ids[ib]))
        ab = _claims(A, B, w, window)   # B's rows to A
        ba = _claims(B, A, w, window)   # A's rows to B
        n_ab, n_ba = ab[0].size + ab[2].size, ba[0].size + ba[2].size
        if n_ab == 0 and n_ba == 0:
            continue
        if rows[ia] > rows[ib] or (rows[ia] == rows[ib] and n_ab >= n_ba):
            dst, src, (f, d, dup) = int(ids[ia]), int(ids[ib]), ab
        else:
            dst, src, (f, d, dup) = int(ids[ib]), int(ids[ia]), ba
        book = best.setdefault(src, {})
        for ff, dd in zip(f.tolist(), d.tolist(), strict=True):
            if ff not in book or dd < book[ff][0]:
                book[ff] = (dd, dst)
        if dup.size:
            dups.setdefault(src, set()).update(dup.tolist())
    re = Reassignment()
    for src, book in sorted(best.items()):
        if book:
            fr = np.fromiter(sorted(book), dtype=np.int64, count=len(book))
            re.move(src, fr, np.asarray([book[int(x)][1] for x in fr.tolist()], dtype=np.int64), "merged")
    for src, st in sorted(dups.items()):
        fr = np.asarray(sorted(st), dtype=np.int64)
        if src in re.moved:
            fr = np.setdiff1d(fr, re.moved[src][0])
        re.move(src, fr, DROP, "duplicates")
    return re
