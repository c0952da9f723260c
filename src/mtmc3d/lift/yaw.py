"""Yaw refinement from motion (paper section "Yaw Refinement").

Every ``interval`` frames (paper: 10) a track's world xy is sampled; the heading is
``theta = atan2(y_t - y_{t-10}, x_t - x_{t-10})`` and is updated only when the displacement exceeds
``min_displacement`` (paper: 0.15 m); otherwise the previous yaw is held. The box yaw is
``heading + yaw_offset[class]`` (per-class offset from :class:`mtmc3d.lift.priors.ClassPriors`, because
each asset's local frame relates differently to its direction of travel), wrapped to [-pi, pi).

The sampling clock is per track: a track is sampled when ``interval`` frames have passed since its last
sample (so a track missing on a multiple of 10 is not skipped for a whole interval). State is one anchor
(frame, x, y) and one yaw per track, forgotten after ``forget_frames`` frames unseen.

Cost: O(T) per frame with T tracked objects (a dict look-up each); negligible next to DBSCAN.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mtmc3d.lift.priors import ClassPriors, wrap_angle
from mtmc3d.types import FloatArray


@dataclass
class _TrackYaw:
    anchor_frame: int
    anchor_xy: tuple[float, float]
    last_seen: int
    heading: float | None = None
    moving: bool = False  # moved more than min_displacement over the last interval
    heading_frame: int = -1  # the frame its heading was last measured (-1: never)


class YawRefiner:
    """Per-track yaw state (one instance per tracker; no shared state)."""

    def __init__(self, priors: ClassPriors, *, interval: int = 10, min_displacement: float = 0.15,
                 default_yaw: float = 0.0, forget_frames: int = 300):
        self.priors = priors
        self.interval = int(interval)
        self.min_displacement = float(min_displacement)
        self.default_yaw = float(default_yaw)
        self.forget_frames = int(forget_frames)
        self._tracks: dict[int, _TrackYaw] = {}

    def __len__(self) -> int:
        return len(self._tracks)

    def current(self, track_ids: npt.ArrayLike, class_ids: npt.ArrayLike) -> FloatArray:
        """(T,) yaw (rad) of the given tracks from their held headings, without updating anything."""
        ids = np.asarray(track_ids, dtype=np.int64)
        cls = np.asarray(class_ids, dtype=np.int64)
        out = np.full(ids.shape[0], self.default_yaw)
        for k, tid in enumerate(ids.tolist()):
            st = self._tracks.get(tid)
            if st is not None and st.heading is not None:
                out[k] = st.heading + self.priors.yaw_offset[cls[k]]
        return wrap_angle(out) if ids.size else out

    def has_heading(self, track_ids: npt.ArrayLike) -> npt.NDArray[np.bool_]:
        """(T,) whether each track has a motion heading yet (False: its yaw is ``default_yaw``)."""
        ids = np.asarray(track_ids, dtype=np.int64).reshape(-1)
        out = np.zeros(ids.shape[0], dtype=bool)
        for k, tid in enumerate(ids.tolist()):
            st = self._tracks.get(tid)
            out[k] = st is not None and st.heading is not None
        return out

    def moving(self, track_ids: npt.ArrayLike) -> npt.NDArray[np.bool_]:
        """(T,) whether each track moved more than ``min_displacement`` over its last sampling interval."""
        ids = np.asarray(track_ids, dtype=np.int64).reshape(-1)
        out = np.zeros(ids.shape[0], dtype=bool)
        for k, tid in enumerate(ids.tolist()):
            st = self._tracks.get(tid)
            out[k] = st is not None and st.moving
        return out

    def heading_frames(self, track_ids: npt.ArrayLike) -> npt.NDArray[np.int64]:
        """(T,) the frame each track's heading was last measured (-1: no heading yet)."""
        ids = np.asarray(track_ids, dtype=np.int64).reshape(-1)
        out = np.full(ids.shape[0], -1, dtype=np.int64)
        for k, tid in enumerate(ids.tolist()):
            st = self._tracks.get(tid)
            if st is not None:
                out[k] = st.heading_frame
        return out

    def update(self, frame: int, track_ids: npt.ArrayLike, class_ids: npt.ArrayLike,
               xy: npt.ArrayLike) -> FloatArray:
        """Feed the world xy (T, 2) metres of tracks seen at ``frame``; returns their (T,) yaw in radians.

        Rows with a non-finite position keep their held yaw and do not move the anchor.
        """
        ids = np.asarray(track_ids, dtype=np.int64)
        pos = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        for tid, (x, y) in zip(ids.tolist(), pos.tolist(), strict=True):
            if not (np.isfinite(x) and np.isfinite(y)):
                continue
            st = self._tracks.get(tid)
            if st is None:
                self._tracks[tid] = _TrackYaw(anchor_frame=frame, anchor_xy=(x, y), last_seen=frame)
                continue
            st.last_seen = frame
            if frame - st.anchor_frame < self.interval:
                continue
            dx, dy = x - st.anchor_xy[0], y - st.anchor_xy[1]
            st.moving = bool(np.hypot(dx, dy) > self.min_displacement)
            if st.moving:
                st.heading = float(np.arctan2(dy, dx))
                st.heading_frame = frame
            st.anchor_frame, st.anchor_xy = frame, (x, y)
        self._forget(frame)
        return self.current(ids, class_ids)

    def _forget(self, frame: int) -> None:
        stale = [t for t, st in self._tracks.items() if frame - st.last_seen > self.forget_frames]
        for t in stale:
            del self._tracks[t]
