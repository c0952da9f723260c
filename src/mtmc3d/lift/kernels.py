"""Compiled kernels of the lift stage (optional: numba, ``pip install mtmc3d[fast]``): the DBSCAN of the
voxel clouds, the footprint yaw of still objects and the depth segmenter.

:func:`dbscan_voxels` is the weighted DBSCAN of many objects' voxel clouds in one call, the same partition as
the numpy path of :func:`mtmc3d.lift.boxfit.select_clusters` (k-d tree pairs + vectorised union-find): a
voxel is core when the summed weight of its ``eps``-neighbourhood (itself included, distance <= eps)
reaches ``min_samples``; core voxels within ``eps`` of each other share a component, numbered by its
lowest voxel index; a non-core voxel with a core neighbour joins the component of its lowest-index core
neighbour; the others are noise (-1).

Neighbours come from a dense grid of cells of side ``eps`` per object over the bulk of its cloud (1st..99th
percentile per axis, by selection; points outside are clamped into the border cells, which keeps every pair within
``eps`` at most one cell apart); the voxels are counting-sorted by cell, so the 3 x 3 x 3 cells around a
voxel are 9 contiguous index ranges; the cell side doubles only while the grid would exceed
``max(4096, 32 n)`` cells (a tiny ``eps``). Cost O(n log n + cells + candidates), about 3.5x more
candidates than eps-pairs, all in compiled loops. The kernel releases the GIL (``nogil``), so the
Lifter runs two halves of the objects on two threads. Densities are summed in a different order than the
numpy path; with integer pixel weights (cameras at the reference resolution) the sums are exact and both
paths give the same bits, otherwise a voxel whose density is within rounding of ``min_samples`` may differ.

:func:`footprint_yaws` is :func:`mtmc3d.lift.footprint.footprint_yaw` of many clouds in one call, bit for
bit: the same rotations, the percentile rectangle's order statistics (the values ``np.partition`` gives) from
two heaps per axis, of the few smallest and the few largest projections, which start each angle from the
previous angle's points (a pass over the points then replaces few), ``np.percentile``'s interpolation, and
the mean distance summed in numpy's pairwise order (:func:`_pairwise_sum`); the angles' cosines and sines come
from numpy. O(objects x angles x points), against the numpy path's partition of a (2 angles, points) array.

:func:`box_quantiles` measures the extents of many clusters at their yaws (``boxfit.box_quantiles_many``):
given each cluster's sort along its local X and Y (numpy's), the stable order where values tie, the weighted
quantiles' interpolation and the weights' running sum continued over the clusters as the numpy path's one
``np.cumsum``; bit for bit that path. O(points) after the sorts. :func:`box_quantiles_exact` gives the same
bits without the sorts where the weights are non-negative integers (their running sums are then exact in any
order): a weighted quickselect on (value, index) keys within each cluster's sampled tails. O(points).

:func:`voxelize` and :func:`gather_clusters` are ``boxfit.select_clusters``' voxels (numbered in the
lexicographic (object, voxel key) order of its ``np.unique``, from a hash table of each object's keys and a
sort of its distinct ones; weights and weighted positions summed in point order as ``np.bincount``) and the
points of the chosen clusters with their sums, bit for bit the numpy path; O(points + voxels log voxels).

:func:`segment_boxes` runs the depth segmenter's two passes (``DepthSegmenter._masks``: per box the
foreground depth mode of its histogram grid, then near to far the masks, each dropping the pixels claimed by
nearer overlapping boxes) for all boxes of a camera in one call, bit for bit the numpy path's masks (the
bins in the depth's dtype, the modes and windows in float64, as numpy does); O(sum of samples + claims).
It is used when the mask and histogram grids agree (the default budgets) and the depth is float32/64.

Speed: ``benchmarks/bench_scale.py kernels``, docs/benchmarks/scale.md.
"""

from __future__ import annotations

import functools
import importlib.util
import logging
from typing import Any

import numpy as np
import numpy.typing as npt

from mtmc3d.lift.footprint import MIN_ASPECT

#: numba is optional (``pip install mtmc3d[fast]``); it is imported on the first kernel call, not here (its
#: import takes ~0.4 s and ~70 MiB of shared libraries).
HAVE_NUMBA = importlib.util.find_spec("numba") is not None

log = logging.getLogger(__name__)


def usable(mode: str) -> bool:
    """Whether the compiled kernels run for ``lift.kernels = mode`` ('auto', 'numba', 'numpy'). The first call
    imports numba and compiles (or loads) the kernels; with 'auto' a numba that fails to import or compile
    (e.g. one older than the installed numpy) gives the numpy path with one warning, with 'numba' it is a
    :class:`~mtmc3d.core.errors.ConfigError`."""
    if mode == "numpy" or (mode == "auto" and not HAVE_NUMBA):
        return False
    ok, why = _probe()
    if not ok and mode == "numba":
        from mtmc3d.core.errors import ConfigError

        raise ConfigError(f"config lift.kernels: 'numba': the compiled kernels are unavailable ({why})")
    return ok


@functools.cache
def _probe() -> tuple[bool, str]:
    """Import numba and compile the kernels for every signature the lift stage uses (they compile lazily
    otherwise, so a numba that imports but cannot compile would fail mid-run)."""
    try:
        dbscan, segmenter = ensure_compiled()[:2]
        pv, wv = np.zeros((2, 3)), np.ones(2)
        dbscan(pv, wv, np.array([0, 2]), np.array([0.1]), 1.0, 0, 1, np.empty(2), np.full(2, -1))
        for dt in (np.float32, np.float64):
            one = np.ones((2, 2), dtype=dt)
            segmenter(one, np.array([[0, 0, 2, 2]]), np.array([1]), np.zeros(2, dt), np.zeros(2, dt),
                      np.zeros(4, dt) + 0.1, np.array([0.1, 80.0, 0.2]), np.ones(1), 0.3, np.zeros(4, dtype=np.bool_),
                      np.array([0, 4]))
        footprint_yaws(np.zeros((0, 2)), np.array([0, 0]), np.ones((1, 2)))
        box_quantiles(np.zeros((2, 1)), np.zeros((2, 1), dtype=np.int64), np.ones(1), np.array([0, 1]),
                      np.array([0.05, 0.95]))
        box_quantiles_exact(np.zeros((2, 1)), np.ones(1), np.array([0, 1]), np.array([0.05, 0.95]))
        voxelize(np.zeros((1, 3)), np.ones(1), np.array([0, 1]), 0.1)
        gather_clusters(np.zeros((1, 3)), np.ones(1), np.zeros(1, dtype=np.intp), np.zeros(1, dtype=np.intp),
                        np.ones(1, dtype=np.bool_), 1)
    except Exception as exc:
        log.warning("lift: the numba kernels are unavailable (%s); lift.kernels='auto' runs the numpy path", exc)
        return False, f"{type(exc).__name__}: {exc}"
    return True, ""


