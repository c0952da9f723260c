"""Negative evidence from depth: does a camera see *through* the place where a predicted box would be?

A track that no camera gives a box for may be occluded, outside every view, or gone. Depth tells these
apart where a camera looks at the predicted box: if the nearest surfaces it measures across the inner half
of the box's projection all lie beyond the box's far side, the camera sees the background through the box
and the object is not there; a nearer surface (an occluder) or no view at all is no evidence either way.
Used by :class:`mtmc3d.state.TrackStates` to stop coasting a track that left.

Cost per frame: O(K x C) projections for K predicted boxes and C cameras, plus one depth read of the inner
half of each box's projection (a few storage chunks).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np
import numpy.typing as npt

from mtmc3d.core.types import Boxes3D
from mtmc3d.geometry.boxes import corners_bev
from mtmc3d.geometry.camera import Camera

DepthRoi = Callable[[str, tuple[int, int, int, int]], "npt.NDArray[np.floating] | None"]


def seen_through(boxes: Boxes3D, cameras: Mapping[str, Camera], depth: DepthRoi, *, margin: float = 0.3,
                 percentile: float = 25.0, min_pixels: int = 4) -> npt.NDArray[np.bool_]:
    """(K,) True where some camera sees through box k.

    Args:
        boxes: the predicted boxes (world frame).
        cameras: camera id -> camera.
        depth: ``depth(camera, (x0, y0, x1, y1)) -> (y1 - y0, x1 - x0) metres (NaN invalid) or None``.
        margin: metres beyond the box's farthest corner (along the camera's optical axis) that the measured
            surfaces must lie to count as background: raising it tolerates worse predictions.
        percentile: the surface depth taken over the region (low = the nearest surfaces).
        min_pixels: fewer valid depth pixels in the region -> no evidence from that camera.
    """
    k = len(boxes)
    out = np.zeros(k, dtype=bool)
    if k == 0:
        return out
    bev = corners_bev(boxes.centre[:, :2], boxes.size[:, :2], boxes.yaw)  # (K, 4, 2)
    z = np.stack([np.zeros(k), boxes.size[:, 2]], axis=1)  # floor and top
    corners = np.concatenate([np.concatenate([bev, np.broadcast_to(z[:, i, None, None], (k, 4, 1))], axis=2)
                              for i in range(2)], axis=1)  # (K, 8, 3)
    for cid in sorted(cameras):
        cam = cameras[cid]
        uv, zc = cam.project(corners.reshape(-1, 3))
        uv, zc = uv.reshape(k, 8, 2), zc.reshape(k, 8)
        front = np.all(zc > 0.1, axis=1)
        lo, hi = uv.min(axis=1), uv.max(axis=1)
        inside = front & (lo[:, 0] >= 0) & (lo[:, 1] >= 0) & (hi[:, 0] <= cam.width) & (hi[:, 1] <= cam.height)
        for i in np.flatnonzero(inside & ~out):
            c, h = 0.5 * (lo[i] + hi[i]), 0.25 * (hi[i] - lo[i])  # inner half of the projection
            x0, y0 = int(np.floor(c[0] - h[0])), int(np.floor(c[1] - h[1]))
            x1, y1 = int(np.ceil(c[0] + h[0])), int(np.ceil(c[1] + h[1]))
            if x1 <= x0 or y1 <= y0:
                continue
            d = depth(cid, (x0, y0, x1, y1))
            if d is None:
                continue
            v = np.asarray(d, dtype=np.float64).ravel()
            v = v[np.isfinite(v) & (v > 0)]
            if v.size < min_pixels:
                continue
            out[i] = np.percentile(v, percentile) > zc[i].max() + margin
    return out
