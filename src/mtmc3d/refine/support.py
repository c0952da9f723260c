"""Detection support of a track's backward start extension (the refine pass's ``head`` step).

The online system confirms a track only after ``sct.min_hits + mtmc.confirm_hits`` frames, so the offline pass
extends each track's start backwards by that many frames (:meth:`mtmc3d.refine.refiner.Refiner._chain`). A
false track (a ghost of the lift or the association) is extended too. With the scene's per-camera detection
files, a frame of the extension is kept only where the detections support it:

1. **windows** -- before reading any detection, the frames each extension may take are known (the frames
   ``[start - head_frames, start)`` of every chain); only the detection rows on those frames are kept, so
   memory is bounded by the number of tracks times the delay, not by the sequence length;
2. **cameras** -- the cameras that saw the track on its first observed rows (the evidence's per-row camera
   bit mask; every camera when the run saved no evidence);
3. **support** -- the extension's box on each of its frames (extrapolated centre, the track's size and yaw)
   is projected into each of those cameras (the 2D hull of its eight corners, all in front of the camera);
   the frame is supported where, in at least one of them, a detection of the same class on that frame
   overlaps that box by at least ``head_iou`` (intersection over union);
4. **cut** -- walking backwards from the track's start, the extension stops at the first frame without
   support (a gap in the detections ends it: the frames before it are not taken).

Reading costs O(R) per camera file of R rows (each file read once, one camera's table in memory at a time,
then only the rows on the windows' frames kept); a track's check O(m C (8 + d)) for m extension frames, C
cameras and d detections on those frames; memory O(rows on the windows' frames).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from mtmc3d.core.errors import SceneFormatError
from mtmc3d.core.types import FloatArray, IntArray
from mtmc3d.geometry.boxes import corners_3d
from mtmc3d.geometry.camera import Camera
from mtmc3d.io.motdet import read_detections

#: Smallest depth (metres) of a projected corner: a box with a corner closer than this (or behind the
#: camera) has no usable 2D box in that camera.
MIN_DEPTH = 0.1


@dataclass(frozen=True)
class _CameraRows:
    """One camera's detection rows on the frames kept, sorted by frame."""

    frame: IntArray        # (r,)
    xyxy: FloatArray       # (r, 4)
    class_id: IntArray     # (r,)


def projected_xyxy(camera: Camera, centre: FloatArray, size: FloatArray, yaw: FloatArray
                   ) -> tuple[FloatArray, npt.NDArray[np.bool_]]:
    """(n, 4) image boxes of the 3D boxes ``centre`` (n, 3), ``size`` (n, 3) (w, l, h), ``yaw`` (n,) in one
    camera (the bounds of the eight projected corners) and (n,) whether every corner lies in front of it."""
    n = centre.shape[0]
    uv, z = camera.project(corners_3d(centre, size, yaw).reshape(-1, 3))
    uv, z = uv.reshape(n, 8, 2), z.reshape(n, 8)
    ok = (z > MIN_DEPTH).all(axis=1)
    uv = np.where(ok[:, None, None], uv, 0.0)
    return np.concatenate([uv.min(axis=1), uv.max(axis=1)], axis=1), ok


def _iou(a: FloatArray, b: FloatArray) -> FloatArray:
    """(k,) IoU of row-paired image boxes ``a`` and ``b`` (k, 4) (xyxy)."""
    iw = np.clip(np.minimum(a[:, 2], b[:, 2]) - np.maximum(a[:, 0], b[:, 0]), 0.0, None)
    ih = np.clip(np.minimum(a[:, 3], b[:, 3]) - np.maximum(a[:, 1], b[:, 1]), 0.0, None)
    inter = iw * ih
    area = lambda x: np.clip(x[:, 2] - x[:, 0], 0.0, None) * np.clip(x[:, 3] - x[:, 1], 0.0, None)  # noqa: E731
    union = area(a) + area(b) - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)


