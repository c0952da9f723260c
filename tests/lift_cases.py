"""Random inputs shared by the lift kernels' tests (not tests themselves)."""

from __future__ import annotations

import numpy as np

from mtmc3d.geometry.camera import Camera
from mtmc3d.lift.pointcloud import PixelGeometry
from mtmc3d.lift.segment import grid_shape


def camera_case(seed: int, dtype: type = np.float32, *, corner: bool = True) -> tuple:
    """A 200x150 camera's pixel geometry, a random depth image of ``dtype`` (15 % NaN, 5 % zero, one all-NaN
    region) and 12 random views ``(rois, masks, steps)``: view 3 an empty crop, view 4 in the all-NaN region and,
    with ``corner``, view 5 at the image corner. Returns ``(geometry, depth, rois, masks, steps, rng)``."""
    cam = Camera.look_at("Camera", [5.0, -4.0, 3.5], [0.0, 0.0, 0.5], width=200, height=150, hfov_deg=60)
    g = PixelGeometry.build(cam)
    rng = np.random.default_rng(seed)
    depth = rng.uniform(2, 9, size=(150, 200)).astype(dtype)
    depth[rng.random((150, 200)) < 0.15] = np.nan
    depth[rng.random((150, 200)) < 0.05] = 0.0
    depth[100:, 150:] = np.nan  # a view with no valid depth
    rois, masks, steps = [], [], []
    for k in range(12):
        x0, y0 = int(rng.integers(0, 150)), int(rng.integers(0, 100))
        x1, y1 = min(200, x0 + int(rng.integers(1, 80))), min(150, y0 + int(rng.integers(1, 90)))
        if k == 3:
            x0 = x1 = 40  # empty crop
        if k == 4:
            x0, y0, x1, y1 = 160, 110, 190, 140
        if corner and k == 5:
            x0, y0, x1, y1 = 190, 140, 200, 150  # at the image corner
        s = int(rng.integers(1, 4))
        rois.append([x0, y0, x1, y1])
        steps.append(s)
        masks.append(rng.random(grid_shape((x0, y0, x1, y1), s)) < rng.uniform(0.2, 1.0))
    return g, depth, rois, masks, steps, rng


def ring_scene(*, random_yaw: bool) -> tuple:
    """Three ring cameras at 480x270 around six objects of four classes near the origin (seed 2): ``(cameras,
    GT boxes)``; the objects' yaws random in [-1, 1] rad or all 0."""
    from mtmc3d.core.types import Boxes3D
    from mtmc3d.sim.cuboids import ring_cameras

    cams = ring_cameras(3, radius=9.0, height=4.0, width=480, height_px=270, hfov_deg=70, target=(0, 0, 0.6))
    rng = np.random.default_rng(2)
    n = 6
    cls = np.array([0, 0, 1, 2, 5, 0])
    size = np.array([[0.6, 0.46, 1.8], [0.6, 0.46, 1.7], [1.16, 2.02, 2.5], [0.7, 0.45, 0.43], [0.54, 0.8, 1.7],
                     [0.6, 0.5, 1.75]])
    xy = np.array([[-2.5, -2.0], [0.0, -2.2], [2.4, 0.0], [-2.0, 1.8], [0.3, 2.2], [0.2, 0.0]])
    xy += rng.normal(0, 0.1, (n, 2))
    yaw = rng.uniform(-1, 1, n) if random_yaw else np.zeros(n)
    gt = Boxes3D(centre=np.column_stack([xy, size[:, 2] / 2]), size=size, yaw=yaw, class_id=cls,
                 track_id=np.arange(n))
    return cams, gt
