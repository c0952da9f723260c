"""The 2D multi-camera tracker's per-camera output: each tracked row with its *global* id.

:func:`global_id_detections` gives the rows of one camera that belong to an output track, with
``track_id`` = global id; the pipeline streams them to ``--mtmc-out`` track files
(:class:`mtmc3d.io.motdet.TrackWriter`), for 2D multi-camera HOTA. The fixed-size-box baseline of the paper's
Table 2 is the lift stage's ``mode = "baseline"`` (:func:`mtmc3d.lift.baseline.baseline_boxes`).
"""

from __future__ import annotations

from mtmc3d.core.types import Detections
from mtmc3d.mtmc.tracker import MTMCFrame


def global_id_detections(result: MTMCFrame, camera: str, tracked: Detections) -> Detections:
    """The rows of ``tracked`` that belong to an output track, with ``track_id`` replaced by the global id."""
    gid = result.global_ids.get(camera)
    if gid is None:
        return Detections.empty(with_track_id=True)
    keep = gid >= 0
    return tracked[keep].with_(track_id=gid[keep])
