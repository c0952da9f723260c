"""Foot points of 2D detections and their ground-plane positions.

The paper selects "the 2D target's representative foot point": the ankle keypoints for pedestrians whose
legs are clearly visible, otherwise the bottom-middle of the box; the point is mapped to the floor through
the camera's ground homography (:meth:`mtmc3d.geometry.camera.Camera.ground_point_homography`).

Here a row uses its ankles when (a) its class is a pedestrian class (:func:`mtmc3d.core.types.is_pedestrian`),
(b) keypoints are given, (c) at least ``ankle_min_count`` of the two ankles have confidence
``>= ankle_min_confidence`` and lie inside the box grown by ``ankle_box_margin``; the foot point is then
the mean of those ankles. Cost: O(N) vectorised, a few microseconds per camera.
"""

from __future__ import annotations

import numpy as np

from mtmc3d.core.errors import SceneFormatError, where
from mtmc3d.core.types import BoolArray, Detections, FloatArray, is_pedestrian
from mtmc3d.geometry.camera import Camera
from mtmc3d.mtmc.config import MTMCConfig


def foot_pixels(dets: Detections, config: MTMCConfig, *, camera: str | None = None,
                frame: int | None = None) -> tuple[FloatArray, BoolArray]:
    """Image foot point of every row.

    Args:
        dets: N detections of one camera (``keypoints`` optional, (N, K, 3) pixels + confidence).
        config: the ankle settings.
        camera, frame: only for error messages.

    Returns:
        ``(uv (N, 2) pixels, from_ankles (N,) bool)``.
    """
    uv = dets.bottom_centre.copy()
    used = np.zeros(len(dets), dtype=bool)
    if dets.keypoints is None or len(dets) == 0:
        return uv, used
    kp = dets.keypoints
    ia, ib = config.ankle_indices
    if max(ia, ib) >= kp.shape[1]:
        raise SceneFormatError(f"{where(camera=camera, frame=frame, field='keypoints')}: ankle index "
                               f"{max(ia, ib)} (mtmc.ankle_indices) but only {kp.shape[1]} keypoints per row")
    ank = kp[:, [ia, ib], :].astype(np.float64)  # (N, 2, 3)
    wh = dets.wh
    lo = dets.xyxy[:, None, 0:2] - config.ankle_box_margin * wh[:, None, :]
    hi = dets.xyxy[:, None, 2:4] + config.ankle_box_margin * wh[:, None, :]
    inside = np.all((ank[..., :2] >= lo) & (ank[..., :2] <= hi), axis=2)
    ok = (ank[..., 2] >= config.ankle_min_confidence) & inside & np.all(np.isfinite(ank[..., :2]), axis=2)
    count = ok.sum(axis=1)
    used = (count >= config.ankle_min_count) & is_pedestrian(dets.class_id)
    if np.any(used):
        w = ok[used].astype(np.float64)
        uv[used] = (ank[used, :, :2] * w[..., None]).sum(axis=1) / w.sum(axis=1, keepdims=True)
    return uv, used


def ground_points(dets: Detections, camera: Camera, config: MTMCConfig, *,
                  frame: int | None = None) -> tuple[FloatArray, BoolArray]:
    """World floor position of every row's foot point.

    Returns:
        ``(xy (N, 2) metres in the world frame, from_ankles (N,) bool)``. Points the homography maps to
        infinity or behind the camera (pixels above the horizon) are NaN; the caller leaves such rows out of
        the association.
    """
    uv, used = foot_pixels(dets, config, camera=camera.id, frame=frame)
    if len(dets) == 0:
        return np.zeros((0, 2)), used
    xy = camera.ground_point_homography(uv)
    # a pixel above the horizon maps to a floor point behind the camera: undefined
    behind = camera.to_camera(np.column_stack([xy, np.zeros(len(xy))]))[:, 2] <= 0
    xy[behind] = np.nan
    return xy, used
