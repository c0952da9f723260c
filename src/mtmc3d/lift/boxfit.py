"""Point cloud -> 3D box (paper section "Point Cloud to 3D Bounding Box").

1. DBSCAN with a per-class ``eps`` and ``min_samples`` (weighted: a point is a core point when the summed
   weight of its ``eps``-neighbourhood, itself included, reaches ``min_samples``; weights are pixel counts
   of voxels / strides so a downsampled cloud clusters like the full one).
2. The cluster with the largest total weight is the object.
3. xy centre = weighted mean of the cluster; extents = (p95 - p5) of the cluster along the box's own local
   X (-> w) and Y (-> l) axes for the box's yaw (AIC25 convention: w along local X); height = max z;
   z centre = height / 2.
4. If the volume is outside ``[alpha_lower, alpha_upper] x`` class mean volume, the size becomes the class
   mean size (centre xy kept).

One production path, for all objects of a frame at once (:func:`select_clusters`): the clouds are merged
into voxels (one ``np.unique`` over (object, voxel) keys; weights summed, positions weight-averaged), the
voxels of every object labelled by DBSCAN, the largest cluster of every object chosen by one ``bincount``
and its points (those of its voxels) measured in one pass (:func:`box_quantiles_many`; with the compiled
kernels its numba twin, :func:`mtmc3d.lift.kernels.box_quantiles`, the same bits). The voxels are
labelled by the numpy path (the ``eps``-pairs from one k-d tree per object, ``cKDTree.query_pairs``;
weighted neighbourhood sums with ``np.bincount``; connected components of the core-core graph by a
vectorised union-find, :func:`connected_labels`; each border voxel joined to the cluster of its lowest-index
core neighbour; the queries release the GIL, so with a ``pool`` half of the objects' queries run in a helper
thread) or by its compiled twin, the numba kernel (:mod:`mtmc3d.lift.kernels`, same partition, also split
over two threads). Cost: O(n log n + pairs). The per-object reference implementations (DBSCAN by pairs or
by scikit-learn, the largest cluster, extents and the size gate of one object) are the test oracles of
tests/lift_oracles.py, which the batched path equals (tests/test_lift_fastpaths.py).

Speed: the tracker core of benchmarks/bench_scale.py, docs/benchmarks/scale.md.
"""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

from mtmc3d.core.types import FloatArray, IntArray
from mtmc3d.lift.pointcloud import Clouds, group_rows


def connected_labels(n: int, i: npt.NDArray[np.integer], j: npt.NDArray[np.integer]) -> npt.NDArray[np.integer]:
    """Connected components of an undirected graph on ``n`` nodes with edges ``(i[k], j[k])``: (n,) labels,
    each the lowest node index of its component. Vectorised hook-and-compress (union-find): hook every
    edge's larger root onto the smaller, then pointer-jump until every node points at its root; repeat
    until no edge joins two roots. A few iterations for DBSCAN graphs; ~4x faster than building a
    ``scipy.sparse`` matrix for ``csgraph.connected_components`` at a few thousand edges."""
    dt = np.int32 if n < 2**31 else np.int64  # half the memory traffic of int64 indices
    lab = np.arange(n, dtype=dt)
    i, j = i.astype(dt, copy=False), j.astype(dt, copy=False)
    li, lj = i, j  # the first round's roots are the nodes themselves
    while True:
        diff = li != lj
        if not np.any(diff):
            return lab
        if not np.all(diff):  # edges inside one tree stay inside one tree (trees only merge): drop them
            i, j, li, lj = i[diff], j[diff], li[diff], lj[diff]
        np.minimum.at(lab, np.maximum(li, lj), np.minimum(li, lj))
        while True:
            nxt = lab[lab]
            if np.array_equal(nxt, lab):
                break
            lab = nxt
        li, lj = lab[i], lab[j]


def weighted_quantile(values: FloatArray, weights: FloatArray, q: npt.ArrayLike) -> FloatArray:
    """Weighted quantiles (q in [0, 1]) of (n,) values; linear interpolation of the weighted CDF at the
    weight midpoints, which equals ``np.percentile`` for equal weights."""
    order = np.argsort(values, kind="stable")
    v = values[order]
    w = weights[order]
    cw = np.cumsum(w)
    total = cw[-1]
    if v.shape[0] == 1 or total <= 0:
        return np.full(np.shape(q), v[0] if v.size else np.nan)
    pos = (cw - 0.5 * w - 0.5 * w[0]) / (total - 0.5 * w[0] - 0.5 * w[-1])
    return np.interp(q, pos, v)


