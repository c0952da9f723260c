"""Compiled kernels of the lift's observe side (optional: numba, ``pip install mtmc3d[fast]``): the grouped
step quantiles of the single-view positions and the mask samples of a camera's views.

:func:`step_quantiles` is :func:`mtmc3d.lift.boxfit.grouped_step_quantiles` without its global ``lexsort``:
the values are grouped by a stable counting sort on the group index (the identity when already grouped) and
the cumulative weights summed sequentially in sorted order, as ``np.cumsum``; each quantile is the first
sorted value whose cumulative weight reaches ``q`` of its group's total (a binary search within the group,
which on non-decreasing cumulative weights finds the index ``np.searchsorted`` finds, clipped to the group).
A group of one weight (every single-view cloud: one stride per view) needs no sort, as its cumulative weights
do not depend on the order: the value of that rank comes from a quickselect (a -0.0 / 0.0 tie resolved in
index order, as the stable sort orders it); other groups are sorted by a stable merge sort. The same bits as
the numpy path for finite non-negative weights and values without NaN (the wrapper sends other inputs to
it). O(n) for one-weight groups, O(n log(n / groups)) otherwise.

:func:`camera_samples` is :func:`mtmc3d.lift.pointcloud.camera_samples` in one compiled call per camera: per
view the masked pixel count and :func:`~mtmc3d.lift.pointcloud.choose_stride`, the mean depth of the samples
(summed in order, as ``np.bincount``) and the spacing bound that may lower the stride, then the samples at
the final strides (every ``f``-th mask row and column where the mask is set and the depth, as float64, lies
strictly within ``(depth_min, depth_max)``; NaN fails), in view order and row-major within a view. The masks
are passed laid end to end (:func:`flat_camera_samples` takes them as the compiled depth segmenter laid them
out, :attr:`mtmc3d.lift.segment.MaskSet.flat`, with no Python step per view). O(mask cells).

:func:`group_sums` and :func:`projections` are the per-point steps of
:func:`mtmc3d.lift.boxfit.view_positions` around its quantiles, for clouds laid end to end: per cloud the
summed weights and weighted x and y (in point order from zero, as ``np.bincount`` sums), and each point's
coordinates along and across its cloud's line of sight (``(0 + x u_x) + y u_y``, the order ``np.einsum``
sums a row's two products in). O(points).

All are the numpy paths' compiled twins; the numpy paths stay the fallback (``lift.kernels = "numpy"`` or
no numba) and the test oracles (tests/test_lift_observe_kernels.py).
"""

from __future__ import annotations

import functools
import logging
import math
import os
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from mtmc3d.lift.kernels import _kth  # the quickselect both modules' kernels use

log = logging.getLogger(__name__)


def usable(mode: str) -> bool:
    """Whether these kernels run for ``lift.kernels = mode`` (as :func:`mtmc3d.lift.kernels.usable`, whose
    probe decides whether numba runs at all; these kernels compile on their own first use)."""
    from mtmc3d.lift.kernels import usable as lift_usable

    if not lift_usable(mode):
        return False
    ok, why = _probe()
    if not ok and mode == "numba":
        from mtmc3d.core.errors import ConfigError

        raise ConfigError(f"config lift.kernels: 'numba': the observe kernels are unavailable ({why})")
    return ok


@functools.cache
def _probe() -> tuple[bool, str]:
    """Compile (or load) both kernels for every signature used, once per process."""
    try:
        sq, cs, gs, pj = _compiled()
        one = np.ones(2)
        sq(one, one, np.zeros(2, dtype=np.int64), 1, np.array([0.5]), np.full((1, 1), np.nan))
        for dt in (np.float32, np.float64):
            cs(np.ones((2, 2), dtype=dt), np.ones(4, dtype=np.bool_), np.array([[0, 2, 2, 0, 0, 1, 1, 2]]),
               np.array([0.1]), 100.0, 0.1, 80.0)
        pts, w, per = np.ones((2, 3)), np.ones(2), np.array([2])
        gs(pts, w, per, np.zeros((3, 1)))
        pj(pts, per, np.ones((1, 2)), np.ones((1, 2)), np.empty(2), np.empty(2))
    except Exception as exc:
        log.warning("lift: the numba observe kernels are unavailable (%s); the numpy path runs", exc)
        return False, f"{type(exc).__name__}: {exc}"
    return True, ""


