"""Masked depth pixels -> world point clouds (paper section "Depth to Point Cloud", eqs. 2-3).

For a pixel ``(u, v)`` with z-depth ``z`` (metres along the optical axis):
``X_c = (u - c_u) z / f_u``, ``Y_c = (v - c_v) z / f_v``, ``Z_c = z`` and ``X_w = R^T (X_c - t)``.
:class:`PixelGeometry` precomputes the per-column and per-row ray factors of one camera (the ray of pixel
``(col, row)`` is ``(rx[col], ry[row], 1)``), so back-projection of ``n`` pixels costs O(n) with a few
vectorised multiply-adds and no per-pixel trigonometry. Separable factors take ``O(W + H)`` memory per
camera instead of a ``(H, W, 3)`` ray image.

Pixel budget: a mask is subsampled with a stride ``s`` (every ``s``-th row and column, weight ``s^2`` per
kept pixel so that DBSCAN densities match the full cloud); the stride is raised per object and camera until
at most ``max_pixels_per_view`` pixels remain. :func:`voxel_downsample` then merges points per voxel into
their weighted mean with the summed weight; DBSCAN runs on the voxels and the box is measured on the
(stride-subsampled) points of the selected voxels.

The Lifter takes each view's samples with :func:`view_samples` and back-projects all views of a camera in
one :meth:`PixelGeometry.backproject` call (same points as :func:`masked_points` per view).

Measured (benchmarks/bench_lift.py --dense, 131 views of 20 objects, 8 cameras at 1920x1080, this
machine): back-projection (sampling + rays) 5.7 ms per frame, ~45 us per view (9.3 ms per frame before the
per-camera batching and the partition-based median).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mtmc3d.geometry.camera import Camera

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]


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


def choose_stride(n_pixels: int, base_stride: int, max_pixels: int) -> int:
    """Smallest stride >= ``base_stride`` leaving about ``max_pixels`` of ``n_pixels`` (0 = no cap)."""
    s = max(int(base_stride), 1)
    if max_pixels > 0 and n_pixels > max_pixels * s * s:
        s = max(s, int(np.ceil(np.sqrt(n_pixels / max_pixels))))
    return s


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
        f_max = max(base, int(max_spacing * geom.camera.fx / (step * _median(z))))
        if f_max < f:  # too sparse for DBSCAN at this depth: sample finer
            f = f_max
            r, c, z = _samples(depth, mask, x0, y0, step, f, depth_min, depth_max)
    s = int(step) * f
    return r, c, z, float(s * s)


def _median(z: FloatArray) -> float:
    """``np.median`` of a non-empty 1-D array (same value: the mean of the two middle elements for even
    sizes) without its overhead."""
    n = z.shape[0]
    h = n // 2
    if n % 2:
        return float(np.partition(z, h)[h])
    part = np.partition(z, (h - 1, h))
    return float((part[h - 1] + part[h]) / 2.0)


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
    span = keys.max(axis=0) + 1
    flat = (keys[:, 0] * span[1] + keys[:, 1]) * span[2] + keys[:, 2]
    uniq, inv = np.unique(flat, return_inverse=True)
    inv = inv.reshape(-1)
    w = np.bincount(inv, weights=weights, minlength=uniq.shape[0])
    out = np.empty((uniq.shape[0], 3))
    for k in range(3):
        out[:, k] = np.bincount(inv, weights=weights * points[:, k], minlength=uniq.shape[0]) / w
    return out, w, inv
