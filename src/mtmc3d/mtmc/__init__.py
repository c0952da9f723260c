"""2D multi-camera tracking (paper section "Enhanced 2D Multi-Camera Tracking").

Spatial association clusters each frame's single-camera tracks of all cameras into entities
(:mod:`mtmc3d.mtmc.spatial`); temporal association gives the clusters global ids by MOT ID consistency with
optional track splitting (:mod:`mtmc3d.mtmc.temporal`) or by the Hungarian baseline
(:mod:`mtmc3d.mtmc.hungarian`). :class:`MultiCameraTracker` runs both online;
:func:`~mtmc3d.mtmc.output.global_id_detections` gives each camera's rows with their global ids.
"""

from __future__ import annotations

from mtmc3d.mtmc.config import MTMCConfig
from mtmc3d.mtmc.output import global_id_detections
from mtmc3d.mtmc.tracker import MTMCFrame, MultiCameraTracker

__all__ = ["MTMCConfig", "MTMCFrame", "MultiCameraTracker", "global_id_detections"]