@functools.cache
def _compiled() -> tuple[Any, Any, Any, Any]:
    """The jitted kernels ``(step_quantiles, camera_samples, group_sums, projections)``, compiled on first use,
    then loaded from numba's on-disk cache (beside this file, else in NUMBA_CACHE_DIR; without either, compiled
    once per process)."""
    import numba

    global _select_nb  # the kernel calls it by name; numba resolves it at compile time (the lift's quickselect)
    cache = os.access(os.path.dirname(os.path.abspath(__file__)), os.W_OK) or bool(os.environ.get("NUMBA_CACHE_DIR"))
    jit = numba.njit(cache=cache, nogil=True)
    _select_nb = jit(_kth)
    return jit(_step_quantiles), jit(_camera_samples), jit(_group_sums), jit(_projections)


# ---------------------------------------------------------------------------------------- step quantiles
def _step_quantiles(values: Any, weights: Any, obj: Any, n: int, q: Any, out: Any) -> bool:  # pragma: no cover
    """In place: ``out`` (n, len(q)), pre-filled with NaN, the step quantiles of each non-empty group (see
    the module docstring; ``q`` without NaN). Returns False, writing nothing, where a value is NaN, a weight
    negative or not finite, the weights' total 1e300 or more (it keeps the cumulative weights finite: no NaN
    totals) or a group index outside ``0..n-1``."""
    m = values.shape[0]
    total = 0.0
    for i in range(m):
        wi = weights[i]
        if np.isnan(values[i]) or not (wi >= 0.0) or not np.isfinite(wi) or obj[i] < 0 or obj[i] >= n:
            return False
        total += wi
    if m and not total < 1e300:
        return False
    counts = np.zeros(n, dtype=np.int64)
    grouped = True  # obj non-decreasing: the stable grouping is the identity
    for i in range(m):
        counts[obj[i]] += 1
        if i and obj[i] < obj[i - 1]:
            grouped = False
    start = np.zeros(n + 1, dtype=np.int64)
    for g in range(n):
        start[g + 1] = start[g] + counts[g]
    perm = np.arange(m)
    if not grouped:  # stable counting sort by group
        fill = start[:n].copy()
        for i in range(m):
            perm[fill[obj[i]]] = i
            fill[obj[i]] += 1
    acc = 0.0
    for g in range(n):
        a, b = start[g], start[g + 1]
        if b == a:
            continue
        size = b - a
        vals = np.empty(size)
        for k in range(size):
            vals[k] = values[perm[a + k]]
        w0 = weights[perm[a]]
        same = True
        for k in range(1, size):
            if weights[perm[a + k]] != w0:
                same = False
                break
        cw = np.empty(size)
        if same:  # one weight: the cumulative weights do not depend on the order, the sorted values suffice
            for k in range(size):
                acc = acc + w0
                cw[k] = acc
            base = cw[0] - w0
            sv = vals  # selected in place below (quickselect), no sort
        else:
            o = np.argsort(vals, kind="mergesort")  # stable: ties keep increasing index, as lexsort
            for k in range(size):
                acc = acc + weights[perm[a + o[k]]]
                cw[k] = acc
            base = cw[0] - weights[perm[a + o[0]]]
            sv = vals[o]
        total = cw[size - 1] - base
        for j in range(q.shape[0]):
            t = base + q[j] * total
            lo, hi = 0, size  # first index with cw >= t (size if none), clipped to the group
            while lo < hi:
                mid = (lo + hi) // 2
                if cw[mid] < t:
                    lo = mid + 1
                else:
                    hi = mid
            r = lo if lo < size else size - 1
            x = _select_nb(sv, r) if same else sv[r]
            if same and x == 0.0:  # -0.0 and 0.0 tie: the stable order (increasing index) picks the sign
                below = 0
                for k in range(size):
                    if values[perm[a + k]] < 0.0:
                        below += 1
                c = 0
                for k in range(size):
                    if values[perm[a + k]] == 0.0:
                        if c == r - below:
                            x = values[perm[a + k]]
                            break
                        c += 1
            out[g, j] = x
    return True