@dataclass(frozen=True)
class ClusterStats:
    """What is known about an object's cluster before its yaw is fixed.

    Attributes:
        points: (m, 3) world points of the selected cluster; weights: (m,).
        centre_xy: (2,) weighted mean xy (m).
        height: box height (m), the ``height_percentile`` of the cluster's z (paper: max).
    """

    points: FloatArray
    weights: FloatArray
    centre_xy: FloatArray
    height: float


def select_clusters(points: FloatArray, weights: FloatArray, obj: npt.NDArray[np.intp], n_obj: int, *,
                    voxel: float, eps: FloatArray, min_samples: float, height_percentile: float = 100.0,
                    pool: Executor | None = None, compiled: bool = False, anchor: FloatArray | None = None,
                    radius: FloatArray | None = None) -> list[ClusterStats | None]:
    """Voxels, weighted DBSCAN, the largest cluster and its centre and height, for many objects at once.

    Args:
        points: (N, 3) world points of all objects; weights: (N,); obj: (N,) object index in ``[0, n_obj)``,
            each object's points contiguous and in ascending object order (as concatenated per object).
        voxel: voxel side (m), > 0.
        eps: (n_obj,) DBSCAN radius of each object (m).
        pool: an executor for a second thread: the k-d tree queries (or the compiled kernel) of half of the
            objects run there (both release the GIL); the result does not depend on it.
        compiled: label the voxels with the numba kernel (:mod:`mtmc3d.lift.kernels`) instead of the k-d
            tree + union-find numpy path (same partition; see the kernel's note on density rounding); the voxels
            themselves and the selected clusters' points then also come from kernels (``voxelize``: a hash table
            per object instead of the ``np.unique`` of all keys; ``gather_clusters``: one pass instead of the
            boolean gathers and ``bincount`` sums; both the same bits as the numpy path).
        anchor, radius: (n_obj, 2) and (n_obj,): where given, an object's clusters whose weighted mean xy lies
            within ``radius`` of ``anchor`` (the track's multi-camera position) come first, the largest of
            them; only without any, the largest of all (a box's cloud that took in more of an occluder or of
            the background than of the object keeps the object). NaN radius = no preference.

    Returns ``n_obj`` cluster statistics (``None`` = no cluster), equal to ``voxel_downsample`` and
    ``select_cluster(..., fine=...)`` of each object (tests/lift_oracles.py): the voxels of each object come in the
    same (lexicographic) order, the eps-pairs come from one k-d tree per object, and density, components, border
    assignment and the largest cluster are computed for all objects together (one ``np.unique``, ``bincount`` and
    union-find), so the per-object Python work is the tree query only. Only the floating-point summation order of
    the centre differs (a few ulp).
    """
    out: list[ClusterStats | None] = [None] * n_obj
    n = points.shape[0]
    if n == 0:
        return out
    vox = None
    if compiled and np.all(obj[1:] >= obj[:-1]):  # the kernel's voxels (the same), unless it declines
        from mtmc3d.lift.kernels import voxelize

        vox = voxelize(points, weights, np.searchsorted(obj, np.arange(n_obj + 1)), voxel)
    if vox is not None:
        inv, vobj, wv, pv = vox
        m = vobj.shape[0]
    else:
        # voxels: one np.unique over (object, voxel) keys -> voxel order = (object, lexicographic key)
        keys = [obj.astype(np.int64)]
        for k in range(3):  # per axis on contiguous columns (faster than (N, 3) reductions)
            key = np.floor(points[:, k] / voxel).astype(np.int64)
            key -= key.min()
            keys.append(key)
        inv, vobj = group_rows(keys)
        m = vobj.shape[0]
        wv = np.bincount(inv, weights=weights, minlength=m)
        pv = np.empty((m, 3))
        for k in range(3):
            pv[:, k] = np.bincount(inv, weights=weights * points[:, k], minlength=m) / wv
    bounds = np.searchsorted(vobj, np.arange(n_obj + 1))
    density, label = (_voxel_labels_compiled if compiled else _voxel_labels)(pv, wv, bounds, eps, min_samples, pool)
    core = density >= min_samples
    if not np.any(core):
        return out
    # largest cluster of each object by total weight (ties -> the lowest root, i.e. lowest core voxel)
    ok = label >= 0
    totals = np.bincount(label[ok], weights=wv[ok], minlength=m)
    roots = np.flatnonzero(core & (label == np.arange(m)))
    robj = vobj[roots]
    near = np.ones(roots.size, dtype=bool)
    if anchor is not None and radius is not None and roots.size:
        lw = wv[ok] / totals[label[ok]]  # each voxel's share of its cluster
        cxy = np.stack([np.bincount(label[ok], weights=lw * pv[ok, k], minlength=m)[roots] for k in (0, 1)], axis=1)
        with np.errstate(invalid="ignore"):
            near = ~(np.hypot(*(cxy - anchor[robj]).T) > radius[robj])
    order = np.lexsort((roots, -totals[roots], ~near, robj))
    firsts = order[np.r_[True, robj[order][1:] != robj[order][:-1]]]
    best = np.full(n_obj, -1, dtype=np.int64)
    best[robj[firsts]] = roots[firsts]
    sel_v = ok & (label == best[vobj])
    if vox is not None:  # the selected voxels' points and their sums in one pass (the same bits)
        from mtmc3d.lift.kernels import gather_clusters

        p, w, fb, (wsum, cx, cy) = gather_clusters(points, weights, obj, inv, sel_v, n_obj)
    else:
        keep = sel_v[inv]
        fobj = obj[keep]
        p, w = points[keep], weights[keep]
        fb = np.searchsorted(fobj, np.arange(n_obj + 1))
        wsum = np.bincount(fobj, weights=w, minlength=n_obj)
        cx = np.bincount(fobj, weights=w * p[:, 0], minlength=n_obj)
        cy = np.bincount(fobj, weights=w * p[:, 1], minlength=n_obj)
    for t in np.flatnonzero(best >= 0).tolist():
        a, b = int(fb[t]), int(fb[t + 1])
        z = p[a:b, 2]
        h = float(z.max()) if height_percentile >= 100.0 else float(
            weighted_quantile(z, w[a:b], height_percentile / 100))
        out[t] = ClusterStats(points=p[a:b], weights=w[a:b], centre_xy=np.array([cx[t], cy[t]]) / wsum[t], height=h)
    return out


