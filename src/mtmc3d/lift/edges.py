"""An object's floor centre from its 2D box's edges, and the per-class offsets that turn edges into centres.

A 2D box's bottom edge is where the object meets the floor on its side nearest the camera, and for a camera
above the object its top edge is the object's top on the far side. The ray through the bottom-centre pixel
meets the floor (``Z = 0``) at the *foot point*, the ray through the top-centre pixel meets the plane of the
class's height (``Z = h``) at the *top point*; the object's centre lies beyond the first and short of the
second along the camera's line of sight. How far depends on the class's shape (a box's near edge is half a
side in front of its centre; a person's feet are nearly under it), so :class:`EdgeOffsets` learns the median
along-ray offsets per class from a training scene's GT (3D boxes and visible 2D boxes), and
:func:`edge_centres` applies them, or half the class's mean side where nothing was learned.

The two estimates fail differently: an occluder hides a box's bottom (the foot point slides away from the
camera), while the top is rarely hidden from a camera above the objects but sits ``Z = h`` high, so an error
in the class height moves it by the height error times the ratio of the horizontal range to the camera's
height above ``h``. The lift uses them to check depth positions (:meth:`mtmc3d.lift.lifter.Lifter.observe`).

Cost: two ray-plane intersections per box, O(N); learning keeps one float per sampled box and edge.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import numpy.typing as npt

from mtmc3d.core.types import Boxes3D, FloatArray
from mtmc3d.geometry.boxes import corners_3d
from mtmc3d.geometry.camera import Camera


def edge_points(camera: Camera, xyxy: npt.ArrayLike, height: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """(N, 2) foot points and (N, 2) top points (world xy) of boxes ``xyxy`` (N, 4) of objects ``height`` (N,)
    metres tall; NaN where the edge touches the image border (the object goes on beyond it) or the camera is
    not above the height."""
    b = np.asarray(xyxy, dtype=np.float64).reshape(-1, 4)
    n = b.shape[0]
    h = np.asarray(height, dtype=np.float64)
    if h.shape != (n,):
        h = np.broadcast_to(h, (n,))
    mid = 0.5 * (b[:, 0] + b[:, 2])
    c = camera.centre
    rays = np.empty((n, 3))  # Camera.rays of the bottom-centre pixels
    rays[:, 0] = (mid - camera.cx) / camera.fx
    rays[:, 1] = (b[:, 3] - camera.cy) / camera.fy
    rays[:, 2] = 1.0
    with np.errstate(divide="ignore", invalid="ignore"):
        foot = _ray_plane(c, rays @ camera.R, 0.0)  # Camera.ground_point, the same arithmetic
        foot[b[:, 3] >= camera.height - 1] = np.nan
        top = np.full_like(foot, np.nan)
        # the top rays of all boxes at once; the camera-to-world product per height, on the same rows as a
        # ground_point call per height (a matrix product's bits can depend on its row count), the rest at once
        rays[:, 1] = (b[:, 1] - camera.cy) / camera.fy
        d_world = np.empty_like(rays)
        z_top = np.empty(n)
        done = np.zeros(n, dtype=bool)
        below = b[:, 1] > 1
        for z in sorted(set(h.tolist())):
            k = (h == z) & below
            if np.count_nonzero(k) and c[2] > z:
                d_world[k] = rays[k] @ camera.R
                z_top[k] = z
                done |= k
        if np.count_nonzero(done):
            top[done] = _ray_plane(c, d_world[done], z_top[done])
    return foot, top


def _ray_plane(c: FloatArray, d_world: FloatArray, z: float | FloatArray) -> FloatArray:
    """:meth:`Camera.ray_plane` from the camera centre ``c`` ((3,), or (N, 3) one per ray), the same
    arithmetic, without its ``errstate`` (the caller's)."""
    s = (z - c[..., 2]) / d_world[:, 2]
    s = np.where(s > 0, s, np.nan)
    return c[..., :2] + s[:, None] * d_world[:, :2]


def floor_rays(camera: Camera, xy: FloatArray) -> FloatArray:
    """(N, 2) unit floor directions from the camera to ``xy`` (NaN rows stay NaN)."""
    d = xy - camera.centre[:2]
    with np.errstate(invalid="ignore"):
        return d / np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9)[:, None]


