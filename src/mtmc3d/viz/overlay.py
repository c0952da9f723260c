"""Projected 3D boxes with ids and class names over camera frames; whole-video rendering.

Every box is drawn as its 12 edges (:data:`mtmc3d.viz.common.BOX_EDGES`) between the 8 corners of the
yaw-rotated box (w along local X, l along local Y, h along Z, centre at the AIC ``3d location``). An edge is
first cut at the camera's near plane (depth ``VizConfig.near_plane_m``) in world space, so a box that passes
beside or behind the camera keeps the part in front of it and an edge wholly behind is dropped, then projected
with :meth:`mtmc3d.geometry.camera.Camera.project` and clipped to the image rectangle (Liang-Barsky), so no
huge coordinates ever reach OpenCV. Boxes are painted far to near, so nearer boxes stay on top.

Cost: O(N) numpy work for N boxes per frame (corners, clipping and projection are batched over all 12 N
edges); drawing is one ``cv2.polylines`` call and at most one label per box. Decoding and encoding the video
dominate ``render_video``.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from mtmc3d.core.errors import SceneFormatError
from mtmc3d.core.types import FloatArray
from mtmc3d.geometry.boxes import corners_3d
from mtmc3d.geometry.camera import Camera
from mtmc3d.io.submission import BoxTable
from mtmc3d.viz.common import BOX_EDGES, FrameIndex, class_name, frame_range, id_colours
from mtmc3d.viz.config import VizConfig

if TYPE_CHECKING:
    from mtmc3d.io.scene import Scene

_SHIFT = 4  # fractional bits of the fixed-point coordinates handed to OpenCV (1/16 px)


def clip_segments_to_rect(a: FloatArray, b: FloatArray, width: float, height: float
                          ) -> tuple[FloatArray, FloatArray, npt.NDArray[np.bool_]]:
    """Liang-Barsky clipping of M segments to ``[0, width] x [0, height]``.

    Args:
        a, b: (M, 2) segment end points in pixels (non-finite rows are rejected).

    Returns:
        ``(a', b', keep)``: clipped end points (M, 2) and (M,) True for segments with a part inside.
    """
    a = np.asarray(a, dtype=np.float64).reshape(-1, 2)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 2)
    d = b - a
    t0 = np.zeros(len(a))
    t1 = np.ones(len(a))
    keep = np.isfinite(a).all(1) & np.isfinite(b).all(1)
    p_all = (-d[:, 0], d[:, 0], -d[:, 1], d[:, 1])
    q_all = (a[:, 0], width - a[:, 0], a[:, 1], height - a[:, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        for p, q in zip(p_all, q_all, strict=True):
            parallel = p == 0
            keep &= ~(parallel & (q < 0))
            r = q / p
            t0 = np.where(~parallel & (p < 0), np.maximum(t0, r), t0)
            t1 = np.where(~parallel & (p > 0), np.minimum(t1, r), t1)
    keep &= t0 <= t1
    return a + t0[:, None] * d, a + t1[:, None] * d, keep


def project_box_edges(camera: Camera, centre: npt.ArrayLike, size: npt.ArrayLike, yaw: npt.ArrayLike, *,
                      near: float = 0.05) -> tuple[FloatArray, npt.NDArray[np.bool_], FloatArray]:
    """Image segments of the 12 edges of N boxes.

    Args:
        camera: the camera; centre (N, 3), size (N, 3) ``(w, l, h)``, yaw (N,): boxes in world metres / radians.
        near: edges are cut where their depth along the optical axis falls to ``near`` metres.

    Returns:
        ``(segments (N, 12, 2, 2) pixels, visible (N, 12) bool, depth (N,) metres of the box centre)``; a
        segment's values are meaningful only where ``visible``.
    """
    corners = corners_3d(centre, size, yaw)  # (N, 8, 3)
    n = corners.shape[0]
    p0 = corners[:, BOX_EDGES[:, 0]].reshape(-1, 3)
    p1 = corners[:, BOX_EDGES[:, 1]].reshape(-1, 3)
    z0 = camera.to_camera(p0)[:, 2]
    z1 = camera.to_camera(p1)[:, 2]
    front = (z0 > near) | (z1 > near)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.clip((near - z0) / (z1 - z0), 0.0, 1.0)  # where the edge crosses the near plane
    q0 = np.where((z0 <= near)[:, None], p0 + t[:, None] * (p1 - p0), p0)
    q1 = np.where((z1 <= near)[:, None], p0 + t[:, None] * (p1 - p0), p1)
    uv0, _ = camera.project(q0)
    uv1, _ = camera.project(q1)
    uv0 = np.where(front[:, None], uv0, np.nan)
    uv1 = np.where(front[:, None], uv1, np.nan)
    a, b, keep = clip_segments_to_rect(uv0, uv1, camera.width, camera.height)
    seg = np.stack([a, b], axis=1).reshape(n, 12, 2, 2)
    depth = camera.to_camera(np.asarray(centre, dtype=np.float64).reshape(-1, 3))[:, 2]
    return seg, (keep & front).reshape(n, 12), depth


def draw_boxes(image: npt.NDArray[np.uint8], camera: Camera, table: BoxTable, *, gt: BoxTable | None = None,
               config: VizConfig | None = None) -> npt.NDArray[np.uint8]:
    """A copy of ``image`` (H, W, 3) RGB with the boxes of ``table`` (and, thinner and white, ``gt``) drawn.

    Labels ``"<id> <class>"`` sit above the highest visible point of each predicted box. ``image`` is not
    modified.
    """
    import cv2

    cfg = config or VizConfig()
    out = np.ascontiguousarray(image, dtype=np.uint8).copy()
    if out.shape[:2] != (camera.height, camera.width):
        raise SceneFormatError(f"camera {camera.id}: frame is {out.shape[1]}x{out.shape[0]}, calibration says "
                               f"{camera.width}x{camera.height}")
    layers = []
    if gt is not None and len(gt):
        layers.append((gt, np.full((len(gt), 3), 255, np.uint8), cfg.gt_line_px, False))
    if len(table):
        layers.append((table, id_colours(table.object_id), cfg.line_px, cfg.font_scale > 0))
    scale = float(1 << _SHIFT)
    for rows, colours, thickness, labelled in layers:
        seg, vis, depth = project_box_edges(camera, rows.centre, rows.size, rows.yaw, near=cfg.near_plane_m)
        for i in np.argsort(-depth, kind="stable"):
            if not vis[i].any():
                continue
            colour = tuple(int(c) for c in colours[i])
            pts = np.round(seg[i, vis[i]] * scale).astype(np.int32)  # (K, 2, 2)
            cv2.polylines(out, list(pts), False, colour, thickness, cv2.LINE_AA, _SHIFT)
            if labelled:
                ends = seg[i, vis[i]].reshape(-1, 2)
                top = ends[np.argmin(ends[:, 1])]
                _label(out, f"{int(rows.object_id[i])} {class_name(int(rows.class_id[i]))}", top, colour,
                       cfg.font_scale)
    return out


def _label(img: npt.NDArray[np.uint8], text: str, anchor: FloatArray, colour: tuple[int, ...],
           font_scale: float) -> None:
    """Text on a filled box of ``colour`` just above ``anchor`` (pixels), kept inside the image (in place)."""
    import cv2

    font = cv2.FONT_HERSHEY_SIMPLEX
    (tw, th), base = cv2.getTextSize(text, font, font_scale, 1)
    h, w = img.shape[:2]
    x = int(np.clip(anchor[0] - tw / 2, 0, max(w - tw - 2, 0)))
    y = int(np.clip(anchor[1] - 4, th + base + 2, h - 1))
    cv2.rectangle(img, (x, y - th - base - 2), (x + tw + 2, y), colour, -1)
    ink = (0, 0, 0) if sum(colour) > 380 else (255, 255, 255)
    cv2.putText(img, text, (x + 1, y - base - 1), font, font_scale, ink, 1, cv2.LINE_AA)


# ------------------------------------------------------------------------------------------------ scenes
def _camera(scene: Scene, camera_id: str) -> Camera:
    if camera_id not in scene.cameras:
        raise SceneFormatError(f"{scene.root}: camera {camera_id} is not in calibration.json "
                               f"(cameras: {', '.join(scene.camera_ids)})")
    return scene.cameras[camera_id]


def _canvas(camera: Camera, cfg: VizConfig) -> npt.NDArray[np.uint8]:
    return np.full((camera.height, camera.width, 3), cfg.canvas_grey, np.uint8)


def snapshot(scene: Scene, table: BoxTable, camera_id: str, frame: int, *, gt: BoxTable | None = None,
             config: VizConfig | None = None) -> npt.NDArray[np.uint8]:
    """Frame ``frame`` of camera ``camera_id`` as (H, W, 3) RGB with the boxes of that frame drawn.

    ``table`` (and ``gt``) hold the boxes of one scene (any frames: the rows of ``frame`` are picked). When
    the scene has no video for the camera, the boxes are drawn on a grey canvas of the calibrated size.
    """
    from mtmc3d.io.video import VideoReader

    cfg = config or VizConfig()
    cam = _camera(scene, camera_id)
    path = scene.video_path(camera_id)
    if path.is_file():
        with VideoReader(path) as reader:
            img = reader.read(frame)
    else:
        img = _canvas(cam, cfg)
    sel_gt = gt[gt.frame == frame] if gt is not None else None
    return draw_boxes(img, cam, table[table.frame == frame], gt=sel_gt, config=cfg)


def render_video(scene: Scene, table: BoxTable, camera_id: str, out: str | Path,
                 frames: Iterable[int] | None = None, *, gt: BoxTable | None = None,
                 config: VizConfig | None = None, show_progress: bool | None = None) -> Path:
    """Write an mp4 of camera ``camera_id`` with the projected boxes of ``table`` (and ``gt``) on every frame.

    Args:
        frames: frame numbers to render (ascending for a sequential decode); default every frame of the video,
            or, without a video, the frames from 0 to the last frame of ``table`` / ``gt`` on a grey canvas.

    Returns the path written (atomically, on success only).
    """
    from mtmc3d.core.progress import progress
    from mtmc3d.io.video import VideoReader, open_video_writer

    cfg = config or VizConfig()
    cam = _camera(scene, camera_id)
    path = scene.video_path(camera_id)
    reader = VideoReader(path) if path.is_file() else None
    try:
        if frames is None:
            if reader is not None:
                frame_list = list(range(reader.frame_count))
            else:
                rng = frame_range(table, gt)
                frame_list = list(range(0, rng[1] + 1)) if rng else []
        else:
            frame_list = [int(f) for f in frames]
        if not frame_list:
            raise SceneFormatError(f"{scene.root}: camera {camera_id}: no frames to render")
        if reader is not None and frame_list[-1] >= reader.frame_count:
            raise SceneFormatError(f"{path}: frame {frame_list[-1]} requested, the video has "
                                   f"{reader.frame_count} frames")
        pred_idx = FrameIndex(table)
        gt_idx = FrameIndex(gt) if gt is not None else None
        fps = reader.fps if reader is not None and reader.fps > 0 else cam.fps
        with open_video_writer(out, fps, (cam.width, cam.height), cfg.video_codec) as writer:
            for f in progress(frame_list, total=len(frame_list), desc=f"render {camera_id}",
                              enabled=show_progress):
                img = reader.read(f) if reader is not None else _canvas(cam, cfg)
                writer.write(draw_boxes(img, cam, pred_idx.rows(f),
                                        gt=gt_idx.rows(f) if gt_idx is not None else None, config=cfg))
    finally:
        if reader is not None:
            reader.close()
    return Path(out)