_select_nb = _kth  # replaced by its jitted version in _compiled()


def step_quantiles(values: npt.NDArray[np.float64], weights: npt.NDArray[np.float64], obj: npt.NDArray[np.intp],
                   n: int, q: npt.NDArray[np.float64]) -> npt.NDArray[np.float64] | None:
    """(n, len(q)) :func:`mtmc3d.lift.boxfit.grouped_step_quantiles` by the compiled kernel, or None where the
    inputs are outside what it reproduces bit for bit (NaN values or quantiles, negative or non-finite weights
    or a total near overflow, groups outside ``0..n-1``): the caller runs the numpy path then. Needs numba."""
    values = np.ascontiguousarray(values, dtype=np.float64)
    weights = np.ascontiguousarray(weights, dtype=np.float64)
    obj = np.ascontiguousarray(obj, dtype=np.int64)
    q = np.ascontiguousarray(q, dtype=np.float64)
    if np.isnan(q).any():
        return None
    out = np.full((n, q.shape[0]), np.nan)
    # the kernel checks the other inputs first (one pass) and declines where they are outside what it takes
    if not _compiled()[0](values, weights, obj, int(n), q, out):
        return None
    return out


# ---------------------------------------------------------------------------------------- camera samples
def _camera_samples(depth: Any, masks: Any, meta: Any, spacing: Any, fx: float, depth_min: float,
                    depth_max: float) -> Any:  # pragma: no cover - compiled
    """:func:`mtmc3d.lift.pointcloud.camera_samples` of the views ``meta`` (rows: mask offset in ``masks``, mask
    height, mask width, x0, y0, mask step, base stride, pixel cap) with spacing bounds ``spacing``: returns
    ``(rows, cols, z, counts, f)``, ``f`` the stride of each view."""
    nv = meta.shape[0]
    f = np.empty(nv, dtype=np.int64)
    for a in range(nv):  # choose_stride
        off, mh, mw, base, cap = meta[a, 0], meta[a, 1], meta[a, 2], meta[a, 6], meta[a, 7]
        npx = 0
        for q in range(off, off + mh * mw):
            if masks[q]:
                npx += 1
        s = max(base, 1)
        if cap > 0 and npx > cap * s * s:
            s = max(s, int(math.ceil(math.sqrt(npx / cap))))
        f[a] = s
    counts = np.zeros(nv, dtype=np.int64)
    for a in range(nv):  # the spacing bound: the mean depth of the samples at f (summed in order, as bincount)
        if not (f[a] > meta[a, 6] and np.isfinite(spacing[a])):
            continue
        off, mh, mw, x0, y0, es = meta[a, 0], meta[a, 1], meta[a, 2], meta[a, 3], meta[a, 4], meta[a, 5] * f[a]
        fa = f[a]
        zsum = 0.0
        n = 0
        ii = 0
        for i in range(0, mh, fa):
            jj = 0
            for j in range(0, mw, fa):
                if masks[off + i * mw + j]:
                    zz = np.float64(depth[y0 + es * ii, x0 + es * jj])
                    if zz > depth_min and zz < depth_max:
                        zsum += zz
                        n += 1
                jj += 1
            ii += 1
        if n > 0:
            zm = zsum / max(n, 1)
            fm = max(meta[a, 6], int(min(spacing[a] * fx / (meta[a, 5] * zm), 2.0**62)))
            if fm < fa:
                f[a] = fm
    cells = 0
    for a in range(nv):
        cells += ((meta[a, 1] + f[a] - 1) // f[a]) * ((meta[a, 2] + f[a] - 1) // f[a])
    rows = np.empty(cells, dtype=np.int64)
    cols = np.empty(cells, dtype=np.int64)
    z = np.empty(cells, dtype=np.float64)
    k = 0
    for a in range(nv):  # the samples at the final strides, in view order, row-major within a view
        off, mh, mw, x0, y0 = meta[a, 0], meta[a, 1], meta[a, 2], meta[a, 3], meta[a, 4]
        fa = f[a]
        es = meta[a, 5] * fa
        k0 = k
        ii = 0
        for i in range(0, mh, fa):
            jj = 0
            for j in range(0, mw, fa):
                if masks[off + i * mw + j]:
                    y = y0 + es * ii
                    x = x0 + es * jj
                    zz = np.float64(depth[y, x])
                    if zz > depth_min and zz < depth_max:
                        rows[k] = y
                        cols[k] = x
                        z[k] = zz
                        k += 1
                jj += 1
            ii += 1
        counts[a] = k - k0
    return rows[:k], cols[:k], z[:k], counts, f


def camera_samples(depth: npt.NDArray[np.floating], roi: list[list[int]], masks: Sequence[npt.NDArray[np.bool_]],
                   steps: list[int], views: Sequence[int], max_pixels: Sequence[int], max_spacing: Sequence[float],
                   fx: float, stride: int, depth_min: float, depth_max: float
                   ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.float64],
                              npt.NDArray[np.int64], npt.NDArray[np.float64]] | None:
    """:func:`mtmc3d.lift.pointcloud.camera_samples` by the compiled kernel (2-D float32/64 depth): the same
    ``(rows, cols, z, counts, weight)``; None where the inputs are outside what it reproduces (a mask that
    does not match its crop, a crop starting outside the image, a huge pixel cap): the caller runs the numpy
    path then. Needs numba."""
    H, W = depth.shape
    nv = len(views)
    meta = np.zeros((nv, 8), dtype=np.int64)
    parts = []
    off = 0
    for a, r in enumerate(views):
        x0, y0, x1, y1 = roi[r]
        s = steps[r]
        mk = masks[r]
        mh, mw = mk.shape
        cap = int(max_pixels[a])
        if (x0 < 0 or y0 < 0 or s < 1 or cap > 2**31 or mh != len(range(*slice(y0, y1, s).indices(H)))
                or mw != len(range(*slice(x0, x1, s).indices(W)))):
            return None
        meta[a] = (off, mh, mw, x0, y0, s, -(-int(stride) // s), cap)
        if mh * mw:
            parts.append(mk.ravel())
            off += mh * mw
    flat = np.concatenate(parts) if parts else np.zeros(0, dtype=np.bool_)
    sp = np.asarray(max_spacing, dtype=np.float64).reshape(nv)
    rows, cols, z, counts, f = _compiled()[1](np.ascontiguousarray(depth), np.ascontiguousarray(flat, dtype=np.bool_),
                                              meta, sp, float(fx), float(depth_min), float(depth_max))
    eff = (meta[:, 5] * f).astype(np.float64)
    return rows, cols, z, counts, eff * eff


def flat_camera_samples(depth: npt.NDArray[np.floating], roi: npt.NDArray[np.int64], flat: npt.NDArray[np.bool_],
                        offsets: npt.NDArray[np.int64], steps: npt.NDArray[np.int64], views: Sequence[int],
                        max_pixels: Sequence[int], max_spacing: Sequence[float], fx: float, stride: int,
                        depth_min: float, depth_max: float
                        ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64], npt.NDArray[np.float64],
                                   npt.NDArray[np.int64], npt.NDArray[np.float64]] | None:
    """:func:`camera_samples` of masks laid end to end in ``flat`` (mask ``k`` at ``offsets[k]:offsets[k +
    1]``, row-major on the grid of crop ``roi[k]`` (N, 4) at step ``steps[k]``): no per-view Python; the same
    result, or None where a crop or a cap is outside what the kernel takes (the caller lays the masks out
    again then)."""
    H, W = depth.shape
    v = np.asarray(views, dtype=np.intp).reshape(-1)
    nv = v.shape[0]
    r = np.asarray(roi, dtype=np.int64).reshape(-1, 4)[v]
    s = np.asarray(steps, dtype=np.int64).reshape(-1)[v]
    cap = np.asarray(max_pixels, dtype=np.int64).reshape(nv)
    x0, y0, x1, y1 = r[:, 0], r[:, 1], r[:, 2], r[:, 3]
    if not np.all((x0 >= 0) & (y0 >= 0) & (s >= 1) & (cap <= 2**31) & (x1 >= x0) & (y1 >= y0)
                  & (x1 <= W) & (y1 <= H)):
        return None
    meta = np.empty((nv, 8), dtype=np.int64)
    meta[:, 0] = np.asarray(offsets, dtype=np.int64)[v]
    meta[:, 1] = -(-(y1 - y0) // s)
    meta[:, 2] = -(-(x1 - x0) // s)
    if np.any(meta[:, 1] * meta[:, 2] != np.asarray(offsets)[v + 1] - meta[:, 0]):
        return None
    meta[:, 3], meta[:, 4], meta[:, 5] = x0, y0, s
    meta[:, 6] = -(-int(stride) // s)
    meta[:, 7] = cap
    sp = np.asarray(max_spacing, dtype=np.float64).reshape(nv)
    rows, cols, z, counts, f = _compiled()[1](np.ascontiguousarray(depth), np.ascontiguousarray(flat, dtype=np.bool_),
                                              meta, sp, float(fx), float(depth_min), float(depth_max))
    eff = (meta[:, 5] * f).astype(np.float64)
    return rows, cols, z, counts, eff * eff


# ------------------------------------------------------------------------------- single-view positions
def _group_sums(pts: Any, w: Any, per: Any, out: Any) -> None:  # pragma: no cover - compiled
    """In place, ``out`` (3, n) zeros: per cloud (``per`` points each, laid end to end) the summed weights
    ``w`` and weighted x and y of ``pts`` (m, >= 2), each summed in point order (as ``np.bincount``)."""
    i = 0
    for g in range(per.shape[0]):
        for _ in range(per[g]):
            wi = w[i]
            out[0, g] += wi
            out[1, g] += wi * pts[i, 0]
            out[2, g] += wi * pts[i, 1]
            i += 1


def _projections(pts: Any, per: Any, u: Any, v: Any, a: Any, b: Any) -> None:  # pragma: no cover - compiled
    """In place: ``a``, ``b`` (m,) the xy of ``pts`` dotted with their cloud's ``u`` and ``v`` (n, 2), as
    ``np.einsum("ij,ij->i")`` sums them: ``(0 + x u_0) + y u_1``."""
    i = 0
    for g in range(per.shape[0]):
        u0, u1, v0, v1 = u[g, 0], u[g, 1], v[g, 0], v[g, 1]
        for _ in range(per[g]):
            x, y = pts[i, 0], pts[i, 1]
            a[i] = (0.0 + x * u0) + y * u1
            b[i] = (0.0 + x * v0) + y * v1
            i += 1


def group_sums(pts: npt.NDArray[np.float64], w: npt.NDArray[np.float64], per: npt.NDArray[np.int64]
               ) -> npt.NDArray[np.float64]:
    """(3, n) per cloud the summed weight, weighted x and weighted y of the clouds laid end to end in ``pts``
    (m, >= 2) with weights ``w`` (m,), ``per`` (n,) points each: the bits of ``np.bincount`` of the clouds'
    index with weights ``w``, ``w * x``, ``w * y``. Needs numba."""
    out = np.zeros((3, per.shape[0]))
    _compiled()[2](np.ascontiguousarray(pts, dtype=np.float64), np.ascontiguousarray(w, dtype=np.float64),
                   np.ascontiguousarray(per, dtype=np.int64), out)
    return out


def projections(pts: npt.NDArray[np.float64], per: npt.NDArray[np.int64], u: npt.NDArray[np.float64],
                v: npt.NDArray[np.float64]) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """(m,) twice: the xy of the clouds' points ``pts`` (m, >= 2; ``per`` (n,) points per cloud) along ``u`` and
    ``v`` (n, 2) of their cloud, the bits of ``np.einsum("ij,ij->i", pts[:, :2], u[cloud])``. Needs numba."""
    m = pts.shape[0]
    a, b = np.empty(m), np.empty(m)
    _compiled()[3](np.ascontiguousarray(pts, dtype=np.float64), np.ascontiguousarray(per, dtype=np.int64),
                   np.ascontiguousarray(u, dtype=np.float64), np.ascontiguousarray(v, dtype=np.float64), a, b)
    return a, b