def edge_centres(camera: Camera, xyxy: npt.ArrayLike, size: npt.ArrayLike, offsets: npt.ArrayLike
                 ) -> tuple[FloatArray, FloatArray]:
    """Two (N, 2) estimates of the centres of the objects of boxes ``xyxy`` (N, 4) with class sizes ``size``
    (N, 3): the foot point moved ``offsets[:, 0]`` along the camera's line of sight, and the top point moved
    ``offsets[:, 1]`` (N, 2; NaN = not learned: +-(w + l) / 4, half the mean side). NaN where
    :func:`edge_points` is."""
    sz = np.asarray(size, dtype=np.float64).reshape(-1, 3)
    off = np.array(offsets, dtype=np.float64).reshape(-1, 2)
    half = 0.25 * (sz[:, 0] + sz[:, 1])
    off = np.where(np.isfinite(off), off, np.column_stack([half, -half]))
    foot, top = edge_points(camera, xyxy, sz[:, 2])
    return foot + off[:, :1] * floor_rays(camera, foot), top + off[:, 1:] * floor_rays(camera, top)


def edge_centres_many(cameras: Sequence[Camera], bounds: Sequence[int], xyxy: npt.ArrayLike, size: npt.ArrayLike,
                      offsets: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """:func:`edge_centres` of the boxes of several cameras in one vectorised pass: rows
    ``bounds[k]:bounds[k + 1]`` of ``xyxy`` (N, 4), ``size`` (N, 3) and ``offsets`` (N, 2) are camera
    ``cameras[k]``'s. The same values: the arithmetic is row-wise with each row's camera, and the matrix
    products run per camera (and height) on the rows :func:`edge_points` gives them."""
    b = np.asarray(xyxy, dtype=np.float64).reshape(-1, 4)
    sz = np.asarray(size, dtype=np.float64).reshape(-1, 3)
    off = np.array(offsets, dtype=np.float64).reshape(-1, 2)
    n = b.shape[0]
    counts = np.diff(np.asarray(bounds, dtype=np.int64))
    tab = np.array([[c.cx, c.cy, c.fx, c.fy, c.height - 1, *c.centre] for c in cameras], dtype=np.float64)
    row = np.repeat(tab, counts, axis=0)  # each row's camera
    cx, cy, fx, fy, last, ctr = row[:, 0], row[:, 1], row[:, 2], row[:, 3], row[:, 4], row[:, 5:8]
    h = sz[:, 2]
    mid = 0.5 * (b[:, 0] + b[:, 2])
    rays = np.empty((n, 3))  # Camera.rays of the bottom-centre pixels, then of the top-centre pixels
    rays[:, 0] = (mid - cx) / fx
    rays[:, 1] = (b[:, 3] - cy) / fy
    rays[:, 2] = 1.0
    d_foot = np.empty((n, 3))
    for k, c in enumerate(cameras):  # the camera-to-world products per camera, as edge_points
        a, e = int(bounds[k]), int(bounds[k + 1])
        if e > a:
            d_foot[a:e] = rays[a:e] @ c.R
    with np.errstate(divide="ignore", invalid="ignore"):
        foot = _ray_plane(ctr, d_foot, 0.0)
        foot[b[:, 3] >= last] = np.nan
        top = np.full_like(foot, np.nan)
        rays[:, 1] = (b[:, 1] - cy) / fy
        d_world = np.empty_like(rays)
        z_top = np.empty(n)
        done = np.zeros(n, dtype=bool)
        below = b[:, 1] > 1
        for k, c in enumerate(cameras):  # per camera and height, on edge_points' rows
            a, e = int(bounds[k]), int(bounds[k + 1])
            hk, bk = h[a:e], below[a:e]
            for z in sorted(set(hk.tolist())):
                sel = (hk == z) & bk
                if np.count_nonzero(sel) and c.centre[2] > z:
                    rows = a + np.flatnonzero(sel)
                    d_world[rows] = rays[rows] @ c.R
                    z_top[rows] = z
                    done[rows] = True
        if np.count_nonzero(done):
            top[done] = _ray_plane(ctr[done], d_world[done], z_top[done])
        half = 0.25 * (sz[:, 0] + sz[:, 1])
        off = np.where(np.isfinite(off), off, np.column_stack([half, -half]))
        return (foot + off[:, :1] * _floor_rays(ctr, foot), top + off[:, 1:] * _floor_rays(ctr, top))


def _floor_rays(c: FloatArray, xy: FloatArray) -> FloatArray:
    """:func:`floor_rays` from camera centres ``c`` ((3,) or (N, 3) per row), without its ``errstate``."""
    d = xy - c[..., :2]
    return d / np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9)[:, None]


