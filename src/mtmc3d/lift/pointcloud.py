"""Masked depth pixels -> world point clouds (paper section "Depth to Point Cloud", eqs. 2-3).

For a pixel ``(u, v)`` with z-depth ``z`` (metres along the optical axis):
``X_c = (u - c_u) z / f_u``, ``Y_c = (v - c_v) z / f_v``, ``Z_c = z`` and ``X_w = R^T (X_c - t)``.
:class:`PixelGeometry` precomputes the per-column and per-row ray factors of one camera (the ray of pixel
``(col, row)`` is ``(rx[col], ry[row], 1)``), so back-projection of ``n`` pixels costs O(n) with a few
vectorised multiply-adds and no per-pixel trigonometry. Separable factors take ``O(W + H)`` memory per
camera instead of a ``(H, W, 3)`` ray image.

Pixel budget: a mask is subsampled with a stride ``s`` (every ``s``-th row and column, weight ``s^2`` per
kept pixel so that DBSCAN densities match the full cloud); the stride is raised per object and camera until
at most ``max_pixels_per_view`` pixels remain (and lowered again where it would space the points more than
``max_spacing`` apart at the view's mean depth). DBSCAN then runs on voxels (points merged per voxel into
their weighted mean with the summed weight, :func:`mtmc3d.lift.boxfit.select_clusters`) and the box is
measured on the (stride-subsampled) points of the selected voxels.

The Lifter samples all views of a camera in one :func:`camera_samples` call (per view only the strided slicing of
its mask and depth crop runs in Python; positions, depths and the spacing bound are vectorised over the camera; the
same samples as the per-view reference ``view_samples`` of tests/lift_oracles.py) and back-projects them in one
:meth:`PixelGeometry.backproject` call. The spacing bound uses the mean depth of the view's samples. Cost O(sampled
pixels) per camera, one Python step per view (speed: docs/benchmarks/scale.md).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mtmc3d.core.types import BoolArray, FloatArray
from mtmc3d.geometry.camera import Camera


@dataclass(frozen=True, eq=False)
class PixelGeometry:
    """Precomputed per-camera pixel rays.

    Attributes:
        camera: the camera.
        rx: (W,) ``(col + pixel_centre - c_u) / f_u``.
        ry: (H,) ``(row + pixel_centre - c_v) / f_v``.
        zu: (W,) and zv: (H,) separable factors of the world height: a pixel at depth ``z`` has world
            ``Z_w = z * (zu[col] + zv[row]) + camera centre z``.
    """

    camera: Camera
    rx: FloatArray
    ry: FloatArray
    zu: FloatArray
    zv: FloatArray

    @classmethod
    def build(cls, camera: Camera, pixel_centre: float = 0.5) -> PixelGeometry:
        rx = (np.arange(camera.width) + pixel_centre - camera.cx) / camera.fx
        ry = (np.arange(camera.height) + pixel_centre - camera.cy) / camera.fy
        R = camera.R  # world -> camera; world Z of a camera-frame vector d is R[:, 2] . d
        return cls(camera=camera, rx=rx, ry=ry, zu=R[0, 2] * rx, zv=R[1, 2] * ry + R[2, 2])

    @property
    def shape(self) -> tuple[int, int]:
        return (self.camera.height, self.camera.width)

    def world_height(self, depth_crop: npt.ArrayLike, roi: npt.ArrayLike) -> FloatArray:
        """(h, w) world Z (m) of every pixel of a depth crop at ``roi = (x0, y0, x1, y1)`` (NaN stays NaN)."""
        x0, y0, x1, y1 = (int(v) for v in roi)
        d = np.asarray(depth_crop, dtype=np.float64)
        return d * (self.zu[None, x0:x1] + self.zv[y0:y1, None]) + self.camera.centre[2]

    def backproject(self, rows: npt.ArrayLike, cols: npt.ArrayLike, z: npt.ArrayLike) -> FloatArray:
        """(n,) pixel rows, cols (full-image indices) and z-depths (m) -> (n, 3) world points."""
        z = np.asarray(z, dtype=np.float64)
        rows = np.asarray(rows, dtype=np.intp)
        cols = np.asarray(cols, dtype=np.intp)
        Xc = np.empty((z.shape[0], 3))
        Xc[:, 0] = self.rx[cols] * z
        Xc[:, 1] = self.ry[rows] * z
        Xc[:, 2] = z
        Xc -= self.camera.t
        return Xc @ self.camera.R  # R^T (Xc - t) row-wise


@dataclass(frozen=True, eq=False)
class Clouds:
    """The weighted point clouds of ``n`` objects laid end to end (the lift stage's clouds of one frame).

    Attributes:
        points: (M, 3) world points (m), object by object.
        weights: (M,) their weights.
        bounds: (n + 1,) int64 offsets: object ``k``'s points are ``points[bounds[k]:bounds[k + 1]]``.

    ``clouds[k]`` is ``(points, weights)`` of object ``k`` (views into the arrays, not copies); iterating gives
    them in order, so a ``Clouds`` reads as the list of per-object pairs it replaces.
    """

    points: FloatArray
    weights: FloatArray
    bounds: npt.NDArray[np.int64]

    def __len__(self) -> int:
        return int(self.bounds.shape[0]) - 1

    def __getitem__(self, k: int) -> tuple[FloatArray, FloatArray]:
        n = len(self)
        if not -n <= k < n:
            raise IndexError(f"Clouds: object {k} of {n}")
        k %= n
        a, b = int(self.bounds[k]), int(self.bounds[k + 1])
        return self.points[a:b], self.weights[a:b]

    def __iter__(self) -> Iterator[tuple[FloatArray, FloatArray]]:
        bl = self.bounds.tolist()
        for a, b in itertools.pairwise(bl):
            yield self.points[a:b], self.weights[a:b]

    @property
    def counts(self) -> npt.NDArray[np.int64]:
        """(n,) points per object."""
        return np.diff(self.bounds)

    @classmethod
    def empty(cls, n: int) -> Clouds:
        """``n`` objects without points."""
        return cls(np.zeros((0, 3)), np.zeros(0), np.zeros(n + 1, dtype=np.int64))

    @classmethod
    def of(cls, clouds: Sequence[tuple[FloatArray, FloatArray]]) -> Clouds:
        """From per-object ``(points (m, 3), weights (m,))`` pairs (concatenated in order)."""
        if isinstance(clouds, Clouds):
            return clouds
        if not len(clouds):
            return cls.empty(0)
        counts = np.array([p.shape[0] for p, _ in clouds], dtype=np.int64)
        return cls(np.concatenate([p for p, _ in clouds]), np.concatenate([w for _, w in clouds]),
                   np.r_[0, np.cumsum(counts)].astype(np.int64))

    def select(self, keep: npt.NDArray[np.bool_]) -> tuple[FloatArray, FloatArray]:
        """``(points, weights)`` of the objects ``keep`` (n,) bool, end to end: the concatenation of their
        clouds (the arrays themselves where every object with points is kept)."""
        counts = self.counts
        if np.all(keep | (counts == 0)):
            return self.points, self.weights
        b = self.bounds.tolist()
        k = np.flatnonzero(keep).tolist()  # contiguous slices copy faster than a boolean gather
        if not k:
            return self.points[:0], self.weights[:0]
        return (np.concatenate([self.points[b[i]:b[i + 1]] for i in k]),
                np.concatenate([self.weights[b[i]:b[i + 1]] for i in k]))


def segment_index(starts: npt.NDArray[np.int64], counts: npt.NDArray[np.int64]) -> npt.NDArray[np.intp]:
    """The indices ``starts[0] .. starts[0] + counts[0] - 1, starts[1] ..`` of segments laid end to end (one
    gather instead of a concatenation per segment); O(sum of counts)."""
    counts = np.asarray(counts, dtype=np.intp)
    total = int(counts.sum())
    if total == 0:
        return np.zeros(0, dtype=np.intp)
    ends = np.cumsum(counts)
    off = np.repeat(np.asarray(starts, dtype=np.intp) - (ends - counts), counts)
    return np.arange(total, dtype=np.intp) + off


def choose_stride(n_pixels: int, base_stride: int, max_pixels: int) -> int:
    """Smallest stride >= ``base_stride`` leaving about ``max_pixels`` of ``n_pixels`` (0 = no cap)."""
    s = max(int(base_stride), 1)
    if max_pixels > 0 and n_pixels > max_pixels * s * s:
        s = max(s, math.ceil(math.sqrt(n_pixels / max_pixels)))
    return s


def _mean_depth(z: FloatArray) -> float:
    """Mean of a non-empty 1-D array summed in order (as ``np.bincount`` sums each view in
    :func:`camera_samples`, so both give the same bits)."""
    return float(np.bincount(np.zeros(z.shape[0], dtype=np.intp), weights=z)[0]) / z.shape[0]


def _max_stride(base: int, max_spacing: float, fx: float, step: int, z_mean: float) -> int:
    """Largest mask-grid stride (>= ``base``) spacing samples at most ``max_spacing`` m apart at depth ``z_mean``."""
    return max(base, int(min(max_spacing * fx / (step * z_mean), 2.0**62)))


def camera_samples(geom: PixelGeometry, depth: npt.NDArray[np.floating], roi: npt.NDArray[np.int64],
                   masks: Sequence[BoolArray], step: npt.NDArray[np.int64], views: Sequence[int],
                   max_pixels: Sequence[int], max_spacing: Sequence[float], *, stride: int = 1,
                   depth_min: float = 0.1, depth_max: float = 80.0, compiled: bool = False,
                   flat: tuple[BoolArray, npt.NDArray[np.int64]] | None = None
                   ) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.intp], FloatArray, npt.NDArray[np.int64],
                              FloatArray]:
    """The samples of many views of one camera at once: every ``f``-th masked pixel with valid depth, ``f`` the
    smallest stride leaving about ``max_pixels`` of the view's masked pixels (:func:`choose_stride`), lowered
    where the samples would lie more than ``max_spacing`` apart at their mean depth.

    View ``a`` is mask ``views[a]`` (crop ``roi[views[a]]``, grid step ``step[views[a]]``) with pixel cap
    ``max_pixels[a]`` and spacing bound ``max_spacing[a]``. Returns ``(rows, cols, z, counts (V,), weight
    (V,))``: the samples of view ``a`` are the ``counts[a]`` consecutive entries after those of views ``< a``,
    equal to the reference ``view_samples`` of that view (tests/lift_oracles.py), each of weight ``weight[a]``
(the squared effective stride). Per view only the
    strided slicing of its mask and depth crop runs in Python; the sample positions, depths and the spacing
    bound are computed for all views together (the few views whose spacing bound lowers the stride are
    sampled again together). With ``compiled`` (and float32/64 depth) all of it runs in one call of the numba
    twin (:func:`mtmc3d.lift.observe_kernels.camera_samples`, the same samples), which reads the masks from
    ``flat`` (:attr:`mtmc3d.lift.segment.MaskSet.flat`: the masks laid end to end and their offsets) where given
    instead of laying them end to end itself."""
    if compiled and len(views) and depth.ndim == 2 and depth.dtype in (np.float32, np.float64):
        from mtmc3d.lift.observe_kernels import camera_samples as compiled_samples
        from mtmc3d.lift.observe_kernels import flat_camera_samples

        got = None
        if flat is not None:
            got = flat_camera_samples(depth, roi, flat[0], flat[1], step, views, max_pixels, max_spacing,
                                      geom.camera.fx, stride, depth_min, depth_max)
        if got is None:
            got = compiled_samples(depth, roi.tolist(), masks, step.tolist(), views, max_pixels, max_spacing,
                                   geom.camera.fx, stride, depth_min, depth_max)
        if got is not None:
            return got
    nv = len(views)
    rois = roi.tolist()
    steps = step.tolist()
    base = [-(-int(stride) // steps[r]) for r in views]
    f = [choose_stride(int(np.count_nonzero(masks[r])), base[a], int(max_pixels[a])) for a, r in enumerate(views)]
    v, rows, cols, z = _strided_samples(depth, rois, masks, steps, views, f, depth_min, depth_max)
    counts = np.bincount(v, minlength=nv)
    sp = np.asarray(max_spacing, dtype=np.float64).reshape(nv)
    cand = (np.asarray(f) > np.asarray(base)) & np.isfinite(sp) & (counts > 0)
    if np.any(cand):
        z_mean = np.bincount(v, weights=z, minlength=nv) / np.maximum(counts, 1)
        fx = geom.camera.fx
        redo, f2 = [], []
        for a in np.flatnonzero(cand).tolist():
            fm = _max_stride(base[a], float(sp[a]), fx, steps[views[a]], float(z_mean[a]))
            if fm < f[a]:
                redo.append(a)
                f2.append(fm)
        if redo:  # sample these views finer and merge them back in view order
            for a, fm in zip(redo, f2, strict=True):
                f[a] = fm
            v2, r2, c2, z2 = _strided_samples(depth, rois, masks, steps, [views[a] for a in redo], f2,
                                              depth_min, depth_max)
            redone = np.zeros(nv, dtype=bool)
            redone[redo] = True
            keep = ~redone[v]
            v = np.concatenate([v[keep], np.asarray(redo, dtype=np.int64)[v2]])
            order = np.argsort(v, kind="stable")
            v = v[order]
            rows = np.concatenate([rows[keep], r2])[order]
            cols = np.concatenate([cols[keep], c2])[order]
            z = np.concatenate([z[keep], z2])[order]
            counts = np.bincount(v, minlength=nv)
    eff = np.asarray([steps[r] * fa for r, fa in zip(views, f, strict=True)], dtype=np.float64).reshape(nv)
    return rows, cols, z, counts, eff * eff


def _strided_samples(depth: npt.NDArray[np.floating], rois: list[list[int]], masks: Sequence[BoolArray],
                     steps: list[int], views: Sequence[int], f: Sequence[int], depth_min: float, depth_max: float
                     ) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.intp], npt.NDArray[np.intp], FloatArray]:
    """``(view index, rows, cols, z)`` of every ``f[a]``-th masked sample of view ``a`` with valid depth, in view
    order and row-major within a view (as :func:`_samples`)."""
    mparts, dparts, meta = [], [], []
    for a, r in enumerate(views):
        x0, y0, x1, y1 = rois[r]
        fa = f[a]
        m = masks[r][::fa, ::fa] if fa > 1 else masks[r]
        es = steps[r] * fa
        d = depth[y0:y1:es, x0:x1:es]
        if m.shape != d.shape:
            raise ValueError(f"mask {r}: shape {masks[r].shape} does not match its crop {rois[r]} at step {steps[r]}")
        mparts.append(m.ravel())
        dparts.append(d.ravel())
        meta.append((m.size, m.shape[1], x0, y0, es))
    if not meta:
        e = np.zeros(0, dtype=np.int64)
        return e, e, e, np.zeros(0)
    pos = np.flatnonzero(np.concatenate(mparts))
    z = np.concatenate(dparts)[pos].astype(np.float64)
    ok = (z > depth_min) & (z < depth_max)  # NaN compares False
    if not np.all(ok):
        pos, z = pos[ok], z[ok]
    size, width, x0s, y0s, es = (np.array(col, dtype=np.int64) for col in zip(*meta, strict=True))
    v = np.repeat(np.arange(len(meta)), size)[pos]
    local = pos - (np.cumsum(size) - size)[v]
    w = width[v]
    i = local // w
    e = es[v]
    return v, y0s[v] + e * i, x0s[v] + e * (local - i * w), z


def group_rows(columns: Sequence[npt.NDArray[np.int64]]) -> tuple[npt.NDArray[np.intp], npt.NDArray[np.int64]]:
    """Groups of equal rows of non-negative int64 key columns, numbered in lexicographic order of the rows:
    ``(inverse (n,), first column of each group (m,))``. One ``np.unique`` over a packed int64 key when the
    key space fits in int64, else over the rows themselves (same order)."""
    spans = [int(c.max()) + 1 for c in columns]
    if math.prod(spans) < 2**62:
        flat = columns[0].astype(np.int64)
        for c, sp in zip(columns[1:], spans[1:], strict=True):
            flat = flat * sp + c
        uniq, inv = np.unique(flat, return_inverse=True)
        first = uniq // math.prod(spans[1:])
    else:  # e.g. a voxel tiny for the cloud's extent
        rows, inv = np.unique(np.column_stack(columns), axis=0, return_inverse=True)
        first = rows[:, 0]
    return inv.reshape(-1), first