def _voxel_labels(pv: FloatArray, wv: FloatArray, bounds: IntArray, eps: FloatArray, min_samples: float,
                  pool: Executor | None) -> tuple[FloatArray, IntArray]:
    """Weighted DBSCAN of each object's voxels ``pv[bounds[t]:bounds[t + 1]]`` (numpy path): ``(density (m,),
    label (m,))``, labels = the global index of the component's lowest core voxel, -1 = noise."""
    m = pv.shape[0]
    n_obj = bounds.shape[0] - 1
    # eps-pairs from one k-d tree per object; the density, core flags and the core-core / border edges of
    # each object from its own (small, cache-resident) pair arrays; global voxel indices in int32
    density = np.empty(m)
    ei, ej, bp, bc = [], [], [], []
    bl = bounds.tolist()
    epl = np.asarray(eps, dtype=np.float64).tolist()
    if pool is not None and n_obj > 1:  # the tree queries release the GIL: the objects in two halves by voxels
        cut = int(np.searchsorted(bounds, bl[-1] / 2))
        half = pool.submit(_object_pairs, pv, bl, epl, range(cut, n_obj))
        pairs = _object_pairs(pv, bl, epl, range(cut)) + half.result()
    else:
        pairs = _object_pairs(pv, bl, epl, range(n_obj))
    for t in range(n_obj):
        a, b = bl[t], bl[t + 1]
        wo = wv[a:b]
        if b - a < 2:
            density[a:b] = wo
            continue
        pr = pairs[t]
        pi, pj = pr[:, 0], pr[:, 1]
        d = wo + np.bincount(pi, weights=wo[pj], minlength=b - a) + np.bincount(pj, weights=wo[pi], minlength=b - a)
        density[a:b] = d
        co = d >= min_samples
        if not pr.size or not np.any(co):
            continue
        ci, cj = co[pi], co[pj]
        cc = ci & cj
        ei.append((pi[cc] + a).astype(np.int32))
        ej.append((pj[cc] + a).astype(np.int32))
        bi, bj = cj & ~ci, ci & ~cj  # border endpoint i (core j), border endpoint j (core i)
        if np.any(bi) or np.any(bj):
            bp.append(np.concatenate([pi[bi], pj[bj]]).astype(np.int32) + a)
            bc.append(np.concatenate([pj[bi], pi[bj]]).astype(np.int32) + a)
    core = density >= min_samples
    if not np.any(core):
        return density, np.full(m, -1, dtype=np.int64)
    i = np.concatenate(ei) if ei else np.zeros(0, np.int32)
    j = np.concatenate(ej) if ej else np.zeros(0, np.int32)
    root = connected_labels(m, i, j)  # lowest voxel index of the component (within one object)
    label = np.where(core, root, -1).astype(np.int64)
    # border voxels: non-core with a core neighbour -> component of the lowest-index core neighbour
    if bp:
        cand_p, cand_c = np.concatenate(bp), np.concatenate(bc)
        order = np.lexsort((cand_c, cand_p))
        cand_p, cand_c = cand_p[order], cand_c[order]
        first = np.r_[True, cand_p[1:] != cand_p[:-1]]
        label[cand_p[first]] = root[cand_c[first]]
    return density, label