@functools.cache
def _compiled() -> tuple[Any, Any, Any, Any, Any, Any, Any]:
    """The jitted kernels ``(dbscan, segmenter, footprint, quantiles, voxels, gather, selected quantiles)``:
    compiled on first use,
    then loaded from numba's on-disk cache."""
    import os

    import numba

    # the kernels call these helpers by name; numba resolves them at compile time
    global _find_nb, _kth_nb, _mode_nb, _block_nb, _pairwise_nb, _closeness_nb, _first_min_nb, _order_stats_nb, _sift_nb
    global _wselect_nb
    # numba caches beside this file, else in NUMBA_CACHE_DIR; without either (a read-only install) it
    # compiles once per process (a few seconds) instead of failing
    cache = os.access(os.path.dirname(os.path.abspath(__file__)), os.W_OK) or bool(os.environ.get("NUMBA_CACHE_DIR"))
    jit = numba.njit(cache=cache, nogil=True)
    _find_nb = jit(_find)
    _kth_nb = jit(_kth)
    _mode_nb = jit(_mode_of)
    _block_nb = jit(_block_sum)
    _pairwise_nb = jit(_pairwise_sum)
    _closeness_nb = jit(_closeness_of)
    _first_min_nb = jit(_first_min)
    _order_stats_nb = jit(_order_stats)
    _sift_nb = jit(_sift)
    _wselect_nb = jit(_wselect)
    jit_np = numba.njit(cache=cache, nogil=True, error_model="numpy")  # x / 0 -> inf / NaN, as numpy
    return (jit(_dbscan_voxels), jit(_segment_boxes), jit(_footprint_yaws), jit_np(_box_quantiles),
            jit_np(_voxelize), jit(_gather_clusters), jit_np(_box_quantiles_select))


def _find(parent: npt.NDArray[np.int64], i: int) -> int:  # pragma: no cover - compiled
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


_find_nb = _find  # replaced by its jitted version in _compiled()


def _kth(x: Any, k: int) -> float:  # pragma: no cover - compiled
    """The ``k``-th smallest of the finite values ``x`` (``np.sort(x)[k]``), ``x`` reordered in place (Hoare
    quickselect, median-of-three pivots)."""
    lo, hi = 0, x.shape[0] - 1
    while hi > lo:
        mid = (lo + hi) // 2
        a, b, c = x[lo], x[mid], x[hi]
        pivot = max(min(a, b), min(max(a, b), c))
        i, j = lo, hi
        while i <= j:
            while x[i] < pivot:
                i += 1
            while x[j] > pivot:
                j -= 1
            if i <= j:
                x[i], x[j] = x[j], x[i]
                i += 1
                j -= 1
        if k <= j:
            hi = j
        elif k >= i:
            lo = i
        else:
            break
    return x[k]


_kth_nb = _kth  # replaced by its jitted version in _compiled()


def _dbscan_voxels(pv: npt.NDArray[np.float64], wv: npt.NDArray[np.float64], bounds: npt.NDArray[np.int64],
                   eps: npt.NDArray[np.float64], min_samples: float, t0: int, t1: int,
                   density: npt.NDArray[np.float64], label: npt.NDArray[np.int64]) -> None:  # pragma: no cover
    find = _find_nb
    for t in range(t0, t1):
        a, b = bounds[t], bounds[t + 1]
        n = b - a
        if n == 0:
            continue
        e = eps[t]
        e2 = e * e
        # the grid spans the bulk of the cloud (the 1st..99th percentile per axis) with cells of side >= eps;
        # coordinates outside it are clamped into the border cells. Clamping is monotone, so two points
        # within eps stay at most one cell apart per axis: no pair is missed, far outliers only add
        # candidates in the border cells. The cell side doubles while the grid would exceed
        # max(4096, 32 n) cells (spans computed in floating point: no integer overflow for tiny eps).
        lo = np.empty(3)
        hi = np.empty(3)
        cut = n // 100
        for k in range(3):  # the order statistics by selection (a sort where NaN: np.sort's order)
            col = pv[a:b, k].copy()
            if np.isnan(col).any():
                col = np.sort(col)
                lo[k], hi[k] = col[cut], col[n - 1 - cut]
            else:
                lo[k] = _kth_nb(col, cut)
                hi[k] = _kth_nb(col, n - 1 - cut)
        cs = e * (1.0 + 1e-9)
        limit = float(max(4096, 32 * n))
        while True:
            f0 = np.floor((hi[0] - lo[0]) / cs) + 1.0
            f1 = np.floor((hi[1] - lo[1]) / cs) + 1.0
            f2 = np.floor((hi[2] - lo[2]) / cs) + 1.0
            if not np.isfinite(f0 * f1 * f2):  # non-finite coordinates: one cell, every pair a candidate
                f0 = f1 = f2 = 1.0
                break
            if f0 * f1 * f2 <= limit:
                break
            cs *= 2.0
        span = np.empty(3, dtype=np.int64)
        span[0], span[1], span[2] = int(f0), int(f1), int(f2)
        cell = np.empty((n, 3), dtype=np.int64)
        key = np.empty(n, dtype=np.int64)
        for i in range(n):
            for k in range(3):
                c = np.floor((pv[a + i, k] - lo[k]) / cs)
                cell[i, k] = int(min(max(c, 0.0), float(span[k] - 1))) if np.isfinite(c) else 0
            key[i] = (cell[i, 0] * span[1] + cell[i, 1]) * span[2] + cell[i, 2]
        ncell = span[0] * span[1] * span[2]
        start = np.zeros(ncell + 1, dtype=np.int64)  # counting sort of the voxels by cell
        for i in range(n):
            start[key[i] + 1] += 1
        for c in range(ncell):
            start[c + 1] += start[c]
        fill = start[:-1].copy()
        order = np.empty(n, dtype=np.int64)
        for i in range(n):
            order[fill[key[i]]] = i
            fill[key[i]] += 1
        # the voxels in cell order (contiguous candidates); results are mapped back through ``order``
        ps = np.empty((n, 3))
        ws = np.empty(n)
        cs_ = np.empty((n, 3), dtype=np.int64)
        for q in range(n):
            o = order[q]
            ws[q] = wv[a + o]
            for k in range(3):
                ps[q, k] = pv[a + o, k]
                cs_[q, k] = cell[o, k]
        # pass 1: each candidate pair once (j > i in cell order): densities and the eps-pairs
        ncand = 0
        for i in range(n):
            z0, z1 = max(cs_[i, 2] - 1, 0), min(cs_[i, 2] + 1, span[2] - 1)
            for cx in range(max(cs_[i, 0] - 1, 0), min(cs_[i, 0] + 2, span[0])):
                for cy in range(max(cs_[i, 1] - 1, 0), min(cs_[i, 1] + 2, span[1])):
                    base = (cx * span[1] + cy) * span[2]
                    ncand += max(0, start[base + z1 + 1] - max(start[base + z0], i + 1))
        pi = np.empty(ncand, dtype=np.int64)
        pj = np.empty(ncand, dtype=np.int64)
        npair = 0
        dens = ws.copy()
        for i in range(n):
            x, y, z = ps[i, 0], ps[i, 1], ps[i, 2]
            z0, z1 = max(cs_[i, 2] - 1, 0), min(cs_[i, 2] + 1, span[2] - 1)
            for cx in range(max(cs_[i, 0] - 1, 0), min(cs_[i, 0] + 2, span[0])):
                for cy in range(max(cs_[i, 1] - 1, 0), min(cs_[i, 1] + 2, span[1])):
                    base = (cx * span[1] + cy) * span[2]
                    for j in range(max(start[base + z0], i + 1), start[base + z1 + 1]):
                        u0 = x - ps[j, 0]
                        u1 = y - ps[j, 1]
                        u2 = z - ps[j, 2]
                        if u0 * u0 + u1 * u1 + u2 * u2 <= e2:
                            dens[i] += ws[j]
                            dens[j] += ws[i]
                            pi[npair] = i
                            pj[npair] = j
                            npair += 1
        # pass 2 over the pairs: components of the core-core graph (root = lowest voxel index), a border
        # voxel -> its lowest-index core neighbour (indices compared in the original order)
        parent = np.arange(n)
        border = np.full(n, -1, dtype=np.int64)
        for q in range(npair):
            i, j = pi[q], pj[q]
            ci, cj = dens[i] >= min_samples, dens[j] >= min_samples
            if ci and cj:
                ri, rj = find(parent, i), find(parent, j)
                if order[ri] < order[rj]:
                    parent[rj] = ri
                elif ri != rj:
                    parent[ri] = rj
            elif ci:
                if border[j] < 0 or order[i] < order[border[j]]:
                    border[j] = i
            elif cj:
                if border[i] < 0 or order[j] < order[border[i]]:
                    border[i] = j
        for i in range(n):
            density[a + order[i]] = dens[i]
            if dens[i] >= min_samples:
                label[a + order[i]] = a + order[find(parent, i)]
        for i in range(n):
            if border[i] >= 0:
                label[a + order[i]] = a + order[find(parent, border[i])]


