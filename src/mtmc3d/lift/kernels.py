"""Compiled kernels of the lift stage (optional: numba, ``pip install mtmc3d[fast]``): the DBSCAN of the
voxel clouds and the depth segmenter.

:func:`dbscan_voxels` is the weighted DBSCAN of many objects' voxel clouds in one call, the same partition as
the numpy path of :func:`mtmc3d.lift.boxfit.select_clusters` (k-d tree pairs + vectorised union-find): a
voxel is core when the summed weight of its ``eps``-neighbourhood (itself included, distance <= eps)
reaches ``min_samples``; core voxels within ``eps`` of each other share a component, numbered by its
lowest voxel index; a non-core voxel with a core neighbour joins the component of its lowest-index core
neighbour; the others are noise (-1).

Neighbours come from a dense grid of cells of side ``eps`` per object over the bulk of its cloud (1st..99th
percentile per axis; points outside are clamped into the border cells, which keeps every pair within
``eps`` at most one cell apart); the voxels are counting-sorted by cell, so the 3 x 3 x 3 cells around a
voxel are 9 contiguous index ranges; the cell side doubles only while the grid would exceed
``max(4096, 32 n)`` cells (a tiny ``eps``). Cost O(n log n + cells + candidates), about 3.5x more
candidates than eps-pairs, all in compiled loops. The kernel releases the GIL (``nogil``), so the
Lifter runs two halves of the objects on two threads. Densities are summed in a different order than the
numpy path; with integer pixel weights (cameras at the reference resolution) the sums are exact and both
paths give the same bits, otherwise a voxel whose density is within rounding of ``min_samples`` may differ.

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
    """Import numba and compile both kernels for every signature the lift stage uses (they compile lazily
    otherwise, so a numba that imports but cannot compile would fail mid-run)."""
    try:
        dbscan, segmenter = ensure_compiled()
        pv, wv = np.zeros((2, 3)), np.ones(2)
        dbscan(pv, wv, np.array([0, 2]), np.array([0.1]), 1.0, 0, 1, np.empty(2), np.full(2, -1))
        for dt in (np.float32, np.float64):
            one = np.ones((2, 2), dtype=dt)
            segmenter(one, np.array([[0, 0, 2, 2]]), np.array([1]), np.zeros(2, dt), np.zeros(2, dt),
                      np.zeros(4, dt) + 0.1, np.array([0.1, 80.0, 0.2]), np.ones(1), 0.3, np.zeros(4, dtype=np.bool_),
                      np.array([0, 4]))
    except Exception as exc:
        log.warning("lift: the numba kernels are unavailable (%s); lift.kernels='auto' runs the numpy path", exc)
        return False, f"{type(exc).__name__}: {exc}"
    return True, ""


@functools.cache
def _compiled() -> tuple[Any, Any]:
    """The jitted kernels ``(dbscan, segmenter)``: compiled on first use, then loaded from numba's on-disk cache."""
    import os

    import numba

    global _find_nb, _mode_nb  # the kernels call these helpers by name; numba resolves them at compile time
    # numba caches beside this file, else in NUMBA_CACHE_DIR; without either (a read-only install) it
    # compiles once per process (a few seconds) instead of failing
    cache = os.access(os.path.dirname(os.path.abspath(__file__)), os.W_OK) or bool(os.environ.get("NUMBA_CACHE_DIR"))
    jit = numba.njit(cache=cache, nogil=True)
    _find_nb = jit(_find)
    _mode_nb = jit(_mode_of)
    return jit(_dbscan_voxels), jit(_segment_boxes)


def _find(parent: npt.NDArray[np.int64], i: int) -> int:  # pragma: no cover - compiled
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


_find_nb = _find  # replaced by its jitted version in _compiled()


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
        for k in range(3):
            col = np.sort(pv[a:b, k])
            lo[k] = col[cut]
            hi[k] = col[n - 1 - cut]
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


def ensure_compiled() -> tuple[Any, Any]:
    """Compile (or load) both kernels now: ``(dbscan, segmenter)``; call once before using them from several
    threads. Raises ImportError (no numba) or numba's error when a kernel does not compile."""
    if not HAVE_NUMBA:
        raise ImportError("mtmc3d.lift.kernels needs numba (pip install mtmc3d[fast])")
    return _compiled()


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