def _voxel_labels_compiled(pv: FloatArray, wv: FloatArray, bounds: IntArray, eps: FloatArray, min_samples: float,
                           pool: Executor | None) -> tuple[FloatArray, IntArray]:
    """:func:`_voxel_labels` by the compiled kernel (:func:`mtmc3d.lift.kernels.dbscan_voxels`); with a pool,
    the objects in two halves by voxel count on two threads (the kernel releases the GIL)."""
    from mtmc3d.lift.kernels import dbscan_voxels, ensure_compiled

    ensure_compiled()  # before two threads use it
    m = pv.shape[0]
    n_obj = bounds.shape[0] - 1
    density = np.empty(m)
    label = np.full(m, -1, dtype=np.int64)
    pv = np.ascontiguousarray(pv)
    eps = np.asarray(eps, dtype=np.float64)
    if pool is not None and n_obj > 1:
        cut = int(np.searchsorted(bounds, bounds[-1] / 2))
        half = pool.submit(dbscan_voxels, pv, wv, bounds, eps, min_samples, (cut, n_obj), density, label)
        dbscan_voxels(pv, wv, bounds, eps, min_samples, (0, cut), density, label)
        half.result()
    else:
        dbscan_voxels(pv, wv, bounds, eps, min_samples, (0, n_obj), density, label)
    return density, label


def _object_pairs(pv: FloatArray, bounds: list[int], eps: list[float], objects: range) -> list[npt.NDArray[np.intp]]:
    """The ``eps[t]``-pairs (local indices) of the voxels ``pv[bounds[t]:bounds[t + 1]]`` of each object ``t``."""
    out = []
    for t in objects:
        a, b = bounds[t], bounds[t + 1]
        if b - a < 2:
            out.append(np.zeros((0, 2), dtype=np.intp))
            continue
        # an unbalanced tree (midpoint splits) builds ~2x faster and finds the same pairs
        out.append(cKDTree(pv[a:b], balanced_tree=False).query_pairs(eps[t], output_type="ndarray"))
    return out


def box_extents_many(stats: Sequence[ClusterStats], yaw: npt.ArrayLike, *, low: float = 5.0, high: float = 95.0,
                     centre: str = "mean") -> tuple[FloatArray, FloatArray]:
    """Extents ``(w, l)`` along the box's local X / Y and the xy centre of many clusters in one vectorised pass:
    ``(centre_xy (n, 2), wl (n, 2))`` for ``stats[k]`` at ``yaw[k]`` (rad); ``centre = "mean"`` keeps the cluster
    mean (paper), ``"midrange"`` the middle of the percentile interval along each local axis. Only the sorts stay
    per cluster; the interpolation follows ``np.interp``. Equal to the per-cluster function up to floating-point
    rounding (the weight cumsum runs over all clusters; oracle: ``box_extents`` in tests/lift_oracles.py)."""
    cxy, wl, _ = box_quantiles_many(stats, yaw, low=low, high=high, centre=centre)
    return cxy, wl


