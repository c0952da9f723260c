"""The online motion heading's lag, learned from the output and taken out (offline pass, :mod:`mtmc3d.refine`).

The online yaw of a moving object comes from a line fitted to its last ``lift.yaw_window`` positions
(:mod:`mtmc3d.lift.yaw`): the heading of the window's middle, some frames behind the object, so in every turn
the box points where the object was heading a moment ago. Offline the later yaws are known: a moving frame
takes the yaw its track has ``L`` frames later. ``L`` is learned from the output itself, as the shift that
best aligns the tracks' smoothed yaws with the heading of their smoothed velocities (the fixed-interval
smoother's velocity does not lag) on the frames where both are moving (:func:`mtmc3d.refine.turns.still_frames`):
the mean of ``cos 2 (yaw[t + L] - heading[t] - yaw_offset)`` (modulo pi: a box's yaw) is largest, over
``L = 0 .. max_lag``. ``L = 0`` (nothing moves) where fewer than ``min_frames`` frames take part.

Cost: O(M * max_lag) over the M moving frames of the output, one pass; O(max_lag) memory.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from mtmc3d.core.types import FloatArray


class YawLag:
    """Accumulates the alignment of yaws shifted by 0 .. ``max_lag`` frames with the motion heading."""

    def __init__(self, max_lag: int, *, min_frames: int = 300):
        self.max_lag = max(int(max_lag), 0)
        self.min_frames = int(min_frames)
        self._score = np.zeros(self.max_lag + 1)
        self._count = np.zeros(self.max_lag + 1, dtype=np.int64)

    def add(self, velocity: FloatArray, yaw: FloatArray, moving: npt.NDArray[np.bool_], offset: float) -> None:
        """One track's dense frames: smoothed velocity (m, 2), smoothed yaw (m,), which frames move, and its
        class's heading-to-yaw offset."""
        v = np.asarray(velocity, dtype=np.float64).reshape(-1, 2)
        y = np.asarray(yaw, dtype=np.float64).reshape(-1)
        mv = np.asarray(moving, dtype=bool).reshape(-1)
        h = np.arctan2(v[:, 1], v[:, 0]) + offset
        m = y.size
        for lag in range(min(self.max_lag, m - 1) + 1):
            ok = mv[: m - lag] & mv[lag:]
            if ok.any():
                self._score[lag] += float(np.cos(2.0 * (y[lag:][ok] - h[: m - lag][ok])).sum())
                self._count[lag] += int(ok.sum())

    def lag(self) -> int:
        """The learned shift in frames (0 with too little motion)."""
        if self._count[0] < self.min_frames:
            return 0
        mean = np.where(self._count > 0, self._score / np.maximum(self._count, 1), -np.inf)
        return int(np.argmax(mean))


def shift_moving(yaw: FloatArray, moving: npt.NDArray[np.bool_], lag: int) -> FloatArray:
    """(m,) ``yaw`` with each moving frame that has a moving frame ``lag`` later taking that frame's yaw."""
    out = np.array(yaw, dtype=np.float64, copy=True)
    m = out.size
    if lag <= 0 or m <= lag:
        return out
    mv = np.asarray(moving, dtype=bool)
    ok = np.zeros(m, dtype=bool)
    ok[: m - lag] = mv[: m - lag] & mv[lag:]
    idx = np.flatnonzero(ok)
    out[idx] = yaw[idx + lag]
    return out
