"""The bias of boxes one camera alone placed, learned from the tracks' own rows and taken out before smoothing.

A box fitted to the points one camera sees of an object is pulled along that camera's viewing ray (the
visible surface is one side of the object, and how the lift compensates for it depends on the class's shape
and pose); a box two or more cameras saw is placed from several sides. On every track, the rows of one
camera that lie between two rows of several cameras at most ``window`` frames apart are compared with the
straight line between those two rows: the component of the difference along the ray from the camera's
centre to the box (positive = farther from the camera) is collected per class, and its median is the
class's bias. :meth:`ViewBias.apply` moves every observed one-camera row of the class back along its ray by
it. Classes with fewer than ``min_samples`` such rows keep their rows as they are.

What it recovers is the difference between the one-camera bias and the part of it the rows of several cameras
share, so less than the ground truth shows (docs/benchmarks/refine.md: against the ground truth, humanoids'
one-camera boxes lie 3-16 cm too far from the camera; learned here 0-8 cm).

Cost: O(n log n) per track of n rows; memory O(classes x bins) (a fixed histogram per class).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import numpy.typing as npt

from mtmc3d.core.types import NUM_CLASSES, FloatArray
from mtmc3d.geometry.camera import Camera
from mtmc3d.refine.store import Track

BIN = 0.002       # metres per histogram bin
HALF_RANGE = 1.0  # along-ray differences beyond +-1 m are clipped into the end bins (wrong associations)


def _single_camera(t: Track) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.int64]]:
    """(n,) the observed rows one camera alone saw, and (n,) that camera's index (-1 elsewhere)."""
    mask = t.cameras.astype(np.int64)
    one = t.observed & (t.views == 1) & (mask > 0) & ((mask & (mask - 1)) == 0)
    idx = np.full(len(t), -1, dtype=np.int64)
    if one.any():
        idx[one] = np.frexp(mask[one].astype(np.float64))[1] - 1  # exact log2 of a power of two
    return one, idx


@dataclass
class ViewBias:
    """Per-class along-ray bias of one-camera rows (module docstring): :meth:`add` tracks, then
    :meth:`bias`; :meth:`apply` corrects a track."""

    cameras: Mapping[str, Camera]
    camera_ids: Sequence[str]
    window: int
    min_samples: int = 50
    min_views: int = 2
    hist: npt.NDArray[np.int64] = field(default_factory=lambda: np.zeros(
        (NUM_CLASSES, int(round(2 * HALF_RANGE / BIN)) + 1), dtype=np.int64))
    learned: FloatArray = field(default_factory=lambda: np.zeros(NUM_CLASSES))

    def __post_init__(self) -> None:
        centres = [np.asarray(self.cameras[c].centre, dtype=np.float64).ravel()[:2] if c in self.cameras
                   else np.full(2, np.nan) for c in self.camera_ids]
        self._xy = np.asarray(centres, dtype=np.float64).reshape(-1, 2)

    def _rays(self, xy: FloatArray, cam: npt.NDArray[np.int64]) -> FloatArray:
        """(n, 2) unit vectors from camera ``cam`` (n,) to the floor positions ``xy`` (n, 2); NaN where there is
        no direction (a camera missing from the calibration, a NaN centre, a box under the camera)."""
        d = xy - self._xy[cam]
        norm = np.linalg.norm(d, axis=1, keepdims=True)
        with np.errstate(invalid="ignore"):
            return np.where(norm > 1e-9, d / np.maximum(norm, 1e-9), np.nan)

    def add(self, t: Track) -> None:
        """Collect one track's one-camera rows bracketed by rows of several cameras (module docstring)."""
        one, cam = _single_camera(t)
        multi = t.observed & (t.views >= self.min_views)
        if not one.any() or int(multi.sum()) < 2 or not len(self._xy) or not 0 <= t.class_id < NUM_CLASSES:
            return
        fm, xm = t.frame[multi], t.centre[multi, :2]
        rows = np.flatnonzero(one & (cam < len(self._xy)))
        fs = t.frame[rows]
        k = np.searchsorted(fm, fs)
        ok = (k > 0) & (k < fm.size)
        k, rows, fs = k[ok], rows[ok], fs[ok]
        a, b = fm[k - 1], fm[k]
        near = (b - a) <= self.window
        if not near.any():
            return
        k, rows, fs, a, b = k[near], rows[near], fs[near], a[near], b[near]
        w = ((fs - a) / (b - a))[:, None]
        ref = xm[k - 1] * (1 - w) + xm[k] * w
        xy = t.centre[rows, :2]
        ray = self._rays(xy, cam[rows])
        along = np.sum((xy - ref) * ray, axis=1)
        along = along[np.isfinite(along)]
        pos = np.clip(np.round((along + HALF_RANGE) / BIN).astype(np.int64), 0, self.hist.shape[1] - 1)
        np.add.at(self.hist[t.class_id], pos, 1)

    def bias(self) -> FloatArray:
        """(C,) the learned median along-ray bias per class (0 where fewer than ``min_samples`` rows); sets
        :attr:`learned`."""
        out = np.zeros(NUM_CLASSES)
        cum = np.cumsum(self.hist, axis=1)
        for c in range(NUM_CLASSES):
            n = int(cum[c, -1])
            if n >= max(self.min_samples, 1):
                out[c] = float(np.searchsorted(cum[c], 0.5 * n)) * BIN - HALF_RANGE
        self.learned = out
        return out

    def apply(self, t: Track) -> Track:
        """``t`` with its observed one-camera rows moved back along their rays by the class's bias."""
        b = float(self.learned[t.class_id]) if 0 <= t.class_id < NUM_CLASSES else 0.0
        if b == 0.0 or not len(t):
            return t
        one, cam = _single_camera(t)
        rows = np.flatnonzero(one & (cam < len(self._xy)))
        if not rows.size:
            return t
        ray = self._rays(t.centre[rows, :2], cam[rows])
        ok = np.isfinite(ray).all(axis=1)
        centre = t.centre.copy()
        centre[rows[ok], :2] -= b * ray[ok]
        return replace(t, centre=centre)
