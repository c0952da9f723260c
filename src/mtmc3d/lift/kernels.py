"""Compiled kernels of the DBSCAN stage (optional: numba, ``pip install mtmc3d[fast]``).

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

Measured (benchmarks/bench_scale.py core, ~12.6k voxels / ~70k eps-pairs per frame of 20 objects): see
docs/benchmarks/scale.md.
"""

from __future__ import annotations

import functools
import importlib.util
from typing import Any

import numpy as np
import numpy.typing as npt

#: numba is optional (``pip install mtmc3d[fast]``); it is imported on the first kernel call, not here (its
#: import takes ~0.4 s and ~70 MiB of shared libraries).
HAVE_NUMBA = importlib.util.find_spec("numba") is not None


@functools.cache
def _compiled() -> Any:
    """The jitted kernel: compiled on first use, then loaded from numba's on-disk cache (``cache=True``)."""
    import os

    import numba

    global _find_nb  # the kernel calls the union-find by this name; numba resolves it at compile time
    # numba caches beside this file, else in NUMBA_CACHE_DIR; without either (a read-only install) it
    # compiles once per process (~2 s) instead of failing
    cache = os.access(os.path.dirname(os.path.abspath(__file__)), os.W_OK) or bool(os.environ.get("NUMBA_CACHE_DIR"))
    jit = numba.njit(cache=cache, nogil=True)
    _find_nb = jit(_find)
    return jit(_dbscan_voxels)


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
                cell[i, k] = int(min(max(c, 0.0), float(span[k] - 1)))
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
    ensure_compiled()(np.ascontiguousarray(pv, dtype=np.float64), np.ascontiguousarray(wv, dtype=np.float64),
                      np.ascontiguousarray(bounds, dtype=np.int64), np.ascontiguousarray(eps, dtype=np.float64),
                      float(min_samples), int(objects[0]), int(objects[1]), density, label)


def ensure_compiled() -> Any:
    """Compile (or load) the kernel now; call once before using it from several threads."""
    if not HAVE_NUMBA:
        raise RuntimeError("mtmc3d.lift.kernels needs numba (pip install mtmc3d[fast])")
    return _compiled()
