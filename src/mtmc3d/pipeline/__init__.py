"""The online loop of one scene: per-camera inputs (:mod:`~mtmc3d.pipeline.sources`, depth:
:mod:`~mtmc3d.pipeline.depth`) -> single-camera tracking -> multi-camera association -> 3D boxes -> track
state (:mod:`~mtmc3d.pipeline.loop`), and the push API for live streams (:mod:`~mtmc3d.pipeline.live`)."""

from __future__ import annotations

from mtmc3d.pipeline.loop import FrameOutput, Pipeline, RunSummary, clip_frames, track_scene

__all__ = ["FrameOutput", "Pipeline", "RunSummary", "clip_frames", "track_scene"]
