"""Analytic renderer of yaw-rotated cuboids on a floor: exact z-depth and instance maps (tests, benchmarks).

Every pixel's ray ``C + s R^T (rx, ry, 1)`` has camera z-depth ``s`` (the ray's camera z component is 1),
so the z-depth of the first hit is the ray parameter of a slab intersection with each box (in the box's
local frame) or of the floor plane ``z = 0``. Vectorised over pixels, a loop over the (few) boxes, each
intersected only with the rays inside its projected corners. Cost: O(H W + sum of box areas) numpy work.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from mtmc3d.core.types import Boxes3D, FloatArray
from mtmc3d.geometry.camera import Camera


def render(camera: Camera, boxes: Boxes3D, *, floor: bool = True, max_depth: float = 100.0,
           pixel_centre: float = 0.5) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.int32]]:
    """Render one camera.

    Returns:
        ``depth`` (H, W) float32 z-depth in metres (NaN where nothing is hit within ``max_depth``) and
        ``instance`` (H, W) int32: row index of the box hit + 1, 0 for floor / nothing.
    """
    H, W = camera.height, camera.width
    u = np.arange(W) + pixel_centre
    v = np.arange(H) + pixel_centre
    uu, vv = np.meshgrid(u, v)
    d_cam = np.stack([(uu - camera.cx) / camera.fx, (vv - camera.cy) / camera.fy, np.ones_like(uu)], axis=-1)
    d = d_cam.reshape(-1, 3) @ camera.R  # world directions (R^T d_cam), camera z component 1
    c = camera.centre
    best = np.full(d.shape[0], np.inf)
    inst = np.zeros(d.shape[0], dtype=np.int32)
    if floor:
        with np.errstate(divide="ignore", invalid="ignore"):
            s = -c[2] / d[:, 2]
        s = np.where((d[:, 2] < 0) & (s > 0), s, np.inf)
        best = np.minimum(best, s)
    corners = project_boxes(camera, boxes)  # rays are intersected only inside each box's projection
    for k in range(len(boxes)):
        if not np.all(np.isfinite(corners[k])):
            continue
        x0, y0 = (int(np.floor(v)) for v in corners[k, :2])
        x1, y1 = (int(np.ceil(v)) for v in corners[k, 2:])
        cols = np.arange(max(x0, 0), min(x1 + 1, W))
        rows = np.arange(max(y0, 0), min(y1 + 1, H))
        if cols.size == 0 or rows.size == 0:
            continue
        pix = (rows[:, None] * W + cols[None, :]).reshape(-1)
        cy, sy = np.cos(boxes.yaw[k]), np.sin(boxes.yaw[k])
        rot = np.array([[cy, sy, 0.0], [-sy, cy, 0.0], [0.0, 0.0, 1.0]])  # world -> box local
        o = rot @ (c - boxes.centre[k])
        dl = d[pix] @ rot.T
        half = boxes.size[k] / 2
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (-half - o) / dl
            t2 = (half - o) / dl
        tmin = np.nanmax(np.minimum(t1, t2), axis=1)
        tmax = np.nanmin(np.maximum(t1, t2), axis=1)
        hit = (tmax >= tmin) & (tmax > 0)
        s = np.where(hit, np.maximum(tmin, 0.0), np.inf)
        closer = s < best[pix]
        best[pix[closer]] = s[closer]
        inst[pix[closer]] = k + 1
    depth = np.where(best <= max_depth, best, np.nan).astype(np.float32).reshape(H, W)
    return depth, inst.reshape(H, W)


def project_boxes(camera: Camera, boxes: Boxes3D, instance: npt.NDArray[np.integer] | None = None) -> FloatArray:
    """(B, 4) xyxy image boxes: the visible pixels of each box in ``instance`` when given (as a detector would
    see it), else the projection of its 8 corners clipped to the image; NaN rows for invisible boxes."""
    out = np.full((len(boxes), 4), np.nan)
    for k in range(len(boxes)):
        if instance is not None:
            rows, cols = np.nonzero(instance == k + 1)
            if rows.size:
                out[k] = (cols.min(), rows.min(), cols.max() + 1.0, rows.max() + 1.0)
            continue
        cy, sy = np.cos(boxes.yaw[k]), np.sin(boxes.yaw[k])
        w, l, h = boxes.size[k] / 2
        corners = np.array([[sx * w, sl * l, sz * h] for sx in (-1, 1) for sl in (-1, 1) for sz in (-1, 1)])
        rot = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
        uv, z = camera.project(corners @ rot.T + boxes.centre[k])
        if np.all(z > 0):
            lo = np.clip(uv.min(axis=0), 0, [camera.width, camera.height])
            hi = np.clip(uv.max(axis=0), 0, [camera.width, camera.height])
            if np.all(hi > lo):
                out[k] = (lo[0], lo[1], hi[0], hi[1])
    return out


def ring_cameras(n: int, *, radius: float = 7.0, height: float = 4.0, target: npt.ArrayLike = (0.0, 0.0, 0.5),
                 width: int = 320, height_px: int = 240, hfov_deg: float = 60.0,
                 phase: float = 0.3) -> dict[str, Camera]:
    """``n`` cameras evenly spaced on a circle around ``target`` looking at it (ids Camera, Camera_01, ...)."""
    tgt = np.asarray(target, dtype=np.float64)
    cams = {}
    for k in range(n):
        a = phase + 2 * np.pi * k / n
        pos = tgt[:2] + radius * np.array([np.cos(a), np.sin(a)])
        cid = "Camera" if k == 0 else f"Camera_{k:02d}"
        cams[cid] = Camera.look_at(cid, [pos[0], pos[1], height], tgt, width=width, height=height_px,
                                   hfov_deg=hfov_deg)
    return cams