def box_quantiles_many(stats: Sequence[ClusterStats], yaw: npt.ArrayLike, *, low: float = 5.0,
                       high: float = 95.0, centre: str = "mean", compiled: bool = False
                       ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """:func:`box_extents_many` and the quantiles it measured: ``(centre_xy (n, 2), wl (n, 2), q (n, 2, 2))``
    with ``q[k, axis] = (low, high)`` percentile of cluster ``k`` along local X (axis 0) and Y (axis 1), in
    metres from its mean centre ``stats[k].centre_xy`` (the input of :func:`surface_centres`). ``compiled``
    interpolates them with the numba kernel (:func:`mtmc3d.lift.kernels.box_quantiles`: after numpy's sorts,
    all clusters in one call, the same bits)."""
    n = len(stats)
    if n == 0:
        return np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 2, 2))
    counts = np.array([st.points.shape[0] for st in stats], dtype=np.int64)
    obj = np.repeat(np.arange(n), counts)
    p = np.concatenate([st.points for st in stats])  # whole rows: a copy of contiguous blocks
    w = np.concatenate([st.weights for st in stats]).astype(np.float64, copy=False)
    cxy = np.array([st.centre_xy for st in stats], dtype=np.float64).reshape(n, 2)
    yaw = np.asarray(yaw, dtype=np.float64).reshape(n)
    c, s = np.cos(yaw), np.sin(yaw)
    d0, d1 = p[:, 0] - cxy[:, 0][obj], p[:, 1] - cxy[:, 1][obj]  # per column: 1-D gathers
    co, so = c[obj], s[obj]
    lx = d0 * co + d1 * so
    ly = -d0 * so + d1 * co
    bounds = np.r_[0, np.cumsum(counts)]
    q = np.array([low, high]) / 100.0
    if compiled and np.all(counts > 0):
        from mtmc3d.lift.kernels import box_quantiles, box_quantiles_exact

        x = np.stack([lx, ly])
        qxy = box_quantiles_exact(x, w, bounds, q)  # by selection where the weights' sums are exact
        if qxy is None:
            order = np.empty(x.shape, dtype=np.int64)
            b = bounds.tolist()
            for g in range(n):  # numpy's sorts; the kernel makes them stable where values tie
                order[0, b[g]:b[g + 1]] = np.argsort(lx[b[g]:b[g + 1]])
                order[1, b[g]:b[g + 1]] = np.argsort(ly[b[g]:b[g + 1]])
            qxy = box_quantiles(x, order, w, bounds, q)
        qx, qy = qxy[:, 0], qxy[:, 1]
    else:
        qx = _grouped_quantiles(lx, w, obj, bounds, q)
        qy = _grouped_quantiles(ly, w, obj, bounds, q)
    wl = np.stack([qx[:, 1] - qx[:, 0], qy[:, 1] - qy[:, 0]], axis=1)
    xy = cxy.copy()
    if centre == "midrange":
        mx, my = 0.5 * (qx[:, 0] + qx[:, 1]), 0.5 * (qy[:, 0] + qy[:, 1])
        xy += np.stack([mx * c - my * s, mx * s + my * c], axis=1)
    return xy, wl, np.stack([qx, qy], axis=1)


