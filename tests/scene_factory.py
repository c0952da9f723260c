"""Small hand-built AIC25-format scenes for the foundation tests (no simulator needed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mtmc3d.core.types import Boxes3D
from mtmc3d.geometry.camera import Camera
from mtmc3d.io.calibration import MapInfo, write_calibration
from mtmc3d.io.ground_truth import GTFrame, write_ground_truth


def three_cameras(width: int = 320, height: int = 180) -> list[Camera]:
    """Three cameras 4-6 m high around a 10 x 8 m floor, all looking at its middle."""
    target = np.array([5.0, 4.0, 0.0])
    pos = [(-1.0, -1.0, 5.0), (11.0, -1.0, 4.0), (5.0, 10.0, 6.0)]
    ids = ["Camera", "Camera_01", "Camera_02"]
    return [Camera.look_at(i, p, target, width=width, height=height, hfov_deg=80.0)
            for i, p in zip(ids, pos, strict=True)]


def box_corners(centre: np.ndarray, size: np.ndarray, yaw: float) -> np.ndarray:
    """(8, 3) world corners of one yaw-rotated box (w along local X, l along local Y)."""
    w, l, h = size
    xs, ys, zs = np.meshgrid([-w / 2, w / 2], [-l / 2, l / 2], [-h / 2, h / 2], indexing="ij")
    local = np.stack([xs.ravel(), ys.ravel(), zs.ravel()], axis=1)
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    return local @ R.T + centre


def visible_boxes(cams: list[Camera], boxes: Boxes3D) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Projected (unoccluded) 2D boxes of every box fully in front of each camera, clipped to the image."""
    out = {}
    for cam in cams:
        ids, xyxy = [], []
        for i in range(len(boxes)):
            uv, z = cam.project(box_corners(boxes.centre[i], boxes.size[i], boxes.yaw[i]))
            if (z <= 0.1).any():
                continue
            x1, y1 = np.clip(uv.min(0), 0, [cam.width, cam.height])
            x2, y2 = np.clip(uv.max(0), 0, [cam.width, cam.height])
            if x2 - x1 > 1 and y2 - y1 > 1:
                ids.append(int(boxes.track_id[i]))
                xyxy.append([x1, y1, x2, y2])
        if ids:
            out[cam.id] = (np.array(ids), np.array(xyxy))
    return out


def walking_boxes(frame: int) -> Boxes3D:
    """Two persons and a forklift moving in straight lines."""
    t = frame * 0.1
    centre = np.array([[2.0 + t, 3.0, 0.95], [8.0 - t, 5.0, 0.95], [5.0, 2.0 + 0.5 * t, 1.28]])
    size = np.array([[0.6, 0.46, 1.9], [0.55, 0.45, 1.8], [1.16, 2.02, 2.56]])
    return Boxes3D(centre=centre, size=size, yaw=np.array([0.0, np.pi, np.pi / 2]),
                   class_id=np.array([0, 0, 1]), track_id=np.array([1, 2, 3]))


def make_scene(root: Path, frames: int = 5, width: int = 320, height: int = 180) -> Path:
    """A scene folder with calibration.json and ground_truth.json (no depth / video)."""
    cams = three_cameras(width, height)
    root.mkdir(parents=True, exist_ok=True)
    write_calibration(root / "calibration.json", cams, MapInfo(scale=20.0, tx=1.0, ty=1.0))
    gt = []
    for f in range(frames):
        b = walking_boxes(f)
        gt.append((f, GTFrame(boxes=b, visible=visible_boxes(cams, b))))
    write_ground_truth(root / "ground_truth.json", gt)
    return root