class DetectionSupport:
    """The detection rows of a scene's cameras on the frames a pass needs (module docstring).

    Args:
        folder: the detections folder (``<camera>.txt`` per camera, the format ``mtmc3d track --detections``
            reads; side files are not read).
        cameras: the scene's calibrated cameras by id; cameras without a file in ``folder`` give no support.
        frames: (F,) bool per frame, the frames whose rows to keep (frames beyond it are dropped).
        camera_order: the evidence's camera order (the bit order of :attr:`Track.cameras
            <mtmc3d.refine.store.Track>`); default the order of ``cameras``.
        iou: the smallest overlap (IoU) of a detection with a projected box that supports a frame.
    """

    def __init__(self, folder: str | Path, cameras: Mapping[str, Camera], frames: npt.NDArray[np.bool_], *,
                 camera_order: Sequence[str] = (), iou: float = 0.3) -> None:
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise SceneFormatError(f"{self.folder}: detections folder not found")
        files = {c: self.folder / f"{c}.txt" for c in cameras}
        files = {c: p for c, p in files.items() if p.is_file()}
        if cameras and not files:
            raise SceneFormatError(f"{self.folder}: no detection file for any of the scene's cameras "
                                   f"(expected e.g. {next(iter(cameras))}.txt)")
        self.cameras = dict(cameras)
        self.order = list(camera_order) if camera_order else list(cameras)
        self.iou = float(iou)
        self.rows: dict[str, _CameraRows] = {}
        self.kept_rows = 0
        for cam, path in files.items():  # one camera's whole table in memory at a time
            t = read_detections(path, emb=False, kpt=False)
            f = t.frame_of_row
            sel = (f >= 0) & (f < frames.size)
            sel[sel] = frames[f[sel]]
            idx = np.flatnonzero(sel)
            idx = idx[np.argsort(f[idx], kind="stable")]
            self.rows[cam] = _CameraRows(f[idx].copy(), t.xyxy[idx].copy(), t.class_id[idx].copy())
            self.kept_rows += idx.size
            del t

    def cameras_of(self, mask: int) -> list[str]:
        """The camera ids of an evidence bit mask (every camera with rows for mask 0: no evidence)."""
        if mask == 0:
            return list(self.rows)
        return [c for k, c in enumerate(self.order) if (mask >> k) & 1 and c in self.rows]

    def supported(self, frames: IntArray, centre: FloatArray, size: FloatArray, yaw: FloatArray, class_id: int,
                  cameras: Sequence[str]) -> npt.NDArray[np.bool_]:
        """(m,) whether each box (``centre`` (m, 3), ``size`` (m, 3), ``yaw`` (m,)) on ``frames`` (m,) overlaps
        a detection of ``class_id`` on its frame in at least one of ``cameras``."""
        out = np.zeros(frames.size, dtype=bool)
        for cam in cameras:
            r = self.rows.get(cam)
            if r is None or not r.frame.size:
                continue
            a = np.searchsorted(r.frame, frames, side="left")
            b = np.searchsorted(r.frame, frames, side="right")
            cnt = b - a
            if not cnt.any():
                continue
            box, ok = projected_xyxy(self.cameras[cam], centre, size, yaw)
            which = np.repeat(np.arange(frames.size), cnt)                 # the box each candidate row is for
            rows = np.repeat(a - np.cumsum(cnt) + cnt, cnt) + np.arange(which.size)
            good = ok[which] & (r.class_id[rows] == class_id)
            hit = good & (_iou(box[which], r.xyxy[rows]) >= self.iou)
            out[which[hit]] = True
        return out


def supported_start(supported: npt.NDArray[np.bool_]) -> int:
    """How many frames of an extension (``supported`` (m,) in frame order, the last one next to the track's
    start) are kept: the run of supported frames that ends at the start."""
    miss = np.flatnonzero(~supported)
    return int(supported.size - (miss[-1] + 1)) if miss.size else int(supported.size)
