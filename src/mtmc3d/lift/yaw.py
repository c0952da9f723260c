"""Yaw refinement from motion (paper section "Yaw Refinement").

Every ``interval`` frames (paper: 10) a track's world xy is sampled; the heading is
``theta = atan2(y_t - y_{t-10}, x_t - x_{t-10})`` and is updated only when the displacement exceeds
``min_displacement`` (paper: 0.15 m); otherwise the previous yaw is held. The box yaw is
``heading + yaw_offset[class]`` (per-class offset from :class:`mtmc3d.lift.priors.ClassPriors`, because
each asset's local frame relates differently to its direction of travel), wrapped to [-pi, pi).

The sampling clock is per track: a track is sampled when ``interval`` frames have passed since its last
sample (so a track missing on a multiple of 10 is not skipped for a whole interval). State is one anchor
(frame, x, y) and one yaw per track, forgotten after ``forget_frames`` frames unseen.

With ``window > interval`` (our extension) the heading at a sample is that of a least-squares line through
all positions of the last ``window`` frames instead of the two-point difference: a per-frame box centre
jitters by a good fraction of what a slow object moves in ``interval`` frames, and the two-point heading
of a forklift driving straight at walking pace then swings by tens of degrees. The fit gives the velocity
``v`` and, from its residuals, the standard error ``s_v`` of each velocity component; the track counts as
moving (and its heading is updated) when it moved more than ``min_displacement`` over the window and
``|v| > min_z * s_v`` (the heading's standard error below about ``1 / min_z`` rad), so the noise level is
measured per track rather than assumed. A second position series (:meth:`YawRefiner.add_second`, our
extension: the lifter's fitted box centres next to its cluster centres, ``lift.yaw_second``) gives the heading
where its line is the more significant one; whether the track moved stays the first series' call.
With ``refit`` (our extension) the line is refitted every ``refit`` frames between the samples too, and a
significant fit updates the heading: a line over 30 frames already lags
a turning object by half its window, and holding it for a whole interval adds up to ``interval`` frames more.
Whether the track counts as moving (what the still-yaw rules read) is still decided at the samples alone, so
that a slow object's flickering fit does not flip it between moving and stopped.

With ``curvature`` (our extension, off by default: measured +0.2 / +0.6 HOTA on the foreign pair and -0.8 to
+0.1 on our simulator's scenes, docs/benchmarks/world.md) the heading is that of a least-squares quadratic's
velocity at the newest position, where the path bends (its quadratic term above ``curvature_z`` standard
errors) and that velocity passes the same significance test: a line over 30 frames gives the heading of the
window's middle, half a window behind an object driving a curve.

Cost: O(T) per frame with T tracked objects (a dict look-up each), plus O(T * window) at the samples and
refits of the line fit; negligible next to DBSCAN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from mtmc3d.core.angles import wrap_angle
from mtmc3d.core.types import FloatArray
from mtmc3d.lift.priors import ClassPriors


@dataclass
class _TrackYaw:
    anchor_frame: int
    anchor_xy: tuple[float, float]
    last_seen: int
    heading: float | None = None
    moving: bool = False  # moved more than min_displacement over the last interval
    heading_frame: int = -1  # the frame its heading was last measured (-1: never)
    refit_frame: int = -1  # the frame of the last line fit
    history: list[tuple[int, float, float]] | None = None  # (frame, x, y) of the last `window` frames
    second: list[tuple[int, float, float]] | None = None  # the same of a second position series (add_second)


class YawRefiner:
    """Per-track yaw state (one instance per tracker; no shared state)."""

    def __init__(self, priors: ClassPriors, *, interval: int = 10, min_displacement: float = 0.15,
                 default_yaw: float = 0.0, forget_frames: int = 300, window: int = 0, min_z: float = 3.0,
                 refit: int = 0, curvature: bool = False, curvature_z: float = 5.0):
        self.priors = priors
        self.curvature = bool(curvature)
        self.curvature_z = float(curvature_z)
        self.window = int(window)  # <= interval: the paper's two-point heading
        self.min_z = float(min_z)
        self.interval = int(interval)
        self.refit = int(refit) if 0 < int(refit) < self.interval else self.interval  # line-fit headings only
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
            if not (math.isfinite(x) and math.isfinite(y)):  # Python floats: math's test, as numpy's
                continue
            st = self._tracks.get(tid)
            line = self.window > self.interval
            if st is None:
                self._tracks[tid] = _TrackYaw(anchor_frame=frame, anchor_xy=(x, y), last_seen=frame,
                                              history=[(frame, x, y)] if line else None)
                continue
            st.last_seen = frame
            if line:
                assert st.history is not None
                st.history.append((frame, x, y))
                while st.history[0][0] <= frame - self.window:
                    st.history.pop(0)
                while st.second and st.second[0][0] <= frame - self.window:  # a track not fitted for a while
                    st.second.pop(0)
            sample = frame - st.anchor_frame >= self.interval
            if line and not sample and frame - max(st.refit_frame, st.anchor_frame) >= self.refit:
                heading = self._steadier(st)  # a refit between samples: the heading only
                st.refit_frame = frame
                if heading is not None:
                    st.heading, st.heading_frame = heading, frame
                continue
            if not sample:
                continue
            heading = self._steadier(st) if line else self._two_point(st, x, y)
            st.moving = heading is not None
            if heading is not None:
                st.heading = heading
                st.heading_frame = frame
            st.anchor_frame, st.anchor_xy = frame, (x, y)
        self._forget(frame)
        return self.current(ids, class_ids)

    def _two_point(self, st: _TrackYaw, x: float, y: float) -> float | None:
        """The paper's heading: the displacement since the anchor, if longer than ``min_displacement``."""
        dx, dy = x - st.anchor_xy[0], y - st.anchor_xy[1]
        return float(np.arctan2(dy, dx)) if np.hypot(dx, dy) > self.min_displacement else None

    def add_second(self, frame: int, track_ids: npt.ArrayLike, xy: npt.ArrayLike) -> None:
        """Feed a second position series of tracks already fed to :meth:`update` (line-fit headings only; the
        lifter's fitted box centres, after the frame's heading was taken): see :meth:`_steadier`. Non-finite
        rows are skipped."""
        if self.window <= self.interval:
            return
        pos = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        for tid, (x, y) in zip(np.asarray(track_ids, dtype=np.int64).tolist(), pos.tolist(), strict=True):
            st = self._tracks.get(tid)
            if st is None or not (math.isfinite(x) and math.isfinite(y)):
                continue
            if st.second is None:
                st.second = []
            st.second.append((frame, x, y))
            while st.second[0][0] <= frame - self.window:
                st.second.pop(0)

    def _steadier(self, st: _TrackYaw) -> float | None:
        """The line-fit heading (None: not moving) from the track's two position series. Whether the track moved
        (more than ``min_displacement`` over the window) is the first series' call alone: the second one, the
        fitted box centres, may drift with the yaw they were fitted at, so that a still box would seem to
        move. Where it moved, the heading is that of the series whose line passes the significance test with
        the larger ``|v| / s_v``."""
        first = self._line_fit(st.history)
        if first is None or not first[2]:
            return None
        best, series = (first, st.history) if first[3] else (None, None)
        if st.second is not None:
            other = self._line_fit(st.second)
            if other is not None and other[2] and other[3] and (best is None or other[1] > best[1]):
                best, series = other, st.second
        if best is None:
            return None
        if self.curvature:
            end = self._end_velocity(series)
            if end is not None:
                return end
        return best[0]

    def _end_velocity(self, history: list[tuple[int, float, float]] | None) -> float | None:
        """The heading of a least-squares quadratic's velocity at the newest of ``history``'s positions where it
        exceeds ``min_z`` of its standard error (None: fewer than 6 positions, or not significant)."""
        if history is None or len(history) < 6:
            return None
        h = np.asarray(history, dtype=np.float64)
        t = h[:, 0] - h[:, 0].mean()
        X = np.column_stack([np.ones_like(t), t, t * t])
        xtx = X.T @ X
        try:
            inv = np.linalg.inv(xtx)
        except np.linalg.LinAlgError:
            return None
        beta = inv @ (X.T @ h[:, 1:])  # (3, 2)
        resid = h[:, 1:] - X @ beta
        dof = 2 * (h.shape[0] - 3)
        g = np.array([0.0, 1.0, 2.0 * t[-1]])
        v = g @ beta  # (2,) velocity at the newest position, m per frame
        s2 = float(np.sum(resid * resid)) / dof
        var = float(g @ inv @ g) * s2
        speed = float(np.hypot(v[0], v[1]))
        if var > 0 and speed <= self.min_z * math.sqrt(var):
            return None
        # only a path that bends: the quadratic term stands out from its noise (else the line's heading holds)
        bend = float(np.hypot(beta[2, 0], beta[2, 1]))
        if bend <= self.curvature_z * math.sqrt(max(float(inv[2, 2]) * s2, 0.0)):
            return None
        return float(np.arctan2(v[1], v[0]))

    def _line_fit(self, history: list[tuple[int, float, float]] | None) -> tuple[float, float, bool, bool] | None:
        """``(heading, |v| / s_v, moved more than min_displacement, |v| > min_z s_v)`` of the least-squares
        velocity over ``history`` (see the module docstring), or None for fewer than 3 positions."""
        if history is None or len(history) < 3:
            return None
        h = np.asarray(history, dtype=np.float64)
        t = h[:, 0] - h[:, 0].mean()
        stt = float(t @ t)
        if stt <= 0:
            return None
        p = h[:, 1:] - h[:, 1:].mean(axis=0)
        v = t @ p / stt  # (2,) velocity, m per frame
        speed = float(np.hypot(v[0], v[1]))
        moved = speed * (h[-1, 0] - h[0, 0]) > self.min_displacement
        resid = p - t[:, None] * v[None, :]
        dof = 2 * (h.shape[0] - 2)
        s_v = float(np.sqrt(np.sum(resid * resid) / dof / stt)) if dof > 0 else 0.0
        z = speed / s_v if s_v > 0 else math.inf
        return float(np.arctan2(v[1], v[0])), z, moved, speed > self.min_z * s_v

    def _forget(self, frame: int) -> None:
        stale = [t for t, st in self._tracks.items() if frame - st.last_seen > self.forget_frames]
        for t in stale:
            del self._tracks[t]
