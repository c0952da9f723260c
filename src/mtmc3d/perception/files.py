"""File-backed perception sources: per-camera MOT-det files and their row-aligned side files.

A detections folder holds, per camera, ``<cam>.txt`` (``frame,-1,left,top,width,height,score,class_id``,
frame 1-based) and optionally ``<cam>.emb.npy`` (N_rows x D float32) and ``<cam>.kpt.npy`` (N_rows x K x 3),
read by :func:`mtmc3d.io.motdet.read_detections` (which checks that side files have one row per text row).

- :class:`FileDetector` (``Detector``): the rows of a frame as :class:`Detections` whose ``det_index`` is the
  file row (embeddings / keypoints are not attached: they come from the two sources below).
- :class:`FileEmbedder` (``Embedder``) and :class:`FilePoseEstimator` (``PoseEstimator``): the side-file rows
  of the given detections, found by ``det_index``. Row alignment is checked: each ``det_index`` must be a
  row of that camera's file *at that frame* with the same box, so a detection from another source (or a
  reordered file) is an error, never a silent mismatch. Keypoint files in COCO-17 layout are converted to
  the package's CrowdPose-14 layout.

Cost: O(rows) to read; per frame O(rows of the frame) (a binary search on the sorted frame index).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt

from mtmc3d.core.errors import SceneFormatError
from mtmc3d.core.types import Detections
from mtmc3d.io.motdet import DetectionTable, read_detections, side_paths
from mtmc3d.perception.pose import coco17_to_crowdpose14
from mtmc3d.perception.protocols import NUM_KEYPOINTS, ImageBGR

#: Largest difference (pixels) between a detection's box and its file row's box still taken as the same row
#: (the text format stores 2 decimals).
BOX_TOLERANCE = 0.01


class DetectionFiles:
    """The detection tables of the cameras of a folder (one :class:`DetectionTable` per camera).

    Args:
        folder: the detections folder.
        cameras: camera ids to load (default: every ``*.txt`` stem in the folder).
        embeddings / keypoints: ``None`` = load the side files that exist, ``True`` = require them for every
            camera, ``False`` = ignore them.
    """

    def __init__(self, folder: str | os.PathLike[str], cameras: Sequence[str] | None = None, *,
                 embeddings: bool | None = None, keypoints: bool | None = None) -> None:
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise SceneFormatError(f"{self.folder}: detections folder not found")
        if cameras is None:
            cameras = sorted(p.name[:-4] for p in self.folder.glob("*.txt"))
        missing = [c for c in cameras if not (self.folder / f"{c}.txt").is_file()]
        if missing:
            raise SceneFormatError(f"{self.folder}: no detection file for camera(s) {', '.join(missing)} "
                                   f"(expected {missing[0]}.txt)")
        self.tables: dict[str, DetectionTable] = {}
        for cam in cameras:
            txt = self.folder / f"{cam}.txt"
            emb_p, kpt_p = side_paths(txt)
            for want, p, what in ((embeddings, emb_p, "embedding"), (keypoints, kpt_p, "keypoint")):
                if want is True and not p.is_file():
                    raise SceneFormatError(f"{p}: camera {cam}: {what} file not found")
            self.tables[cam] = read_detections(txt, emb=embeddings, kpt=keypoints)

    @property
    def cameras(self) -> list[str]:
        return list(self.tables)

    @property
    def has_embeddings(self) -> bool:
        return bool(self.tables) and all(t.embedding is not None for t in self.tables.values())

    @property
    def has_keypoints(self) -> bool:
        return bool(self.tables) and all(t.keypoints is not None for t in self.tables.values())

    def table(self, camera: str) -> DetectionTable:
        try:
            return self.tables[camera]
        except KeyError:
            raise SceneFormatError(f"{self.folder}: camera {camera}: no detection file loaded "
                                   f"(cameras: {', '.join(self.tables) or 'none'})") from None

    def check_rows(self, camera: str, frame: int, dets: Detections) -> npt.NDArray[np.int64]:
        """The file rows of ``dets`` (its ``det_index``), checked against the file: each row must exist, belong
        to ``frame`` and carry the same box. Raises :class:`SceneFormatError` naming the first bad row."""
        t = self.table(camera)
        rows = np.asarray(dets.det_index, dtype=np.int64)
        if rows.size == 0:
            return rows
        where = f"{t.path}: camera {camera}: frame {frame}"
        bad = (rows < 0) | (rows >= len(t))
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise SceneFormatError(f"{where}: detection {k} has det_index {rows[k]}, not a row of the file "
                                   f"({len(t)} rows); these detections do not come from this file")
        wrong_frame = t.frame_of_row[rows] != frame
        wrong_box = np.any(np.abs(t.xyxy[rows] - dets.xyxy) > BOX_TOLERANCE, axis=1)
        bad = wrong_frame | wrong_box
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            r = int(rows[k])
            if wrong_frame[k]:
                why = f"row {r} is of frame {int(t.frame_of_row[r])}"
            else:
                why = f"row {r} has box {t.xyxy[r].round(2).tolist()}, the detection {dets.xyxy[k].round(2).tolist()}"
            raise SceneFormatError(f"{where}: detection {k} is not aligned with the file: {why}")
        return rows


class FileDetector:
    """:class:`~mtmc3d.perception.protocols.Detector` reading ``<cam>.txt`` files (images are ignored)."""

    def __init__(self, files: DetectionFiles) -> None:
        self.files = files

    def detect(self, frame: int, images: Mapping[str, ImageBGR | None]) -> dict[str, Detections]:
        out = {}
        for cam in images:
            d = self.files.table(cam).frame(frame)
            out[cam] = d.with_(embedding=None, keypoints=None)
        return out


class FileEmbedder:
    """:class:`~mtmc3d.perception.protocols.Embedder` reading ``<cam>.emb.npy`` rows (L2-normalised on read)."""

    def __init__(self, files: DetectionFiles) -> None:
        if not files.has_embeddings:
            missing = [c for c, t in files.tables.items() if t.embedding is None]
            raise SceneFormatError(f"{files.folder}: no embedding file for camera(s) {', '.join(missing)} "
                                   f"(expected {missing[0] if missing else '<cam>'}.emb.npy)")
        self.files = files
        dims = {t.embedding.shape[1] for t in files.tables.values()}  # type: ignore[union-attr]
        if len(dims) > 1:
            raise SceneFormatError(f"{files.folder}: embedding files have different dimensions {sorted(dims)}")
        self._dim = dims.pop() if dims else 0

    @property
    def dim(self) -> int:
        return int(self._dim)

    def embed(self, camera: str, frame: int, image: ImageBGR | None, dets: Detections,
              masks: npt.NDArray[np.bool_] | None = None) -> npt.NDArray[np.float32]:
        rows = self.files.check_rows(camera, frame, dets)
        emb = self.files.table(camera).embedding
        assert emb is not None
        e = np.asarray(emb[rows], dtype=np.float32)
        norm = np.linalg.norm(e, axis=1, keepdims=True)
        return (e / np.maximum(norm, 1e-12)).astype(np.float32)


class FilePoseEstimator:
    """:class:`~mtmc3d.perception.protocols.PoseEstimator` reading ``<cam>.kpt.npy`` rows (CrowdPose-14, or
    COCO-17 converted)."""

    def __init__(self, files: DetectionFiles) -> None:
        if not files.has_keypoints:
            missing = [c for c, t in files.tables.items() if t.keypoints is None]
            raise SceneFormatError(f"{files.folder}: no keypoint file for camera(s) {', '.join(missing)} "
                                   f"(expected {missing[0] if missing else '<cam>'}.kpt.npy)")
        for cam, t in files.tables.items():
            k = t.keypoints.shape[1]  # type: ignore[union-attr]
            if k not in (NUM_KEYPOINTS, 17) and len(t):
                raise SceneFormatError(f"{side_paths(t.path)[1]}: camera {cam}: {k} keypoints per row; expected "
                                       f"{NUM_KEYPOINTS} (CrowdPose) or 17 (COCO)")
        self.files = files

    def estimate(self, camera: str, frame: int, image: ImageBGR | None,
                 dets: Detections) -> npt.NDArray[np.float32]:
        rows = self.files.check_rows(camera, frame, dets)
        kp = self.files.table(camera).keypoints
        assert kp is not None
        k = np.asarray(kp[rows], dtype=np.float32)
        if k.shape[1] == 17:
            return coco17_to_crowdpose14(k)
        if k.shape[1] != NUM_KEYPOINTS:
            return np.zeros((len(rows), NUM_KEYPOINTS, 3), dtype=np.float32)
        return k
