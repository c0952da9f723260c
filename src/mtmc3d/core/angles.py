"""Angle wrapping shared by the lift, the track state and the offline refinement.

``wrap_angle`` brings angles to [-pi, pi) (a heading); ``wrap_half_turn`` to [-pi/2, pi/2) (a box's yaw or a
difference of yaws modulo pi: a box is symmetric under a half turn). O(n) elementwise.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt


def wrap_angle(a: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Angles wrapped to [-pi, pi)."""
    return (np.asarray(a, dtype=np.float64) + np.pi) % (2 * np.pi) - np.pi


def wrap_half_turn(a: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Angles wrapped to [-pi/2, pi/2): modulo pi."""
    return (np.asarray(a, dtype=np.float64) + 0.5 * np.pi) % np.pi - 0.5 * np.pi


__all__ = ["wrap_angle", "wrap_half_turn"]
