"""Single-camera tracking: OC-SORT, Deep OC-SORT and a SORT baseline, our own numpy/scipy implementation.

``make_tracker(config)`` returns one tracker per camera with

* ``update(dets: Detections) -> Detections`` — call once per frame (also for empty frames); returns the input
  rows matched to output tracks (original boxes, embeddings and ``det_index`` kept, ``track_id`` >= 1 set,
  unique per tracker instance, i.e. per camera);
* ``track_embedding(track_ids) -> (N, D)`` — the tracks' Dynamic-Appearance EMA embeddings.

Modules: :mod:`~mtmc3d.sct.kalman` (batched box Kalman filter + ORU), :mod:`~mtmc3d.sct.association` (cost
functions, rows = tracks), :mod:`~mtmc3d.sct.ocsort` (the tracker), :mod:`~mtmc3d.sct.deepocsort`
(appearance), :mod:`~mtmc3d.sct.config` (``SCTConfig``).
"""

from __future__ import annotations

from typing import Protocol

import numpy.typing as npt

from mtmc3d.core.types import Detections
from mtmc3d.sct.config import SCTConfig
from mtmc3d.sct.ocsort import CMCHook, Features, OCSortTracker

__all__ = ["CMCHook", "Features", "OCSortTracker", "SCTConfig", "Tracker", "make_tracker"]


class Tracker(Protocol):
    """What the pipeline needs of a single-camera tracker."""

    def update(self, dets: Detections) -> Detections: ...

    def track_embedding(self, track_ids: npt.ArrayLike) -> npt.NDArray: ...


def make_tracker(config: SCTConfig | None = None, *, camera: str | None = None,
                 cmc: CMCHook | None = None) -> OCSortTracker:
    """A fresh tracker for one camera as selected by ``config.method`` (default config: Deep OC-SORT).

    ``camera`` names the camera in error messages; ``cmc`` is the optional camera-motion-compensation hook
    (static cameras need none)."""
    cfg = config if config is not None else SCTConfig()
    return OCSortTracker(cfg, features=Features.for_config(cfg), camera=camera, cmc=cmc)