def surface_centres(mean_xy: FloatArray, yaw: FloatArray, q: FloatArray, size_wl: FloatArray,
                    view_xy: FloatArray, view_weight: FloatArray, view_obj: npt.NDArray[np.intp],
                    view_far: npt.NDArray[np.bool_] | None = None,
                    view_cut: FloatArray | None = None, surface_depth: FloatArray | None = None) -> FloatArray:
    """(n, 2) box centres that account for where the cameras look from (``lift.xy_centre = "surface"``).

    A depth camera sees only the faces of an object that face it, so along a box axis on which the cloud
    is shorter than the box's side ``s`` the visible points mark the near face: the centre lies ``s / 2``
    beyond it, away from the cameras. Along each local axis the centre is the midrange when the cloud spans
    at least ``s``; otherwise ``a (lo + s/2) + (1 - a) (hi - s/2)``, where ``a = (1 - m) / 2`` and ``m`` is the
    weighted mean component, along the axis, of the unit horizontal directions from the cluster to the
    cameras that saw it (negative = cameras on the low side): a camera looking along the axis moves the
    centre by the full amount, one looking across it not at all. A view that shows the object's far part
    (``view_far``: a low rigid object cut at the image bottom, :attr:`LiftConfig.fit_bottom_cut`) counts as seen
    from the opposite side; a view cut at a side image border (``view_cut``: the floor direction of the cut
    side, :attr:`LiftConfig.fit_truncated`) adds that direction's component, the object going on beyond the
    border, to ``-m`` (clipped to [-1, 1]). Cost O(n + views).

    Args:
        mean_xy: (n, 2) cluster means (world m); yaw: (n,) box yaw (rad).
        q: (n, 2, 2) percentiles of the cluster along local X / Y, relative to ``mean_xy``
            (:func:`box_quantiles_many`).
        size_wl: (n, 2) the box's sides along local X (w) and Y (l), metres.
        view_xy: (V, 2) world xy of the camera centre of each view; view_weight: (V,) its weight in the
            cloud; view_obj: (V,) object index of each view.
        view_far: optional (V,) views that show the object's far part.
        view_cut: optional (V, 2) per view the unit floor direction of the image side its box is cut at, zero
            where it is not cut.
        surface_depth: optional (n,) how far (m) inside its box face each object's visible surface lies
            (:class:`mtmc3d.lift.surface.SurfaceDepth`): the faces are that much beyond the points.
    """
    n = mean_xy.shape[0]
    c, s = np.cos(yaw), np.sin(yaw)
    d = view_xy - mean_xy[view_obj]
    norm = np.hypot(d[:, 0], d[:, 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        ux = np.where(norm > 0, (d[:, 0] * c[view_obj] + d[:, 1] * s[view_obj]) / norm, 0.0)
        uy = np.where(norm > 0, (-d[:, 0] * s[view_obj] + d[:, 1] * c[view_obj]) / norm, 0.0)
    if view_far is not None and view_far.any():  # the view shows the far part: as if seen from beyond
        ux, uy = np.where(view_far, -ux, ux), np.where(view_far, -uy, uy)
    wsum = np.bincount(view_obj, weights=view_weight, minlength=n)
    with np.errstate(invalid="ignore", divide="ignore"):
        m = np.stack([np.bincount(view_obj, weights=view_weight * ux, minlength=n),
                      np.bincount(view_obj, weights=view_weight * uy, minlength=n)], axis=1) / wsum[:, None]
    m = np.where(np.isfinite(m), m, 0.0)
    if view_cut is not None and np.any(view_cut):  # the object goes on beyond a cut image side
        cx = view_cut[:, 0] * c[view_obj] + view_cut[:, 1] * s[view_obj]
        cy = -view_cut[:, 0] * s[view_obj] + view_cut[:, 1] * c[view_obj]
        with np.errstate(invalid="ignore", divide="ignore"):
            k = np.stack([np.bincount(view_obj, weights=view_weight * cx, minlength=n),
                          np.bincount(view_obj, weights=view_weight * cy, minlength=n)], axis=1) / wsum[:, None]
        m = np.clip(m - np.where(np.isfinite(k), k, 0.0), -1.0, 1.0)
    a = 0.5 * (1.0 - m)  # weight of "cameras on the low side": the near face is the low quantile
    lo, hi = q[:, :, 0], q[:, :, 1]
    mid = 0.5 * (lo + hi)
    b = np.zeros((n, 1)) if surface_depth is None else np.asarray(surface_depth, dtype=np.float64).reshape(n, 1)
    shifted = a * (lo - b + 0.5 * size_wl) + (1.0 - a) * (hi + b - 0.5 * size_wl)
    local = np.where(hi - lo >= size_wl - 2.0 * b, mid, shifted)
    return mean_xy + np.stack([local[:, 0] * c - local[:, 1] * s, local[:, 0] * s + local[:, 1] * c], axis=1)


def _grouped_quantiles(values: FloatArray, weights: FloatArray, obj: npt.NDArray[np.intp],
                       bounds: npt.NDArray[np.int64], q: FloatArray) -> FloatArray:
    """(n_groups, len(q)) :func:`weighted_quantile` of each contiguous group ``bounds[g]:bounds[g + 1]``
    (groups non-empty, ``obj`` = group of each element)."""
    n = bounds.shape[0] - 1
    # per-group stable sorts (ties keep their order, as in weighted_quantile); faster than one lexsort
    b = bounds.tolist()
    order = np.concatenate([stable_argsort(values[b[g]:b[g + 1]]) + b[g] for g in range(n)])
    v, w = values[order], weights[order]
    cw = np.cumsum(w)
    first, last = bounds[:-1], bounds[1:] - 1
    cw -= (cw[first] - w[first])[obj]  # per-group cumulative weights
    total, w0, wn = cw[last], w[first], w[last]
    with np.errstate(divide="ignore", invalid="ignore"):
        pos = (cw - 0.5 * w - 0.5 * w0[obj]) / (total - 0.5 * w0 - 0.5 * wn)[obj]
        out = np.empty((n, q.shape[0]))
        for a, qa in enumerate(q.tolist()):
            j = np.bincount(obj, weights=(pos <= qa), minlength=n).astype(np.int64) - 1 + first  # last pos <= q
            below = j < first
            jc = np.clip(j, first, last)
            j1 = np.minimum(jc + 1, last)
            slope = (v[j1] - v[jc]) / (pos[j1] - pos[jc])
            res = slope * (qa - pos[jc]) + v[jc]
            res = np.where((jc == last) | (pos[jc] == qa), v[jc], res)
            res = np.where(below, v[first], res)
            out[:, a] = res
    single = (last == first) | (total <= 0)
    out[single] = v[first[single], None]
    return out


def gate_sizes(size: FloatArray, class_size: FloatArray, class_volume: FloatArray, alpha_lower: float,
               alpha_upper: float) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
    """Class-mean fallback of (n, 3) sizes against (n, 3) class sizes and (n,) class volumes: ``(sizes (n, 3),
    replaced (n,))``; a size is replaced when its volume is outside ``[alpha_lower, alpha_upper] x`` the class
    volume (or not finite)."""
    v = size[:, 0] * size[:, 1] * size[:, 2]
    with np.errstate(invalid="ignore"):
        bad = ~np.isfinite(v) | (v < alpha_lower * class_volume) | (v > alpha_upper * class_volume)
    out = np.where(bad[:, None], class_size, size)
    return out, bad


def stable_argsort(values: FloatArray) -> npt.NDArray[np.intp]:
    """``np.argsort(values, kind="stable")`` of a 1-D float array, ~2x faster: the (SIMD) quicksort order is
    the stable order when no two values are equal (or NaN); otherwise the stable sort is run."""
    order = np.argsort(values)
    v = values[order]
    if v.shape[0] > 1 and (np.any(v[1:] == v[:-1]) or np.isnan(v[-1])):
        return np.argsort(values, kind="stable")
    return order


def view_positions(clouds: Sequence[tuple[FloatArray, FloatArray]] | Clouds, views: Any, footprint_wl: FloatArray, *,
                   low: float = 5.0, high: float = 95.0, max_points: int = 0,
                   cut: FloatArray | None = None, compiled: bool = False) -> FloatArray:
    """(n, 2) world floor position of each single-view object from its points (the association's cue).

    Object ``k``'s cloud ``clouds[k] = (points (m, 3), weights (m,))`` (a list of pairs or a
    :class:`~mtmc3d.lift.pointcloud.Clouds`) was seen from the camera at
    ``views.xy[views.obj == k]`` (one view). In the frame of the camera's horizontal line of sight to the
    cloud's weighted mean: across it, the midrange of the ``low`` / ``high`` percentiles; along it, the
    ``low`` percentile (the visible near surface) plus half the mean of the class's footprint sides
    ``footprint_wl[k] = (w, l)`` (the yaw is not known yet). Where the object's box is cut by the image border
    (``cut[k]``: the floor direction of the cut side, zero if none) and its points span less than that mean
    side across the line of sight, the position across is the visible end opposite the cut plus half that
    side (the object goes on beyond the border). A view with ``views.far`` (a low rigid object cut at the
    image bottom) is placed along the line of sight from its ``high`` percentile, the far face, minus that
    half side. NaN without points or view. A cloud of more than
    ``max_points`` points is read with a fixed stride (0 = all). Cost: two sorts of those points
    (:func:`grouped_step_quantiles`, with ``compiled`` by its numba twin, as are the per-point sums and
    projections: :mod:`mtmc3d.lift.observe_kernels`), O(n log n).
    """
    n = len(clouds)
    out = np.full((n, 2), np.nan)
    cam = np.full((n, 2), np.nan)
    cam[np.asarray(views.obj, dtype=np.intp)] = views.xy
    flat = clouds if isinstance(clouds, Clouds) else None
    counts = flat.counts if flat is not None else np.array([c[0].shape[0] for c in clouds], dtype=np.int64)
    use = (counts > 0) & np.all(np.isfinite(cam), axis=1)
    ok = np.flatnonzero(use)
    if ok.size == 0:
        return out
    step = np.maximum(1, -(-counts[ok] // max_points)) if max_points > 0 else np.ones(ok.size, dtype=np.int64)
    per = -(-counts[ok] // step)  # points read per object
    obj = np.repeat(np.arange(ok.size), per)
    kernel = compiled and not np.any(step > 1)  # the per-point sums and projections by the numba twins
    if kernel:
        from mtmc3d.lift.observe_kernels import group_sums, projections

        if flat is not None:  # all columns; the kernels read x and y
            p, w = flat.select(use)
        else:
            p = np.concatenate([clouds[k][0] for k in ok.tolist()])
            w = np.concatenate([clouds[k][1] for k in ok.tolist()])
        w = w.astype(np.float64, copy=False)
        sums = group_sums(p, w, per)
        wsum, mean = sums[0], np.stack([sums[1], sums[2]], axis=1) / sums[0][:, None]
    else:
        p = np.concatenate([clouds[k][0][::st, :2] for k, st in zip(ok.tolist(), step.tolist(), strict=True)])
        w = np.concatenate([clouds[k][1][::st] for k, st in zip(ok.tolist(), step.tolist(), strict=True)])
        w = w.astype(np.float64, copy=False)
        wsum = np.bincount(obj, weights=w, minlength=ok.size)
        mean = np.stack([np.bincount(obj, weights=w * p[:, 0], minlength=ok.size),
                         np.bincount(obj, weights=w * p[:, 1], minlength=ok.size)], axis=1) / wsum[:, None]
    u = mean - cam[ok]
    norm = np.hypot(u[:, 0], u[:, 1])
    u = np.where(norm[:, None] > 0, u / np.maximum(norm, 1e-300)[:, None], np.array([1.0, 0.0]))
    v = np.stack([-u[:, 1], u[:, 0]], axis=1)
    if kernel:
        a, b = projections(p, per, u, v)
    else:
        a = np.einsum("ij,ij->i", p, np.repeat(u, per, axis=0))  # = u[obj], without the gather
        b = np.einsum("ij,ij->i", p, np.repeat(v, per, axis=0))
    qa2 = grouped_step_quantiles(a, w, obj, ok.size, np.array([low, high]) / 100.0, compiled=compiled)
    qa = qa2[:, 0]
    qb = grouped_step_quantiles(b, w, obj, ok.size, np.array([low, high]) / 100.0, compiled=compiled)
    along = qa + 0.25 * (footprint_wl[ok, 0] + footprint_wl[ok, 1])
    far = getattr(views, "far", None)
    if far is not None and np.any(far):
        fo = np.zeros(n, dtype=bool)
        fo[np.asarray(views.obj, dtype=np.intp)[far]] = True
        along = np.where(fo[ok], qa2[:, 1] - 0.25 * (footprint_wl[ok, 0] + footprint_wl[ok, 1]), along)
    across = 0.5 * (qb[:, 0] + qb[:, 1])
    if cut is not None:
        side = np.einsum("ij,ij->i", np.asarray(cut, dtype=np.float64)[ok], v)  # > 0: cut towards +v
        half = 0.25 * (footprint_wl[ok, 0] + footprint_wl[ok, 1])
        short = (qb[:, 1] - qb[:, 0]) < 2.0 * half
        across = np.where(short & (side > 0.5), qb[:, 0] + half,
                          np.where(short & (side < -0.5), qb[:, 1] - half, across))
    res = along[:, None] * u + across[:, None] * v
    out[ok[norm > 0]] = res[norm > 0]
    return out


def grouped_step_quantiles(values: FloatArray, weights: FloatArray, obj: npt.NDArray[np.intp], n: int,
                           q: FloatArray, *, compiled: bool = False) -> FloatArray:
    """(n, len(q)) weighted quantiles of each group (``obj`` = group 0..n-1 of each value, weights > 0) as
    the first sorted value whose cumulative weight reaches ``q`` of the group's total (no interpolation):
    one lexsort of all values instead of a sort per group. NaN for empty groups. With ``compiled``, the numba
    twin (:func:`mtmc3d.lift.observe_kernels.step_quantiles`: a sort per group, the same bits) where it
    applies."""
    if compiled:
        from mtmc3d.lift.observe_kernels import step_quantiles

        got = step_quantiles(values, weights, obj, n, q)
        if got is not None:
            return got
    out = np.full((n, q.shape[0]), np.nan)
    if values.size == 0:
        return out
    order = np.lexsort((values, obj))
    v, w, g = values[order], weights[order], obj[order]
    cw = np.cumsum(w)
    counts = np.bincount(g, minlength=n)
    end = np.cumsum(counts)
    start = end - counts
    have = counts > 0
    base = np.where(have, cw[np.minimum(start, cw.size - 1)] - w[np.minimum(start, w.size - 1)], 0.0)
    total = np.where(have, cw[np.maximum(end - 1, 0)] - base, 0.0)
    for j, qj in enumerate(q.tolist()):
        idx = np.searchsorted(cw, base + qj * total, side="left")
        idx = np.clip(idx, start, np.maximum(end - 1, start))
        out[have, j] = v[idx[have]]
    return out