class EdgeOffsets:
    """Accumulates, per class, the along-ray offset from each GT visible box's foot and top points to the GT
    centre over any number of scenes: :meth:`median` is :attr:`mtmc3d.lift.priors.ClassPriors.edge_offset`.
    An edge counts only where it lies within ``tolerance`` (a fraction of the projected height) of the edge of
    the GT box's projection, i.e. where no occluder cut it. Memory: two floats per sampled box."""

    def __init__(self, num_classes: int, *, tolerance: float = 0.1) -> None:
        self.tolerance = float(tolerance)
        self.samples: list[list[FloatArray]] = [[] for _ in range(num_classes)]

    def add(self, boxes: Boxes3D, visible: Mapping[str, tuple[np.ndarray, np.ndarray]],
            cameras: Mapping[str, Camera]) -> None:
        """One GT frame (as :meth:`mtmc3d.lift.boxyaw.SilhouetteErrors.add`)."""
        ids = np.asarray(boxes.track_id, dtype=np.int64)
        if ids.size == 0:
            return
        order = np.argsort(ids, kind="stable")
        for cam_id in sorted(visible):
            cam = cameras.get(cam_id)
            oids, xyxy = visible[cam_id]
            oids = np.asarray(oids, dtype=np.int64).reshape(-1)
            if cam is None or oids.size == 0:
                continue
            pos = np.minimum(np.searchsorted(ids[order], oids), ids.size - 1)
            k = order[pos]
            ok = ids[k] == oids
            k, bb = k[ok], np.asarray(xyxy, dtype=np.float64).reshape(-1, 4)[ok]
            foot, top = edge_points(cam, bb, boxes.size[k, 2])
            centre = boxes.centre[k, :2]
            d = np.column_stack([np.sum((centre - p) * floor_rays(cam, p), axis=1) for p in (foot, top)])
            # only edges that are the object's own: within `tolerance` of the box's full projection
            # (an occluder cutting the visible box moves its edge)
            uv, z = cam.project(corners_3d(boxes.centre[k], boxes.size[k], boxes.yaw[k]).reshape(-1, 3))
            v = uv[:, 1].reshape(-1, 8)
            front = np.all(z.reshape(-1, 8) > 0, axis=1)
            lo, hi = v.min(axis=1), v.max(axis=1)
            tol = self.tolerance * np.maximum(hi - lo, 1.0)
            d[~(front & (np.abs(bb[:, 3] - np.minimum(hi, cam.height)) <= tol)), 0] = np.nan
            d[~(front & (np.abs(bb[:, 1] - np.maximum(lo, 0.0)) <= tol)), 1] = np.nan
            cls = boxes.class_id[k]
            for c in np.unique(cls).tolist():
                if 0 <= c < len(self.samples):
                    self.samples[c].append(d[cls == c])

    def median(self) -> FloatArray:
        """(C, 2) median foot and top offsets (m, positive = the centre lies farther from the camera); NaN
        where a class has no sample of that edge."""
        out = np.full((len(self.samples), 2), np.nan)
        for c, parts in enumerate(self.samples):
            if parts:
                d = np.concatenate(parts)
                for j in range(2):
                    v = d[np.isfinite(d[:, j]), j]
                    if v.size:
                        out[c, j] = float(np.median(v))
        return out
