"""Per-object reference implementations of the lift stage's batched paths: the test oracles.

The lift stage has one production path per algorithm (batched over all objects / views of a frame in numpy,
with the numba kernels as its compiled twin); these are the straightforward per-object versions they are
checked against (tests/test_lift_fastpaths.py, tests/test_lift_boxfit.py): DBSCAN per object (k-d tree
pairs + union-find, or scikit-learn), the largest cluster, its centre, height and extents, the class-volume
gate, the per-view pixel sampling and back-projection, and one box's foreground depth mode.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from scipy.spatial import cKDTree

from mtmc3d.core.types import BoolArray, FloatArray, IntArray
from mtmc3d.lift.boxfit import ClusterStats, connected_labels, weighted_quantile
from mtmc3d.lift.pointcloud import PixelGeometry, _max_stride, _mean_depth, choose_stride, group_rows


def dbscan_labels(points: FloatArray, weights: FloatArray | None, eps: float, min_samples: float,
                  backend: str = "graph") -> IntArray:
    """DBSCAN labels (n,) of (n, 3) points: cluster index >= 0, or -1 for noise.

    ``weights`` (n,) are sample weights (``None`` = 1 each). ``backend`` is ``"graph"`` or ``"sklearn"``.
    """
    n = points.shape[0]
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    w = np.ones(n) if weights is None else np.asarray(weights, dtype=np.float64)
    if backend == "sklearn":
        from sklearn.cluster import DBSCAN

        return DBSCAN(eps=eps, min_samples=min_samples).fit(points, sample_weight=w).labels_.astype(np.int64)
    if backend != "graph":
        raise ValueError(f"unknown DBSCAN backend {backend!r}")
    pairs = cKDTree(points, balanced_tree=False).query_pairs(eps, output_type="ndarray")
    i, j = (pairs[:, 0], pairs[:, 1]) if pairs.size else (np.zeros(0, np.intp), np.zeros(0, np.intp))
    density = w + np.bincount(i, weights=w[j], minlength=n) + np.bincount(j, weights=w[i], minlength=n)
    core = density >= min_samples
    labels = np.full(n, -1, dtype=np.int64)
    if not np.any(core):
        return labels
    core_idx = np.flatnonzero(core)
    cc = core[i] & core[j]
    root = connected_labels(n, i[cc], j[cc])[core_idx]
    _, comp = np.unique(root, return_inverse=True)  # clusters numbered by their lowest core point
    labels[core_idx] = comp.reshape(-1)
    # border points: non-core with a core neighbour -> cluster of the lowest-index core neighbour
    cand_p = np.concatenate([i[core[j] & ~core[i]], j[core[i] & ~core[j]]])
    cand_c = np.concatenate([j[core[j] & ~core[i]], i[core[i] & ~core[j]]])
    if cand_p.size:
        order = np.lexsort((cand_c, cand_p))
        cand_p, cand_c = cand_p[order], cand_c[order]
        first = np.r_[True, cand_p[1:] != cand_p[:-1]]
        labels[cand_p[first]] = labels[cand_c[first]]
    return labels


def largest_cluster(labels: IntArray, weights: FloatArray | None) -> npt.NDArray[np.bool_]:
    """Boolean mask (n,) of the cluster with the largest total weight (ties -> lowest label); all False
    when every point is noise."""
    ok = labels >= 0
    if not np.any(ok):
        return np.zeros(labels.shape[0], dtype=bool)
    w = np.ones(labels.shape[0]) if weights is None else weights
    totals = np.bincount(labels[ok], weights=w[ok])
    return labels == int(np.argmax(totals))


def select_cluster(points: FloatArray, weights: FloatArray, *, eps: float, min_samples: float,
                   height_percentile: float = 100.0, backend: str = "graph",
                   fine: tuple[FloatArray, FloatArray, npt.NDArray[np.intp]] | None = None) -> ClusterStats | None:
    """DBSCAN + largest cluster + centre and height; ``None`` when there is no cluster.

    ``fine = (fine_points (n, 3), fine_weights (n,), inverse (n,))``: when ``points`` are voxels of a finer
    cloud (``inverse[i]`` = voxel of fine point ``i``), the statistics are taken over the fine points of the
    selected voxels, so voxels speed up DBSCAN without coarsening the box.
    """
    labels = dbscan_labels(points, weights, eps, min_samples, backend)
    sel = largest_cluster(labels, weights)
    if not np.any(sel):
        return None
    if fine is not None:
        fp, fw, inv = fine
        keep = sel[inv]
        p, w = fp[keep], fw[keep]
    else:
        p, w = points[sel], weights[sel]
    centre = (w @ p[:, :2]) / w.sum()
    z = p[:, 2]
    h = float(z.max()) if height_percentile >= 100.0 else float(weighted_quantile(z, w, height_percentile / 100))
    return ClusterStats(points=p, weights=w, centre_xy=centre, height=h)


def box_extents(stats: ClusterStats, yaw: float, *, low: float = 5.0, high: float = 95.0,
                centre: str = "mean") -> tuple[FloatArray, FloatArray]:
    """Extents ``(w, l)`` along the box's local X / Y for ``yaw`` and the xy centre.

    ``centre = "mean"`` keeps the cluster mean (paper); ``"midrange"`` uses the middle of the percentile
    interval along each local axis. Returns ``(centre_xy (2,), wl (2,))`` in metres.
    """
    c, s = np.cos(yaw), np.sin(yaw)
    d = stats.points[:, :2] - stats.centre_xy
    local = np.stack([d[:, 0] * c + d[:, 1] * s, -d[:, 0] * s + d[:, 1] * c], axis=1)
    q = np.array([low, high]) / 100.0
    qx = weighted_quantile(local[:, 0], stats.weights, q)
    qy = weighted_quantile(local[:, 1], stats.weights, q)
    wl = np.array([qx[1] - qx[0], qy[1] - qy[0]])
    xy = stats.centre_xy
    if centre == "midrange":
        mx, my = 0.5 * (qx[0] + qx[1]), 0.5 * (qy[0] + qy[1])
        xy = xy + np.array([mx * c - my * s, mx * s + my * c])
    return xy, wl


def gate_size(size: FloatArray, class_size: FloatArray, class_volume: float, alpha_lower: float,
              alpha_upper: float) -> tuple[FloatArray, bool]:
    """Class-mean fallback: ``(size, replaced)``; the size is replaced when its volume is outside
    ``[alpha_lower, alpha_upper] x class_volume`` (or not finite)."""
    v = float(np.prod(size))
    if not np.isfinite(v) or v < alpha_lower * class_volume or v > alpha_upper * class_volume:
        return np.asarray(class_size, dtype=np.float64).copy(), True
    return size, False


def masked_points(geom: PixelGeometry, depth: npt.NDArray[np.floating], roi: npt.NDArray[np.int64], mask: BoolArray, *,
                  step: int = 1, stride: int = 1, max_pixels: int = 0, max_spacing: float = np.inf,
                  depth_min: float = 0.1, depth_max: float = 80.0) -> tuple[FloatArray, FloatArray]:
    """World points of the masked pixels of one object in one camera.

    Args:
        geom: the camera's pixel geometry.
        depth: (H, W) float depth of the whole frame in metres (NaN / 0 = invalid).
        roi: ``(x0, y0, x1, y1)`` integer crop of the mask in full-image pixels (exclusive ends).
        mask: bool samples of the crop every ``step`` pixels (``mask[i, j]`` = pixel ``(x0 + step j,
            y0 + step i)``).
        stride, max_pixels: pixel subsampling (see module docstring); the stride is rounded up to a multiple
            of ``step``.
        max_spacing: the extra subsampling never spaces neighbouring points more than this (m) apart at the
            object's median depth (keeps DBSCAN neighbourhoods connected; pass a fraction of eps).
        depth_min, depth_max: valid depth range in metres.

    Returns:
        ``(points (n, 3) world metres, weights (n,))``, weights = (effective stride)^2; invalid depths dropped.
    """
    r, c, z, wt = view_samples(geom, depth, roi, mask, step=step, stride=stride, max_pixels=max_pixels,
                               max_spacing=max_spacing, depth_min=depth_min, depth_max=depth_max)
    return geom.backproject(r, c, z), np.full(z.shape[0], wt)


def view_samples(geom: PixelGeometry, depth: npt.NDArray[np.floating], roi: npt.NDArray[np.int64], mask: BoolArray,
                 *, step: int = 1, stride: int = 1, max_pixels: int = 0, max_spacing: float = np.inf,
                 depth_min: float = 0.1, depth_max: float = 80.0
                 ) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.intp], FloatArray, float]:
    """The pixels :func:`masked_points` back-projects: ``(rows (n,), cols (n,), z (n,) m, weight)``, every
    pixel weighing ``weight = (effective stride)^2``. The Lifter back-projects the samples of all views of
    a camera in one call (same arguments as :func:`masked_points`)."""
    x0, y0 = int(roi[0]), int(roi[1])
    if mask.size == 0:
        e = np.zeros(0, dtype=np.intp)
        return e, e, np.zeros(0), 1.0
    base = -(-int(stride) // int(step))
    f = choose_stride(int(np.count_nonzero(mask)), base, max_pixels)
    r, c, z = _samples(depth, mask, x0, y0, step, f, depth_min, depth_max)
    if f > base and np.isfinite(max_spacing) and z.size:
        f_max = _max_stride(base, max_spacing, geom.camera.fx, step, _mean_depth(z))
        if f_max < f:  # too sparse for DBSCAN at this depth: sample finer
            f = f_max
            r, c, z = _samples(depth, mask, x0, y0, step, f, depth_min, depth_max)
    s = int(step) * f
    return r, c, z, float(s * s)


def _samples(depth: npt.NDArray[np.floating], mask: BoolArray, x0: int, y0: int, step: int, f: int,
             depth_min: float, depth_max: float) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.intp], FloatArray]:
    """Full-image rows, columns and valid depths of every ``f``-th masked sample (mask grid at ``step``)."""
    r, c = np.nonzero(mask[::f, ::f] if f > 1 else mask)
    r = r * (step * f) + y0
    c = c * (step * f) + x0
    z = depth[r, c].astype(np.float64, copy=False)
    ok = np.isfinite(z) & (z > depth_min) & (z < depth_max)
    if not np.all(ok):
        r, c, z = r[ok], c[ok], z[ok]
    return r, c, z


def voxel_downsample(points: FloatArray, weights: FloatArray, voxel: float
                     ) -> tuple[FloatArray, FloatArray, npt.NDArray[np.intp]]:
    """Merge points per cubic voxel of side ``voxel`` (m): weighted mean position, summed weight.

    Returns ``(voxel points (m, 3), voxel weights (m,), inverse (n,))`` with ``inverse[i]`` the voxel of
    input point ``i``. Deterministic (voxels in lexicographic order of their integer keys). ``voxel <= 0``
    returns the input with the identity inverse. Cost O(n log n) (one sort).
    """
    n = points.shape[0]
    if voxel <= 0 or n == 0:
        return points, weights, np.arange(n)
    keys = np.floor(points / voxel).astype(np.int64)
    keys -= keys.min(axis=0)
    inv, first = group_rows([keys[:, 0], keys[:, 1], keys[:, 2]])
    m = first.shape[0]
    w = np.bincount(inv, weights=weights, minlength=m)
    out = np.empty((m, 3))
    for k in range(3):
        out[:, k] = np.bincount(inv, weights=weights * points[:, k], minlength=m) / w
    return out, w, inv


def depth_mode(dv: npt.NDArray[np.floating], depth_bin: float, mode_fraction: float) -> float:
    """Foreground depth mode (m) of one box's sampled valid depths (the per-box reference of
    ``DepthSegmenter._modes``): the nearest histogram peak holding at least ``mode_fraction`` of the
    largest bin (inf when there is none)."""
    if dv.size == 0:
        return np.inf
    dmin = float(dv.min())
    hist = np.bincount(((dv - dmin) / depth_bin).astype(np.int64))
    k = int(np.argmax(hist >= mode_fraction * hist.max()))  # the first such bin
    while k + 1 < hist.shape[0] and hist[k + 1] > hist[k]:  # climb to the local peak
        k += 1
    return dmin + (k + 0.5) * depth_bin
