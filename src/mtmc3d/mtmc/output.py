"""Outputs of the 2D multi-camera tracker.

* Per-camera MOT track files with *global* ids (``frame,id,left,top,width,height,score,class_id``, frame
  1-based, via :func:`mtmc3d.io.motdet.write_tracks`), for 2D multi-camera HOTA.
* The paper's baseline 3D output (Table 2, first rows): a fixed class-size box standing on the floor at each
  track's ground point, ``centre = (x, y, h / 2)``, ``size = priors[class]`` (w, l, h) and yaw
  ``default_yaw``; written as an AIC25 submission via :mod:`mtmc3d.io.submission`.

:class:`MTMCRecorder` collects frames as the tracker produces them (O(rows) memory, the output itself) and
writes both formats atomically.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from mtmc3d.mtmc.tracker import MTMCFrame
from mtmc3d.types import NUM_CLASSES, Boxes3D, Detections, default_sizes

if TYPE_CHECKING:
    from mtmc3d.io.submission import BoxTable

FloatArray = npt.NDArray[np.float64]


def _check_priors(priors: npt.ArrayLike | None) -> FloatArray:
    p = default_sizes() if priors is None else np.asarray(priors, dtype=np.float64)
    if p.shape != (NUM_CLASSES, 3) or not np.all(np.isfinite(p)) or np.any(p <= 0):
        raise ValueError(f"size priors: expected a positive finite ({NUM_CLASSES}, 3) array of (w, l, h) in "
                         f"metres, got shape {p.shape}")
    return p


def baseline_boxes(result: MTMCFrame, priors: npt.ArrayLike | None = None, default_yaw: float = 0.0) -> Boxes3D:
    """Fixed class-size 3D boxes at the output tracks' ground points.

    Args:
        result: one frame of the multi-camera tracker.
        priors: (NUM_CLASSES, 3) sizes (w, l, h) in metres indexed by class id; ``types.default_sizes()``
            when None.
        default_yaw: yaw of every box (radians; the baseline has no orientation estimate).

    Returns:
        T boxes in the world frame with ``track_id`` = global id and ``score`` = track score.
    """
    p = _check_priors(priors)
    size = p[result.class_id]
    centre = np.column_stack([result.xy, size[:, 2] * 0.5]) if len(result) else np.zeros((0, 3))
    return Boxes3D(centre=centre, size=size.reshape(-1, 3), yaw=np.full(len(result), float(default_yaw)),
                   class_id=result.class_id, score=result.score, track_id=result.track_id)


def global_id_detections(result: MTMCFrame, camera: str, tracked: Detections) -> Detections:
    """The rows of ``tracked`` that belong to an output track, with ``track_id`` replaced by the global id."""
    gid = result.global_ids.get(camera)
    if gid is None:
        return Detections.empty(with_track_id=True)
    keep = gid >= 0
    return tracked[keep].with_(track_id=gid[keep])


class MTMCRecorder:
    """Collects the tracker's frames and writes MOT files and the baseline submission.

    Args:
        camera_ids: cameras to write MOT files for.
        priors: class size priors for the baseline boxes (``types.default_sizes()`` when None).
    """

    def __init__(self, camera_ids: tuple[str, ...] | list[str], priors: npt.ArrayLike | None = None) -> None:
        self.camera_ids = tuple(camera_ids)
        self.priors = _check_priors(priors)
        self._mot: dict[str, list[tuple[int, Detections]]] = {c: [] for c in self.camera_ids}
        self._boxes: list[tuple[int, Boxes3D]] = []

    def add(self, result: MTMCFrame, tracked: Mapping[str, Detections]) -> None:
        """Record one frame (``tracked`` = the rows the tracker was given)."""
        for cam in self.camera_ids:
            if cam in tracked and cam in result.global_ids:
                d = global_id_detections(result, cam, tracked[cam])
                if len(d):
                    self._mot[cam].append((result.frame, d))
        self._boxes.append((result.frame, baseline_boxes(result, self.priors)))

    def write_mot(self, out_dir: str | Path) -> list[Path]:
        """Write ``<out_dir>/<cam>.txt`` per camera (global ids); returns the paths."""
        from mtmc3d.io.motdet import write_tracks

        paths = []
        for cam in self.camera_ids:
            p = Path(out_dir) / f"{cam}.txt"
            write_tracks(p, self._mot[cam])
            paths.append(p)
        return paths

    def table(self, scene_id: int) -> BoxTable:
        """The recorded baseline boxes as a submission table (sorted canonically)."""
        from mtmc3d.io.submission import BoxTable

        return BoxTable.concat([BoxTable.from_boxes(scene_id, f, b) for f, b in self._boxes if len(b)]).sorted()

    def write_submission(self, path: str | Path, scene_id: int) -> None:
        """Write the baseline 3D output as AIC25 submission text (atomic)."""
        from mtmc3d.io.submission import write_submission

        write_submission(path, self.table(scene_id))