def dbscan_voxels(pv: npt.NDArray[np.float64], wv: npt.NDArray[np.float64], bounds: npt.NDArray[np.int64],
                  eps: npt.NDArray[np.float64], min_samples: float, objects: tuple[int, int],
                  density: npt.NDArray[np.float64], label: npt.NDArray[np.int64]) -> None:
    """In place, for the objects ``objects[0] <= t < objects[1]``: ``density`` (m,) and ``label`` (m,) of the
    voxels ``pv[bounds[t]:bounds[t + 1]]`` (weights ``wv``, radius ``eps[t]``): labels are global voxel
    indices of component roots, -1 = noise (see module docstring). Needs numba (:data:`HAVE_NUMBA`)."""
    ensure_compiled()[0](np.ascontiguousarray(pv, dtype=np.float64), np.ascontiguousarray(wv, dtype=np.float64),
                      np.ascontiguousarray(bounds, dtype=np.int64), np.ascontiguousarray(eps, dtype=np.float64),
                      float(min_samples), int(objects[0]), int(objects[1]), density, label)


def ensure_compiled() -> tuple[Any, Any, Any, Any, Any, Any, Any]:
    """Compile (or load) the kernels now: ``(dbscan, segmenter, footprint, quantiles, voxels, gather, selected
    quantiles)``; call
    once before using them from several threads. Raises ImportError (no numba) or numba's error when a kernel
    does not compile."""
    if not HAVE_NUMBA:
        raise ImportError("mtmc3d.lift.kernels needs numba (pip install mtmc3d[fast])")
    return _compiled()


