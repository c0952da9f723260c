"""One evaluated sequence as flat arrays: GT rows, predicted rows and their sparse per-frame similarities.

A sequence is what TrackEval calls a sequence of one class: per timestep a set of GT ids, a set of tracker
ids and a (gt x tracker) similarity matrix. We keep it as a struct of arrays instead of per-frame lists:

- ``gt_time (G,)``, ``gt_id (G,)``: timestep and object id of every GT row;
- ``tr_time (T,)``, ``tr_id (T,)``: the same for predicted rows;
- ``pair_gt (P,)``, ``pair_tr (P,)``, ``pair_sim (P,)``: the row indices and similarity of every GT /
  prediction pair *of the same timestep* with a positive similarity. Pairs left out have similarity 0.

Zero similarities never change HOTA, CLEAR or Identity (their thresholds are > 0), so the sparse form is
exact. :func:`build_sequence` enumerates the same-timestep pairs in chunks (O(sum_t G_t T_t) memory-bounded
work, vectorised: no Python loop over frames) and keeps those where a caller-supplied similarity is > 0.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from collections.abc import Sequence as Seq
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mtmc3d.core.errors import SceneFormatError
from mtmc3d.core.types import FloatArray, IntArray

#: Callable computing similarities of aligned row pairs: ``sim(gt_rows (K,), tr_rows (K,)) -> (K,)``.
PairSimilarity = Callable[[IntArray, IntArray], FloatArray]

#: upper bound on same-frame candidate pairs materialised at once by :func:`build_sequence`.
PAIR_CHUNK = 2_000_000


@dataclass(frozen=True, eq=False)
class Sequence:
    """GT and predicted rows of one sequence with their sparse same-timestep similarities (see module doc)."""

    gt_time: IntArray
    gt_id: IntArray
    tr_time: IntArray
    tr_id: IntArray
    pair_gt: IntArray
    pair_tr: IntArray
    pair_sim: FloatArray
    num_timesteps: int

    def __post_init__(self) -> None:
        for name in ("gt_time", "gt_id", "tr_time", "tr_id", "pair_gt", "pair_tr"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=np.int64).reshape(-1))
        object.__setattr__(self, "pair_sim", np.asarray(self.pair_sim, dtype=np.float64).reshape(-1))
        if self.gt_time.shape != self.gt_id.shape or self.tr_time.shape != self.tr_id.shape:
            raise ValueError("Sequence: time and id arrays must have the same length")
        if not (self.pair_gt.shape == self.pair_tr.shape == self.pair_sim.shape):
            raise ValueError("Sequence: pair arrays must have the same length")
        if self.pair_sim.size and not np.all(np.isfinite(self.pair_sim)):
            raise ValueError("Sequence: similarities must be finite")

    @property
    def num_gt(self) -> int:
        return int(self.gt_id.shape[0])

    @property
    def num_tr(self) -> int:
        return int(self.tr_id.shape[0])

    def check_unique_ids(self, what: str = "sequence") -> None:
        """Raise :class:`SceneFormatError` if an id appears twice in one timestep, naming the rows."""
        for side, t, ids in (("ground truth", self.gt_time, self.gt_id), ("prediction", self.tr_time, self.tr_id)):
            rows = duplicate_rows(t, ids)
            if rows.size:
                shown = ", ".join(f"row {r} (frame {t[r]}, id {ids[r]})" for r in rows[:10])
                more = f" and {rows.size - 10} more" if rows.size > 10 else ""
                raise SceneFormatError(f"{what}: {side} has the same id more than once in a frame: {shown}{more}")

    @classmethod
    def from_dense(cls, gt_ids: Seq[npt.ArrayLike], tr_ids: Seq[npt.ArrayLike],
                   similarity: Seq[npt.ArrayLike]) -> Sequence:
        """Build from TrackEval-style per-timestep lists (ids per timestep, (G_t, T_t) similarity matrices)."""
        gt_t, gt_i, tr_t, tr_i, pg, pt, ps = [], [], [], [], [], [], []
        g0 = t0 = 0
        for t, (g, k, s) in enumerate(zip(gt_ids, tr_ids, similarity, strict=True)):
            g = np.asarray(g, dtype=np.int64).reshape(-1)
            k = np.asarray(k, dtype=np.int64).reshape(-1)
            s = np.asarray(s, dtype=np.float64).reshape(g.size, k.size)
            gt_t.append(np.full(g.size, t))
            gt_i.append(g)
            tr_t.append(np.full(k.size, t))
            tr_i.append(k)
            r, c = np.nonzero(s > 0)
            pg.append(r + g0)
            pt.append(c + t0)
            ps.append(s[r, c])
            g0 += g.size
            t0 += k.size
        cat = (lambda xs, dt: np.concatenate(xs).astype(dt) if xs else np.zeros(0, dt))  # noqa: E731
        return cls(cat(gt_t, np.int64), cat(gt_i, np.int64), cat(tr_t, np.int64), cat(tr_i, np.int64),
                   cat(pg, np.int64), cat(pt, np.int64), cat(ps, np.float64), len(gt_ids))


def duplicate_rows(time: IntArray, ids: IntArray) -> IntArray:
    """Sorted row indices whose (time, id) occurs more than once."""
    if time.size == 0:
        return np.zeros(0, dtype=np.int64)
    order = np.lexsort((ids, time))
    t, i = time[order], ids[order]
    same = (t[1:] == t[:-1]) & (i[1:] == i[:-1])
    dup = np.zeros(time.size, dtype=bool)
    dup[1:] |= same
    dup[:-1] |= same
    return np.sort(order[dup])


def same_time_pairs(gt_time: IntArray, tr_time: IntArray, chunk: int = PAIR_CHUNK):
    """Yield ``(gt_rows, tr_rows)`` chunks enumerating every pair of rows sharing a timestep.

    Vectorised: rows are grouped by timestep once (argsort), and each chunk of timesteps is expanded with
    ``np.repeat``; at most about ``chunk`` pairs are materialised at a time (one timestep never splits).
    """
    if gt_time.size == 0 or tr_time.size == 0:
        return
    go = np.argsort(gt_time, kind="stable")
    to = np.argsort(tr_time, kind="stable")
    gtimes, gstart, gcount = np.unique(gt_time[go], return_index=True, return_counts=True)
    ttimes, tstart, tcount = np.unique(tr_time[to], return_index=True, return_counts=True)
    common, gi, ti = np.intersect1d(gtimes, ttimes, assume_unique=True, return_indices=True)
    if common.size == 0:
        return
    gs, gc, ts, tc = gstart[gi], gcount[gi], tstart[ti], tcount[ti]
    npairs = gc * tc
    bounds = np.cumsum(npairs)
    lo = 0
    while lo < common.size:
        base = bounds[lo - 1] if lo else 0
        hi = int(np.searchsorted(bounds, base + chunk, side="right"))
        hi = max(hi, lo + 1)
        sl = slice(lo, hi)
        n = npairs[sl]
        total = int(n.sum())
        k = np.arange(total) - np.repeat(np.cumsum(n) - n, n)
        tcr = np.repeat(tc[sl], n)
        gr = go[np.repeat(gs[sl], n) + k // tcr]
        tr = to[np.repeat(ts[sl], n) + k % tcr]
        yield gr, tr
        lo = hi


def near_pairs(gt_time: IntArray, gt_xy: FloatArray, tr_time: IntArray, tr_xy: FloatArray, reach: float,
               chunk: int = PAIR_CHUNK) -> Iterator[tuple[IntArray, IntArray]]:
    """Yield ``(gt_rows, tr_rows)`` chunks: same-timestep pairs in neighbouring cells of a ground grid.

    Every same-timestep pair whose ground distance is <= ``reach`` (metres) is yielded exactly once (others
    may be too): rows are binned into square cells of side ``reach`` keyed by (timestep, cell), and each GT
    row is joined with the predictions of its 3 x 3 cell neighbourhood by binary search in the sorted keys.
    Falls back to :func:`same_time_pairs` when the grid would be degenerate (huge extent / tiny reach).
    """
    if gt_time.size == 0 or tr_time.size == 0:
        return
    lo = np.minimum(gt_xy.min(axis=0), tr_xy.min(axis=0))
    hi = np.maximum(gt_xy.max(axis=0), tr_xy.max(axis=0))
    cell = float(reach) * (1 + 1e-9) + 1e-12
    span = np.floor((hi - lo) / cell) + 3  # +1 border on each side for the offsets
    t_max = int(max(gt_time.max(), tr_time.max())) + 1
    if not np.all(np.isfinite(span)) or float(span[0]) * float(span[1]) * t_max > 2.0**62:
        yield from same_time_pairs(gt_time, tr_time, chunk)
        return
    ncell = span.astype(np.int64)
    gc = np.floor((gt_xy - lo) / cell).astype(np.int64) + 1
    tc = np.floor((tr_xy - lo) / cell).astype(np.int64) + 1
    tkey = (tr_time * ncell[0] + tc[:, 0]) * ncell[1] + tc[:, 1]
    order = np.argsort(tkey, kind="stable")
    skey = tkey[order]
    rows = np.arange(gt_time.size)
    step = max(1, chunk // 9)
    for start in range(0, gt_time.size, step):
        r = rows[start:start + step]
        parts_g, parts_t = [], []
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                key = (gt_time[r] * ncell[0] + gc[r, 0] + dx) * ncell[1] + gc[r, 1] + dy
                a = np.searchsorted(skey, key, side="left")
                n = np.searchsorted(skey, key, side="right") - a
                total = int(n.sum())
                if total == 0:
                    continue
                k = np.arange(total) - np.repeat(np.cumsum(n) - n, n)
                parts_g.append(np.repeat(r, n))
                parts_t.append(order[np.repeat(a, n) + k])
        if parts_g:
            yield np.concatenate(parts_g), np.concatenate(parts_t)


def build_sequence(gt_time: npt.ArrayLike, gt_id: npt.ArrayLike, tr_time: npt.ArrayLike, tr_id: npt.ArrayLike,
                   similarity: PairSimilarity, num_timesteps: int | None = None, chunk: int = PAIR_CHUNK,
                   pairs: Iterable[tuple[IntArray, IntArray]] | None = None) -> Sequence:
    """Build a :class:`Sequence` by evaluating ``similarity`` on candidate same-timestep pairs (in chunks).

    ``similarity(gt_rows, tr_rows)`` receives aligned row-index arrays and returns their similarities in
    [0, 1]; it may screen cheaply before computing an exact value. Pairs with similarity <= 0 are dropped.
    ``pairs`` (chunks of aligned row indices, e.g. :func:`near_pairs`) must contain every same-timestep pair
    with a positive similarity, each once; by default every same-timestep pair is tried.
    """
    gt_time = np.asarray(gt_time, dtype=np.int64).reshape(-1)
    tr_time = np.asarray(tr_time, dtype=np.int64).reshape(-1)
    pg, pt, ps = [], [], []
    for gr, tr in (same_time_pairs(gt_time, tr_time, chunk) if pairs is None else pairs):
        s = np.asarray(similarity(gr, tr), dtype=np.float64)
        keep = s > 0
        pg.append(gr[keep])
        pt.append(tr[keep])
        ps.append(s[keep])
    if num_timesteps is None:
        last = max(int(gt_time.max(initial=-1)), int(tr_time.max(initial=-1)))
        num_timesteps = last + 1
    if pg:
        pair_gt, pair_tr, pair_sim = np.concatenate(pg), np.concatenate(pt), np.concatenate(ps)
        order = np.lexsort((pair_tr, pair_gt))
        pair_gt, pair_tr, pair_sim = pair_gt[order], pair_tr[order], pair_sim[order]
    else:
        pair_gt = pair_tr = np.zeros(0, dtype=np.int64)
        pair_sim = np.zeros(0)
    return Sequence(gt_time, np.asarray(gt_id, dtype=np.int64).reshape(-1), tr_time,
                    np.asarray(tr_id, dtype=np.int64).reshape(-1), pair_gt, pair_tr, pair_sim, num_timesteps)
