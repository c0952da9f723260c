"""Late 3D bounding-box aggregation (paper section "Late 3D Bounding Box Aggregation").

Masks + depth of every camera -> world point cloud per global track -> DBSCAN -> box -> IoA fusion ->
yaw refinement; or the fixed class-mean box baseline. Entry point: :class:`Lifter`, which reads each frame's
:class:`~mtmc3d.core.types.GlobalTracks` (the multi-camera stage's :class:`~mtmc3d.mtmc.MTMCFrame`).
"""

from __future__ import annotations

from mtmc3d.lift.baseline import baseline_boxes
from mtmc3d.lift.config import LiftConfig
from mtmc3d.lift.fusion import fuse_boxes
from mtmc3d.lift.lifter import Lifter, make_segmenter
from mtmc3d.lift.priors import ClassPriors, learn_priors, learn_priors_from_frames
from mtmc3d.lift.segment import (
    BoxSegmenter,
    CameraView,
    DepthSegmenter,
    MaskSet,
    OracleSegmenter,
    PerceptionSegmenter,
    Segmenter,
    erode_union,
)
from mtmc3d.lift.yaw import YawRefiner

__all__ = [
    "BoxSegmenter",
    "CameraView",
    "ClassPriors",
    "DepthSegmenter",
    "LiftConfig",
    "Lifter",
    "MaskSet",
    "OracleSegmenter",
    "PerceptionSegmenter",
    "Segmenter",
    "YawRefiner",
    "baseline_boxes",
    "erode_union",
    "fuse_boxes",
    "learn_priors",
    "learn_priors_from_frames",
    "make_segmenter",
]