# ------------------------------------------------------------------------------------------ footprint yaw
def _block_sum(x: Any, start: int, n: int) -> float:  # pragma: no cover - compiled
    """``x[start:start + n].sum()`` for ``n <= 128`` in numpy's order (``pairwise_sum``'s leaf: a plain loop
    below eight values, else eight running sums and the rest)."""
    if n < 8:
        res = 0.0
        for i in range(start, start + n):
            res += x[i]
        return res
    r0, r1, r2, r3 = x[start], x[start + 1], x[start + 2], x[start + 3]
    r4, r5, r6, r7 = x[start + 4], x[start + 5], x[start + 6], x[start + 7]
    i = 8
    while i < n - n % 8:
        o = start + i
        r0 += x[o]
        r1 += x[o + 1]
        r2 += x[o + 2]
        r3 += x[o + 3]
        r4 += x[o + 4]
        r5 += x[o + 5]
        r6 += x[o + 6]
        r7 += x[o + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += x[start + i]
        i += 1
    return res


def _pairwise_sum(x: Any, start: int, n: int) -> float:  # pragma: no cover - compiled
    """``x[start:start + n].sum()`` in numpy's order, bit for bit: its ``pairwise_sum`` (blocks of up to 128
    values, :func:`_block_sum`, longer runs split in halves on multiples of eight and the halves' sums added),
    the recursion on an explicit stack (numba's cache does not keep recursive functions)."""
    seg_s = np.empty(64, dtype=np.int64)  # the open splits: start, length, left half's sum, right half begun
    seg_n = np.empty(64, dtype=np.int64)
    left = np.empty(64)
    right = np.zeros(64, dtype=np.bool_)
    depth = 0
    s0, n0 = start, n
    while True:
        while n0 > 128:  # down to the leftmost block
            seg_s[depth], seg_n[depth], right[depth] = s0, n0, False
            depth += 1
            h = n0 // 2
            n0 = h - h % 8
        val = _block_nb(x, s0, n0)
        while depth > 0 and right[depth - 1]:  # finished right halves: add them to their left halves
            depth -= 1
            val = left[depth] + val
        if depth == 0:
            return val
        d = depth - 1  # a finished left half: its sibling next
        left[d], right[d] = val, True
        h = seg_n[d] // 2
        h -= h % 8
        s0, n0 = seg_s[d] + h, seg_n[d] - h


_block_nb = _block_sum  # replaced by its jitted version in _compiled()
_pairwise_nb = _pairwise_sum  # replaced by its jitted version in _compiled()


def _closeness_of(px: Any, py: Any, n: int, cos_t: Any, sin_t: Any, q: Any, edge_cap: float, u: Any, v: Any,
                  dist: Any, eu: Any, ev: Any, score: Any) -> None:  # pragma: no cover - compiled
    """:func:`mtmc3d.lift.footprint._closeness` of the centred points ``(px, py)[:n]`` at the angles whose
    cosines and sines are ``cos_t``, ``sin_t``: ``eu``, ``ev``, ``score`` in place, numpy's arithmetic
    (``percentiles_rows``' interpolation, the mean by :func:`_pairwise_sum`); ``u``, ``v``, ``dist`` scratch."""
    prev = np.empty(2, dtype=np.int64)
    nxt = np.empty(2, dtype=np.int64)
    gamma = np.empty(2)
    for a in range(2):
        virtual = (n - 1) * q[a]
        prev[a] = int(np.floor(virtual))
        nxt[a] = min(prev[a] + 1, n - 1)
        gamma[a] = virtual - prev[a]
    qs = np.empty((2, 2))  # (u / v, low / high)
    stats = np.empty(4)
    k, m = nxt[0] + 1, n - prev[1]
    lv, hv = np.empty(k), np.empty(m)
    li = np.empty((2, k), dtype=np.int64)  # per axis the heaps' indices, kept from one angle to the next
    hix = np.empty((2, m), dtype=np.int64)
    inl = np.zeros((2, n), dtype=np.bool_)
    inh = np.zeros((2, n), dtype=np.bool_)
    for ax in range(2):
        for j in range(k):
            li[ax, j] = j
            inl[ax, j] = True
        for j in range(m):
            hix[ax, j] = j
            inh[ax, j] = True
    for r in range(cos_t.shape[0]):
        c, s = cos_t[r], sin_t[r]
        for i in range(n):
            u[i] = px[i] * c + py[i] * s
            v[i] = -px[i] * s + py[i] * c
        for ax in range(2):
            _order_stats_nb(u if ax == 0 else v, n, prev, nxt, lv, li[ax], hv, hix[ax], inl[ax], inh[ax], stats)
            for a in range(2):
                lo, hi = stats[2 * a], stats[2 * a + 1]
                diff = hi - lo
                qs[ax, a] = hi - diff * (1 - gamma[a]) if gamma[a] >= 0.5 else lo + diff * gamma[a]
        qu0, qu1, qv0, qv1 = qs[0, 0], qs[0, 1], qs[1, 0], qs[1, 1]
        for i in range(n):
            du = min(abs(u[i] - qu0), abs(u[i] - qu1))
            dv = min(abs(v[i] - qv0), abs(v[i] - qv1))
            d = min(du, dv)
            dist[i] = d if d < edge_cap else edge_cap
        score[r] = _pairwise_nb(dist, 0, n) / n
        eu[r] = qu1 - qu0
        ev[r] = qv1 - qv0


def _order_stats(x: Any, n: int, prev: Any, nxt: Any, lv: Any, li: Any, hv: Any, hi: Any, inl: Any, inh: Any,
                 out: Any) -> None:  # pragma: no cover - compiled
    """``out`` = the order statistics ``prev[0] <= nxt[0]`` (0-based ranks, the low side) and ``prev[1] <=
    nxt[1]`` (the high side) of the finite ``x[:n]``, the values ``np.partition`` gives: the ``k = nxt[0] + 1``
    smallest values in a max-heap (``lv``, their indices ``li``, membership ``inl``) and the ``n - prev[1]``
    largest in a min-heap (``hv``, ``hi``, ``inh``). The heaps start from the indices they held for the
    previous array (the previous angle's rotation: nearly the same points), so a pass over ``x`` replaces
    few of them; O(n + k log k + replacements log k)."""
    k = nxt[0] + 1
    for j in range(k):
        lv[j] = x[li[j]]
    for r in range(k // 2 - 1, -1, -1):
        _sift_nb(lv, li, r, k, 1.0)
    m = n - prev[1]
    for j in range(m):
        hv[j] = x[hi[j]]
    for r in range(m // 2 - 1, -1, -1):
        _sift_nb(hv, hi, r, m, -1.0)
    top_l, top_h = lv[0], hv[0]
    for i in range(n):  # every value outside a heap is no smaller (larger) than its final top
        v = x[i]
        if v < top_l and not inl[i]:
            inl[li[0]] = False
            inl[i] = True
            lv[0], li[0] = v, i
            _sift_nb(lv, li, 0, k, 1.0)
            top_l = lv[0]
        if v > top_h and not inh[i]:
            inh[hi[0]] = False
            inh[i] = True
            hv[0], hi[0] = v, i
            _sift_nb(hv, hi, 0, m, -1.0)
            top_h = hv[0]
    out[1] = lv[0]  # the k-th smallest; the one before it is the larger child of the root
    out[0] = lv[0] if nxt[0] == prev[0] else (lv[1] if k == 2 or lv[1] >= lv[2] else lv[2])
    out[2] = hv[0]  # the m-th largest; the one after it is the smaller child of the root
    out[3] = hv[0] if nxt[1] == prev[1] else (hv[1] if m == 2 or hv[1] <= hv[2] else hv[2])


def _sift(val: Any, idx: Any, r: int, k: int, sign: float) -> None:  # pragma: no cover - compiled
    """Sift entry ``r`` down the binary heap ``val[:k]`` (``idx`` moved along): a max-heap for ``sign = 1``,
    a min-heap for -1."""
    x, ix = val[r], idx[r]
    while True:
        c = 2 * r + 1
        if c >= k:
            break
        if c + 1 < k and sign * val[c + 1] > sign * val[c]:
            c += 1
        if not sign * val[c] > sign * x:
            break
        val[r], idx[r] = val[c], idx[c]
        r = c
    val[r], idx[r] = x, ix


def _first_min(x: Any) -> int:  # pragma: no cover - compiled
    """``np.argmin``: the first minimum, or the first NaN."""
    best = 0
    for i in range(x.shape[0]):
        if np.isnan(x[i]):
            return i
        if x[i] < x[best]:
            best = i
    return best


# replaced by their jitted versions in _compiled()
_closeness_nb, _first_min_nb, _order_stats_nb, _sift_nb = _closeness_of, _first_min, _order_stats, _sift


def _footprint_yaws(pts: Any, bounds: Any, wl: Any, cos_c: Any, sin_c: Any, cos_f: Any, sin_f: Any, q: Any,
                    min_points: int, max_points: int, edge_cap: float, max_edge_ratio: float, min_aspect: float,
                    min_margin: float, best_c: Any, best_f: Any, turn: Any) -> None:  # pragma: no cover - compiled
    """:func:`mtmc3d.lift.footprint.footprint_yaw` of the clouds ``pts[bounds[t]:bounds[t + 1]]`` (priors
    ``wl[t]``), in place: ``best_c[t]`` the coarse angle (-1 = undecided), ``best_f[t]`` the refined one (-1 =
    the coarse kept), ``turn[t]`` whether the yaw is that angle plus pi/2. ``cos_c``, ``sin_c`` (k,) of the coarse
    angles, ``cos_f``, ``sin_f`` (k, k) of the refined angles around each coarse one (computed by numpy, as
    the per-object function does)."""
    k = cos_c.shape[0]
    eu, ev, score = np.empty(k), np.empty(k), np.empty(k)
    fu, fv, fscore = np.empty(k), np.empty(k), np.empty(k)
    for t in range(bounds.shape[0] - 1):
        best_c[t] = -1
        best_f[t] = -1
        turn[t] = False
        a, b = bounds[t], bounds[t + 1]
        m = 0
        buf = np.empty((b - a, 2))
        for i in range(a, b):  # the finite points
            if np.isfinite(pts[i, 0]) and np.isfinite(pts[i, 1]):
                buf[m, 0] = pts[i, 0]
                buf[m, 1] = pts[i, 1]
                m += 1
        w0, w1 = wl[t, 0], wl[t, 1]
        if m < max(min_points, 3) or not (w0 > 0 and w1 > 0):
            continue
        big = w1 if w1 > w0 else w0  # Python's max / min of the two
        small = w1 if w1 < w0 else w0
        if big / small < min_aspect:
            continue
        step = int(np.ceil(m / max_points)) if m > max_points else 1
        n = (m + step - 1) // step
        sx, sy = 0.0, 0.0  # the mean along axis 0: sequential sums, as numpy's strided reduction
        for i in range(n):
            sx += buf[i * step, 0]
            sy += buf[i * step, 1]
        mx, my = sx / n, sy / n
        px, py = np.empty(n), np.empty(n)
        for i in range(n):
            px[i] = buf[i * step, 0] - mx
            py[i] = buf[i * step, 1] - my
        u, v, dist = np.empty(n), np.empty(n), np.empty(n)
        _closeness_nb(px, py, n, cos_c, sin_c, q, edge_cap, u, v, dist, eu, ev, score)
        best = _first_min_nb(score)
        srt = np.sort(score)  # np.median: the mean of the middle one or two, NaN if any is NaN
        if np.isnan(srt[k - 1]):
            med = np.nan
        elif k % 2:
            med = 0.0 + srt[k // 2]
        else:
            med = ((0.0 + srt[k // 2 - 1]) + srt[k // 2]) / 2
        if not (eu[best] > 0 and ev[best] > 0) or score[best] > max_edge_ratio * med:
            continue
        _closeness_nb(px, py, n, cos_f[best], sin_f[best], q, edge_cap, u, v, dist, fu, fv, fscore)
        fine = -1
        if not np.isnan(fscore).any() and fscore.min() < score[best]:
            fine = _first_min_nb(fscore)
        ea, eb = (eu[best], ev[best]) if fine < 0 else (fu[fine], fv[fine])
        o1, o2 = ea / big - 1.0, eb / small - 1.0
        over_long = (o1 if o1 > 0.0 else 0.0) + (o2 if o2 > 0.0 else 0.0)
        o1, o2 = ea / small - 1.0, eb / big - 1.0
        over_short = (o1 if o1 > 0.0 else 0.0) + (o2 if o2 > 0.0 else 0.0)
        if abs(over_long - over_short) < min_margin:
            continue
        best_c[t] = best
        best_f[t] = fine
        turn[t] = (over_long < over_short) != (w0 >= w1)


def footprint_yaws(pts: npt.NDArray[np.float64], bounds: npt.NDArray[np.int64], wl: npt.NDArray[np.float64], *,
                   steps: int = 18, low: float = 5.0, high: float = 95.0, min_points: int = 20, max_points: int = 600,
                   edge_cap: float = 0.2, max_edge_ratio: float = 0.6, min_aspect: float = MIN_ASPECT,
                   min_margin: float = 0.15) -> npt.NDArray[np.float64]:
    """(n,) :func:`mtmc3d.lift.footprint.footprint_yaw` of the clouds ``pts[bounds[t]:bounds[t + 1]]`` (xy) with
    priors ``wl`` (n, 2), NaN where it is ``None``, bit for bit. Needs numba (:data:`HAVE_NUMBA`)."""
    n = bounds.shape[0] - 1
    theta = np.arange(steps) * (0.5 * np.pi / steps)
    fine = np.array([theta[b] + (np.arange(steps) / steps - 0.5) * (np.pi / steps) for b in range(steps)])
    cos_f = np.array([np.cos(row) for row in fine]).reshape(steps, steps)  # each row as footprint_yaw's
    sin_f = np.array([np.sin(row) for row in fine]).reshape(steps, steps)
    best_c = np.empty(n, dtype=np.int64)
    best_f = np.empty(n, dtype=np.int64)
    turn = np.empty(n, dtype=np.bool_)
    ensure_compiled()[2](np.ascontiguousarray(pts, dtype=np.float64).reshape(-1, 2),
                         np.ascontiguousarray(bounds, dtype=np.int64), np.ascontiguousarray(wl, dtype=np.float64),
                         np.cos(theta), np.sin(theta), cos_f, sin_f, np.array([low, high], dtype=np.float64) / 100.0,
                         int(min_points), int(max_points), float(edge_cap), float(max_edge_ratio), float(min_aspect),
                         float(min_margin), best_c, best_f, turn)
    out = np.full(n, np.nan)
    for t in np.flatnonzero(best_c >= 0).tolist():  # footprint_yaw's last lines, on numpy scalars
        yaw = theta[best_c[t]] if best_f[t] < 0 else fine[best_c[t], best_f[t]]
        if turn[t]:
            yaw = yaw + 0.5 * np.pi
        out[t] = float((yaw + 0.5 * np.pi) % np.pi - 0.5 * np.pi)
    return out


# ------------------------------------------------------------------------------------- cluster quantiles
def _box_quantiles(x: Any, order: Any, w: Any, bounds: Any, q: Any, out: Any) -> None:  # pragma: no cover
    """``out[g, axis, a]`` = the ``q[a]`` weighted quantile (:func:`mtmc3d.lift.boxfit.weighted_quantile`) of
    the values ``x[axis, bounds[g]:bounds[g + 1]]`` (weights ``w``) of each group ``g``, given each group's
    ``np.argsort`` (``order``, group-local): the arithmetic of ``boxfit._grouped_quantiles``, bit for bit (the
    stable order: the given one where no two values are equal and none is NaN, else a merge sort; the weights'
    running sum over all groups in turn, as its one ``np.cumsum``; the same interpolation). Groups non-empty;
    compiled with numpy's error model (division by zero gives inf / NaN as there)."""
    n = bounds.shape[0] - 1
    nq = q.shape[0]
    for ax in range(2):
        run = 0.0  # np.cumsum over all groups' sorted weights
        for g in range(n):
            a, b = bounds[g], bounds[g + 1]
            m = b - a
            o = order[ax, a:b]
            xs = x[ax, a:b]
            for i in range(m):  # ties or NaN: the stable order (as boxfit.stable_argsort)
                if np.isnan(xs[i]) or (i + 1 < m and xs[o[i + 1]] == xs[o[i]]):
                    o = np.argsort(xs, kind="mergesort")
                    break
            v = np.empty(m)
            ws = np.empty(m)
            cw = np.empty(m)
            for i in range(m):
                v[i] = xs[o[i]]
                ws[i] = w[a + o[i]]
                run += ws[i]
                cw[i] = run
            off = cw[0] - ws[0]
            w0, wn = ws[0], ws[m - 1]
            for i in range(m):
                cw[i] -= off
            total = cw[m - 1]
            den = total - 0.5 * w0 - 0.5 * wn
            pos = np.empty(m)
            for i in range(m):
                pos[i] = (cw[i] - 0.5 * ws[i] - 0.5 * w0) / den
            for k in range(nq):
                qa = q[k]
                cnt = 0
                for i in range(m):
                    if pos[i] <= qa:
                        cnt += 1
                j = cnt - 1
                jc = min(max(j, 0), m - 1)
                j1 = min(jc + 1, m - 1)
                if j < 0:
                    res = v[0]
                elif jc == m - 1 or pos[jc] == qa:
                    res = v[jc]
                else:
                    res = (v[j1] - v[jc]) / (pos[j1] - pos[jc]) * (qa - pos[jc]) + v[jc]
                out[g, ax, k] = v[0] if m == 1 or total <= 0 else res


def box_quantiles(x: npt.NDArray[np.float64], order: npt.NDArray[np.int64], w: npt.NDArray[np.float64],
                  bounds: npt.NDArray[np.int64], q: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
    """(n, 2, len(q)) weighted quantiles of each group of the (2, N) values ``x`` (see :func:`_box_quantiles`:
    ``order`` (2, N) each group's ``np.argsort``, ``bounds`` (n + 1,) with every group non-empty). The sorts
    stay with numpy (its SIMD sort is several times faster than numba's). Needs numba (:data:`HAVE_NUMBA`)."""
    n = bounds.shape[0] - 1
    out = np.empty((n, 2, q.shape[0]))
    ensure_compiled()[3](np.ascontiguousarray(x, dtype=np.float64), np.ascontiguousarray(order, dtype=np.int64),
                         np.ascontiguousarray(w, dtype=np.float64), np.ascontiguousarray(bounds, dtype=np.int64),
                         np.ascontiguousarray(q, dtype=np.float64), out)
    return out


def _wselect(v: Any, wt: Any, ids: Any, lo: int, hi: int, before: float, w0: float, den: float,
             qa: float) -> tuple[int, float, float, float, int, float, float]:  # pragma: no cover - compiled
    """Weighted quickselect in ``v[lo:hi]`` (with ``wt``, ``ids``; reordered in place) of the last element in
    the stable order whose position ``((P - w / 2) - w0 / 2) / den`` is <= ``qa``, where ``P`` is its prefix
    sum and the elements before the range weigh ``before``. Returns ``(best id or -1, its value, its weight,
    its prefix sum, successor id or -1 (the first element after it in the range), its value, its weight)``."""
    best, bv, bw = -1, 0.0, 0.0
    succ, sv, sw = -1, 0.0, 0.0
    while lo < hi:
        mid = (lo + hi) // 2  # median-of-three pivot position, swapped to hi - 1
        p0, p1, p2 = lo, mid, hi - 1
        if v[p1] < v[p0] or (v[p1] == v[p0] and ids[p1] < ids[p0]):
            p0, p1 = p1, p0
        if v[p2] < v[p1] or (v[p2] == v[p1] and ids[p2] < ids[p1]):
            p1, p2 = p2, p1
            if v[p1] < v[p0] or (v[p1] == v[p0] and ids[p1] < ids[p0]):
                p0, p1 = p1, p0
        t = hi - 1
        v[p1], v[t] = v[t], v[p1]
        wt[p1], wt[t] = wt[t], wt[p1]
        ids[p1], ids[t] = ids[t], ids[p1]
        pv, pid, pw = v[t], ids[t], wt[t]
        store = lo
        wl = 0.0
        for e in range(lo, t):  # Lomuto partition: keys are distinct (the index breaks ties)
            ve = v[e]
            if ve < pv or (ve == pv and ids[e] < pid):
                we = wt[e]
                wl += we
                v[e], v[store] = v[store], ve
                wt[e], wt[store] = wt[store], we
                ids[e], ids[store] = ids[store], ids[e]
                store += 1
        v[t], v[store] = v[store], pv
        wt[t], wt[store] = wt[store], pw
        ids[t], ids[store] = ids[store], pid
        through = before + wl + pw  # the pivot's prefix sum (exact)
        if ((through - 0.5 * pw) - 0.5 * w0) / den <= qa:
            best, bv, bw = pid, pv, pw
            before = through
            lo = store + 1
        else:
            succ, sv, sw = pid, pv, pw
            hi = store
    return best, bv, bw, before, succ, sv, sw


_wselect_nb = _wselect  # replaced by its jitted version in _compiled()


def _box_quantiles_select(x: Any, w: Any, bounds: Any, q: Any, out: Any) -> None:  # pragma: no cover
    """:func:`_box_quantiles` without the sorts, for weights whose running sums are exact (integers >= 0, all
    of them summing below 2**52; the caller checks) and values without NaN: every prefix sum of the stable order
    is then the exact integer whatever order it is summed in, so the two elements around each quantile come
    from a weighted quickselect on (value, index) keys (:func:`_wselect`: the last element whose position is
    <= q, and its successor), and the interpolation is the same arithmetic. The tails of each group beyond
    two sampled values (about its 15th and 85th percentile) are copied out in one pass; a quantile is selected
    within its tail when both its elements lie there, else in the whole group. O(group size)."""
    n = bounds.shape[0] - 1
    nq = q.shape[0]
    big = 0
    for g in range(n):
        big = max(big, bounds[g + 1] - bounds[g])
    v = np.empty(big)
    wt = np.empty(big)
    ids = np.empty(big, dtype=np.int64)
    sample = np.empty(64)
    for ax in range(2):
        for g in range(n):
            a, b = bounds[g], bounds[g + 1]
            m = b - a
            imin, imax = 0, 0
            total = 0.0
            for i in range(m):
                xi = x[ax, a + i]
                total += w[a + i]
                if xi < x[ax, a + imin]:
                    imin = i
                if xi >= x[ax, a + imax]:  # the last of equal maxima: the stable order's last element
                    imax = i
            vmin = x[ax, a + imin]
            if m == 1 or total <= 0:
                for k in range(nq):
                    out[g, ax, k] = vmin
                continue
            w0, wn = w[a + imin], w[a + imax]
            den = total - 0.5 * w0 - 0.5 * wn
            ns = min(64, m)
            for i in range(ns):
                sample[i] = x[ax, a + (i * m) // ns]
            srt = np.sort(sample[:ns])
            cut = (ns * 3) // 20
            t_lo, t_hi = srt[cut], srt[ns - 1 - cut]  # about the 15th / 85th percentile of the values
            # the tails (v < t_lo at the front of the scratch, v > t_hi at its back; each keeps the stable
            # order's keys, and the middle between them is not needed unless a quantile falls outside them)
            nlo, nhi = 0, m
            whigh = 0.0
            for i in range(m):
                xi = x[ax, a + i]
                if xi < t_lo:
                    v[nlo], wt[nlo], ids[nlo] = xi, w[a + i], i
                    nlo += 1
                elif xi > t_hi:
                    nhi -= 1
                    v[nhi], wt[nhi], ids[nhi] = xi, w[a + i], i
                    whigh += w[a + i]
            tails = True
            for k in range(nq):
                qa = q[k]
                done = False
                if tails and qa <= 0.5 and nlo > 0:  # in the low tail when one of it fails (the answer precedes)
                    best, bv, bw, before, succ, sv, sw = _wselect_nb(v, wt, ids, 0, nlo, 0.0, w0, den, qa)
                    done = succ >= 0
                elif tails and qa > 0.5 and nhi < m:  # in the high tail when one of it passes
                    best, bv, bw, before, succ, sv, sw = _wselect_nb(v, wt, ids, nhi, m, total - whigh, w0,
                                                                     den, qa)
                    done = best >= 0
                if not done:  # the whole group (the tails are gone from the scratch then)
                    tails = False
                    for i in range(m):
                        v[i], wt[i], ids[i] = x[ax, a + i], w[a + i], i
                    best, bv, bw, before, succ, sv, sw = _wselect_nb(v, wt, ids, 0, m, 0.0, w0, den, qa)
                if best < 0:
                    res = vmin
                else:
                    pj = ((before - 0.5 * bw) - 0.5 * w0) / den
                    if succ < 0 or pj == qa:
                        res = bv
                    else:
                        p1 = ((before + sw - 0.5 * sw) - 0.5 * w0) / den
                        res = (sv - bv) / (p1 - pj) * (qa - pj) + bv
                out[g, ax, k] = res


def box_quantiles_exact(x: npt.NDArray[np.float64], w: npt.NDArray[np.float64], bounds: npt.NDArray[np.int64],
                        q: npt.NDArray[np.float64]) -> npt.NDArray[np.float64] | None:
    """:func:`box_quantiles` without numpy's sorts (:func:`_box_quantiles_select`), the same bits, or None where
    the weights' running sums could round (a weight that is not a non-negative integer, a total of 2**52 or
    more) or a value is NaN: the caller sorts then. Needs numba."""
    x = np.ascontiguousarray(x, dtype=np.float64)
    w = np.ascontiguousarray(w, dtype=np.float64)
    if w.size and (not np.all(w == np.floor(w)) or not w.min() >= 0 or not w.sum() < 2.0**52 or np.isnan(x).any()):
        return None
    out = np.empty((bounds.shape[0] - 1, 2, q.shape[0]))
    ensure_compiled()[6](x, w, np.ascontiguousarray(bounds, dtype=np.int64), np.ascontiguousarray(q, dtype=np.float64),
                         out)
    return out


# ------------------------------------------------------------------------------------------ voxels
def _voxelize(points: Any, weights: Any, obj_bounds: Any, voxel: float, inv: Any, vobj: Any, wv: Any,
              pv: Any) -> int:  # pragma: no cover - compiled
    """The voxels of ``boxfit.select_clusters``: ``inv`` (N,) each point's voxel, ``vobj``, ``wv``, ``pv`` of
    the voxels (filled up to the returned count m), numbered by (object, x, y, z) key in lexicographic order
    as its ``np.unique``; weights summed and positions weight-averaged in point order, as its
    ``np.bincount``. Per object a hash table of its voxel keys, then a sort of its distinct keys; O(N + m log
    m). -1 (nothing written that counts) where a point is not finite or a voxel key is out of int64's safe
    range: the caller runs the numpy path."""
    n_obj = obj_bounds.shape[0] - 1
    base = 0
    for t in range(n_obj):
        a, b = obj_bounds[t], obj_bounds[t + 1]
        n = b - a
        if n == 0:
            continue
        key = np.empty((n, 3), dtype=np.int64)
        lo = np.empty(3, dtype=np.int64)
        hi = np.empty(3, dtype=np.int64)
        for i in range(n):
            for k in range(3):
                x = points[a + i, k]
                if not np.isfinite(x):
                    return -1
                f = np.floor(x / voxel)
                if not abs(f) < 4.0e18:
                    return -1
                c = int(f)
                key[i, k] = c
                if i == 0 or c < lo[k]:
                    lo[k] = c
                if i == 0 or c > hi[k]:
                    hi[k] = c
        s1, s2 = hi[1] - lo[1] + 1, hi[2] - lo[2] + 1
        if float(hi[0] - lo[0] + 1) * float(s1) * float(s2) >= 2.0**62:
            return -1
        size = 1
        while size < 2 * n:
            size *= 2
        table = np.full(size, -1, dtype=np.int64)  # slot -> local voxel id
        keys = np.empty(n, dtype=np.int64)  # local voxel id -> packed key
        local = np.empty(n, dtype=np.int64)
        count = 0
        for i in range(n):
            flat = ((key[i, 0] - lo[0]) * s1 + (key[i, 1] - lo[1])) * s2 + (key[i, 2] - lo[2])
            h = ((flat * -7046029254386353131) >> 17) & (size - 1)  # Fibonacci hashing
            while True:
                j = table[h]
                if j < 0:
                    table[h] = count
                    keys[count] = flat
                    local[i] = count
                    count += 1
                    break
                if keys[j] == flat:
                    local[i] = j
                    break
                h = (h + 1) & (size - 1)
        order = np.argsort(keys[:count])  # distinct keys: one order
        rank = np.empty(count, dtype=np.int64)
        for r in range(count):
            rank[order[r]] = r
        for i in range(n):
            inv[a + i] = base + rank[local[i]]
        for r in range(count):
            vobj[base + r] = t
        base += count
    for v in range(base):
        wv[v] = 0.0
        pv[v, 0] = 0.0
        pv[v, 1] = 0.0
        pv[v, 2] = 0.0
    for i in range(points.shape[0]):
        v = inv[i]
        wv[v] += weights[i]
        for k in range(3):
            pv[v, k] += weights[i] * points[i, k]
    for v in range(base):
        for k in range(3):
            pv[v, k] = pv[v, k] / wv[v]
    return base


def _gather_clusters(points: Any, weights: Any, obj: Any, inv: Any, sel_v: Any, p: Any, w: Any, fb: Any,
                     sums: Any) -> int:  # pragma: no cover - compiled
    """The points of the selected voxels ``sel_v`` (each point's voxel ``inv``) in point order: ``p``, ``w``
    filled up to the returned count, ``fb`` (n_obj + 1,) each object's first of them, ``sums`` (3, n_obj)
    their weight, weighted x and weighted y summed in order (``boxfit.select_clusters``' boolean gathers,
    ``np.searchsorted`` and ``np.bincount``, the same bits)."""
    n_obj = fb.shape[0] - 1
    for t in range(n_obj):
        sums[0, t] = 0.0
        sums[1, t] = 0.0
        sums[2, t] = 0.0
    k = 0
    t = 0
    fb[0] = 0
    for i in range(points.shape[0]):
        if sel_v[inv[i]]:
            o = obj[i]
            while t < o:
                t += 1
                fb[t] = k
            p[k, 0], p[k, 1], p[k, 2] = points[i, 0], points[i, 1], points[i, 2]
            w[k] = weights[i]
            sums[0, o] += weights[i]
            sums[1, o] += weights[i] * points[i, 0]
            sums[2, o] += weights[i] * points[i, 1]
            k += 1
    while t < n_obj:
        t += 1
        fb[t] = k
    return k


def gather_clusters(points: npt.NDArray[np.float64], weights: npt.NDArray[np.float64], obj: npt.NDArray[np.intp],
                    inv: npt.NDArray[np.intp], sel_v: npt.NDArray[np.bool_], n_obj: int
                    ) -> tuple[Any, Any, Any, Any]:
    """``(p (K, 3), w (K,), fb (n_obj + 1,), sums (3, n_obj))`` of :func:`_gather_clusters` (``obj`` sorted,
    in ``[0, n_obj)``). Needs numba (:data:`HAVE_NUMBA`)."""
    n = points.shape[0]
    p = np.empty((n, 3))
    w = np.empty(n)
    fb = np.empty(n_obj + 1, dtype=np.int64)
    sums = np.empty((3, n_obj))
    k = ensure_compiled()[5](np.ascontiguousarray(points, dtype=np.float64),
                             np.ascontiguousarray(weights, dtype=np.float64),
                             np.ascontiguousarray(obj, dtype=np.int64), np.ascontiguousarray(inv, dtype=np.int64),
                             np.ascontiguousarray(sel_v, dtype=np.bool_), p, w, fb, sums)
    return p[:k], w[:k], fb, sums


def voxelize(points: npt.NDArray[np.float64], weights: npt.NDArray[np.float64], obj_bounds: npt.NDArray[np.int64],
             voxel: float) -> tuple[Any, Any, Any, Any] | None:
    """``(inv (N,), vobj (m,), wv (m,), pv (m, 3))`` of :func:`_voxelize`, or None where it declines (the
    numpy path then runs). Needs numba (:data:`HAVE_NUMBA`)."""
    n = points.shape[0]
    inv = np.empty(n, dtype=np.intp)
    vobj = np.empty(n, dtype=np.int64)
    wv = np.empty(n)
    pv = np.empty((n, 3))
    m = ensure_compiled()[4](np.ascontiguousarray(points, dtype=np.float64),
                             np.ascontiguousarray(weights, dtype=np.float64),
                             np.ascontiguousarray(obj_bounds, dtype=np.int64), float(voxel), inv, vobj, wv, pv)
    if m < 0:
        return None
    return inv, vobj[:m], wv[:m], pv[:m]


# ------------------------------------------------------------------------------------------ depth segmenter
def _mode_of(d: Any, sel: Any, n: int, binv: Any, bin64: float, frac: float, hist: Any) -> float:  # pragma: no cover
    """:meth:`DepthSegmenter._modes` of the one box ``d[sel[:n]]``, the same arithmetic: bins in ``d``'s dtype
    (``binv``), the mode in float64 (``bin64``); ``hist`` is scratch."""
    if n == 0:
        return np.inf
    dm = d[sel[0]]
    for q in range(1, n):
        if d[sel[q]] < dm:
            dm = d[sel[q]]
    nb = 0
    for q in range(n):
        b = int((d[sel[q]] - dm) / binv)
        if b + 1 > nb:
            nb = b + 1
    if nb > hist.shape[0]:
        hist = np.zeros(nb, dtype=np.int64)
    for b in range(nb):
        hist[b] = 0
    for q in range(n):
        hist[int((d[sel[q]] - dm) / binv)] += 1
    top = 0
    for b in range(nb):
        if hist[b] > top:
            top = hist[b]
    thr = frac * top
    k = 0
    while k < nb and hist[k] < thr:
        k += 1
    if k == nb:  # no bin qualifies (mode_fraction > 1): np.argmax of all False is 0
        k = 0
    while k + 1 < nb and hist[k + 1] > hist[k]:
        k += 1
    return float(dm) + (k + 0.5) * bin64


def _segment_boxes(depth: Any, roi: Any, step: Any, zu: Any, zv: Any, consts: Any, consts64: Any, half: Any,
                   frac: float, out: Any, offsets: Any) -> None:  # pragma: no cover - compiled
    """The depth segmenter's two passes (``DepthSegmenter._masks`` with equal mask and histogram grids) for
    all boxes of one camera: masks written to ``out`` (flat, box ``k`` at ``offsets[k]:offsets[k + 1]``,
    row-major on its sample grid). ``consts`` = (depth_min, depth_max, floor limit, depth_bin) in the depth's
    dtype (numpy compares and bins in it), ``consts64`` = (depth_min, depth_max, depth_bin) as float64 (the
    modes and windows are float64 there); ``half`` (n,) the class half windows (m)."""
    n = roi.shape[0]
    dmin_t, dmax_t, limit_t, binv = consts[0], consts[1], consts[2], consts[3]
    dmin64, dmax64, bin_width = consts64[0], consts64[1], consts64[2]
    total = offsets[n]
    d = np.empty(total, dtype=depth.dtype)
    free = np.zeros(total, dtype=np.bool_)
    ok = np.zeros(total, dtype=np.bool_)
    for k in range(n):
        x0, y0, x1, y1, s = roi[k, 0], roi[k, 1], roi[k, 2], roi[k, 3], step[k]
        w = (x1 - x0 + s - 1) // s
        o = offsets[k]
        for i in range((y1 - y0 + s - 1) // s):
            r = y0 + s * i
            for j in range(w):
                c = x0 + s * j
                v = depth[r, c]
                f = (zv[r] + zu[c]) * v
                q = o + i * w + j
                d[q] = v
                free[q] = f > limit_t
                ok[q] = v > dmin_t and v < dmax_t and free[q]
    sel = np.empty(total, dtype=np.int64)
    hist = np.zeros(1024, dtype=np.int64)
    mode0 = np.empty(n)
    for k in range(n):
        m = 0
        for q in range(offsets[k], offsets[k + 1]):
            if ok[q]:
                sel[m] = q
                m += 1
        mode0[k] = _mode_nb(d, sel, m, binv, bin_width, frac, hist)
    # near to far: depth bin of the mode, then the lower bottom edge, then the index (np.lexsort's order)
    order = np.arange(n)
    for a in range(1, n):  # insertion sort (n is a camera's boxes)
        k = order[a]
        b = a - 1
        while b >= 0:
            j = order[b]
            bj = np.floor(mode0[j] / bin_width) if np.isfinite(mode0[j]) else np.inf
            bk = np.floor(mode0[k] / bin_width) if np.isfinite(mode0[k]) else np.inf
            if bj < bk or (bj == bk and (-roi[j, 3] < -roi[k, 3] or (-roi[j, 3] == -roi[k, 3] and j < k))):
                break
            order[b + 1] = j
            b -= 1
        order[b + 1] = k
    claimed = np.zeros(total, dtype=np.bool_)
    tmp = np.empty(1, dtype=depth.dtype)
    for pos in range(n):
        k = order[pos]
        x0, y0, x1, y1, s = roi[k, 0], roi[k, 1], roi[k, 2], roi[k, 3], step[k]
        w = (x1 - x0 + s - 1) // s
        o, e = offsets[k], offsets[k + 1]
        any_nearer = False
        for p2 in range(pos):
            j = order[p2]
            if min(roi[j, 2], x1) > max(roi[j, 0], x0) and min(roi[j, 3], y1) > max(roi[j, 1], y0):
                any_nearer = True
                jx0, jy0, jx1, jy1, sj = roi[j, 0], roi[j, 1], roi[j, 2], roi[j, 3], step[j]
                wj = (jx1 - jx0 + sj - 1) // sj
                # the samples of k inside box j: rows i with jy0 <= y0 + s i < jy1, columns likewise
                i_lo = 0 if jy0 <= y0 else (jy0 - y0 + s - 1) // s
                i_hi = min((y1 - y0 + s - 1) // s, (jy1 - 1 - y0) // s + 1) if jy1 > y0 else 0
                c_lo = 0 if jx0 <= x0 else (jx0 - x0 + s - 1) // s
                c_hi = min(w, (jx1 - 1 - x0) // s + 1) if jx1 > x0 else 0
                for i in range(i_lo, i_hi):
                    base = offsets[j] + ((y0 + s * i - jy0) // sj) * wj
                    for jj in range(c_lo, c_hi):
                        px = x0 + s * jj
                        if out[base + (px - jx0) // sj]:
                            claimed[o + i * w + jj] = True
        mode = mode0[k]
        if any_nearer:
            m = 0
            for q in range(o, e):
                if ok[q] and not claimed[q]:
                    sel[m] = q
                    m += 1
            mode = _mode_nb(d, sel, m, binv, bin_width, frac, hist)
        if not np.isfinite(mode):
            for q in range(o, e):
                out[q] = False
            continue
        tmp[0] = max(mode - half[k], dmin64)  # float64 window, compared in the depth's dtype
        lo = tmp[0]
        tmp[0] = min(mode + half[k], dmax64)
        hi = tmp[0]
        for q in range(o, e):
            out[q] = d[q] >= lo and d[q] <= hi and free[q] and not claimed[q]


_mode_nb = _mode_of  # replaced by its jitted version in _compiled()


def segment_boxes(depth: Any, roi: Any, step: Any, zu: Any, zv: Any, consts: Any, consts64: Any, half: Any,
                  frac: float, offsets: Any) -> Any:
    """Flat masks of the depth segmenter for one camera (see :func:`_segment_boxes`). Needs numba."""
    out = np.zeros(int(offsets[-1]), dtype=np.bool_)
    ensure_compiled()[1](np.ascontiguousarray(depth), np.ascontiguousarray(roi, dtype=np.int64),
                         np.ascontiguousarray(step, dtype=np.int64), zu, zv, consts,
                         np.ascontiguousarray(consts64, dtype=np.float64),
                         np.ascontiguousarray(half, dtype=np.float64), float(frac), out,
                         np.ascontiguousarray(offsets, dtype=np.int64))
    return out
