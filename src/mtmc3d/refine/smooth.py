"""Fixed-interval smoothing of a track's floor position and yaw, with noise levels learned from the data.

**Centre** -- the constant-velocity model of the online track state (state ``p, v`` per axis, continuous
white-noise acceleration of spectral density ``q^2``, measurement = the output centre with standard deviation
``r``). The Rauch-Tung-Striebel smoother's mean is the maximiser of the joint Gaussian density of all states
given all measurements, i.e. the solution of one symmetric positive definite block-tridiagonal system (the
information form of the RTS smoother): with ``A = Q^-1`` and ``F = [[1, h], [0, 1]]`` each transition adds
``F^T A F``, ``A`` and ``-A F`` to the blocks of its two frames, each measurement ``1 / r^2`` to its frame's
position. :func:`cv_smooth` builds that band for every frame from the track's first to its last (a frame
without a measurement -- a miss, a coasted box, a gap between relinked tracklets -- is interpolated by the
model) and solves it with a banded Cholesky factorisation (``scipy.linalg.solveh_banded``): O(n) for a track
spanning n frames, both axes at once, no Python loop over frames.

**Yaw** -- boxes are symmetric under a half turn, so the yaw is smoothed as the doubled-angle unit vector
``(cos 2y, sin 2y)`` with a random-walk model (the same banded solve, one state per frame) and mapped back to
the branch nearest the frame's yaw.

**Noise levels** (:class:`NoiseStats`) -- per class, from second (position) and first (yaw vector)
differences of consecutive observed rows of every track of the output: for the constant-velocity model
``Var(d2) = 6 r^2 + 2/3 q^2 h^3`` and ``Cov(d2_t, d2_t+1) = -4 r^2 + 1/6 q^2 h^3``; for the random walk
``Var(d1) = 2 r^2 + s^2``, ``Cov(d1_t, d1_t+1) = -r^2``. The moments are accumulated over rows after
clipping each difference at :data:`CLIP_MADS` median absolute deviations (jumps of a wrong association are
not noise); O(n) per track, O(classes) memory.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from scipy.linalg import solveh_banded

from mtmc3d.core.types import NUM_CLASSES, FloatArray, IntArray

CLIP_MADS = 5.0
EPS_PRECISION = 1e-6       # a vague prior on every state (a track with one measurement has no velocity)
MIN_STD = 0.005            # floor of a learned measurement standard deviation (m, or yaw-vector units)
OUTLIER_STDS = 5.0         # a measurement this many robust residual scales off the smoothed track is dropped


def _columns(z: npt.ArrayLike, n: int) -> FloatArray:
    """``z`` as an (n, k) float64 matrix (a vector is one column)."""
    a = np.asarray(z, dtype=np.float64)
    return a.reshape(n, a.shape[-1] if a.ndim > 1 else 1)


def cv_smooth(frame: IntArray, z: FloatArray, fps: float, q: float, r: float,
              weight: FloatArray | None = None) -> tuple[IntArray, FloatArray, FloatArray]:
    """Constant-velocity fixed-interval smoothing of measurements ``z`` (n, k) taken at increasing ``frame``
    (n,): returns ``(frames, position, velocity)`` for every frame from ``frame[0]`` to ``frame[-1]``
    ((m,), (m, k) metres, (m, k) metres per second). ``q``: acceleration noise (m/s^2 / sqrt(s)), ``r``:
    measurement standard deviation (m); ``weight`` (n,) in [0, 1] scales each measurement's precision (0 =
    ignored)."""
    frame = np.asarray(frame, dtype=np.int64)
    z = _columns(z, frame.size)
    if frame.size == 0:
        return frame, z, z.copy()
    t0 = int(frame[0])
    m = int(frame[-1]) - t0 + 1
    if m == 1:
        return frame[:1].copy(), z.mean(axis=0, keepdims=True), np.zeros((1, z.shape[1]))
    idx = frame - t0
    h = 1.0 / fps
    q2 = max(q, 1e-6) ** 2
    a, b, c = 12.0 / (q2 * h ** 3), -6.0 / (q2 * h ** 2), 4.0 / (q2 * h)
    ab = np.zeros((4, 2 * m))
    dp = np.full(m, EPS_PRECISION)
    dv = np.full(m, EPS_PRECISION)
    off = np.zeros(m)                       # block (i, i) off-diagonal
    dp[1:] += a
    dv[1:] += c
    off[1:] += b
    dp[:-1] += a
    off[:-1] += a * h + b
    dv[:-1] += a * h * h + 2 * b * h + c
    w = np.full(frame.size, 1.0 / max(r, 1e-6) ** 2)
    if weight is not None:
        w = w * np.asarray(weight, dtype=np.float64)
    np.add.at(dp, idx, w)
    ab[0, 0::2], ab[0, 1::2] = dp, dv
    ab[1, 0::2] = off
    ab[1, 1:-1:2] = -(a * h + b)            # J[2i+2, 2i+1]
    ab[2, 0:-2:2] = -a                      # J[2i+2, 2i]
    ab[2, 1:-2:2] = -(b * h + c)            # J[2i+3, 2i+1]
    ab[3, 0:-2:2] = -b                      # J[2i+3, 2i]
    rhs = np.zeros((2 * m, z.shape[1]))
    np.add.at(rhs, 2 * idx, w[:, None] * z)
    sol = solveh_banded(ab, rhs, lower=True, check_finite=False)
    return np.arange(t0, t0 + m, dtype=np.int64), sol[0::2], sol[1::2]


def robust_cv_smooth(frame: IntArray, z: FloatArray, fps: float, q: float, r: float, *, rounds: int = 2,
                     reject: float = OUTLIER_STDS) -> tuple[IntArray, FloatArray, FloatArray, npt.NDArray[np.bool_]]:
    """:func:`cv_smooth` that drops outlying measurements (a box of one frame placed on another object): after
    each of ``rounds`` solves, a measurement farther from the smoothed track than ``reject`` times the
    track's robust residual scale (at least ``r``) gets weight 0, and the track is solved again. Returns
    ``(frames, position, velocity, inlier (n,))``."""
    weight = np.ones(frame.size)
    frames, p, v = cv_smooth(frame, z, fps, q, r)
    for _ in range(rounds):
        res = np.linalg.norm(z - p[frame - frame[0]], axis=1)
        scale = max(1.4826 * float(np.median(res)), r) if res.size else r
        new = (res <= reject * scale).astype(np.float64)
        if np.array_equal(new, weight) or not new.any():
            break
        weight = new
        frames, p, v = cv_smooth(frame, z, fps, q, r, weight)
    return frames, p, v, weight > 0


def rw_smooth(frame: IntArray, z: FloatArray, s: float, r: float) -> tuple[IntArray, FloatArray]:
    """Random-walk fixed-interval smoothing (per-frame step standard deviation ``s``, measurement standard
    deviation ``r``) of ``z`` (n, k) at increasing ``frame``: ``(frames, values (m, k))`` for every frame from
    the first to the last."""
    frame = np.asarray(frame, dtype=np.int64)
    z = _columns(z, frame.size)
    if frame.size == 0:
        return frame, z
    t0 = int(frame[0])
    m = int(frame[-1]) - t0 + 1
    if m == 1:
        return frame[:1].copy(), z.mean(axis=0, keepdims=True)
    idx = frame - t0
    a = 1.0 / max(s, 1e-6) ** 2
    w = 1.0 / max(r, 1e-6) ** 2
    ab = np.zeros((2, m))
    d = np.full(m, EPS_PRECISION)
    d[1:] += a
    d[:-1] += a
    np.add.at(d, idx, w)
    ab[0] = d
    ab[1, :-1] = -a
    rhs = np.zeros((m, z.shape[1]))
    np.add.at(rhs, idx, w * z)
    return np.arange(t0, t0 + m, dtype=np.int64), solveh_banded(ab, rhs, lower=True, check_finite=False)


def smooth_yaw(frame: IntArray, yaw: FloatArray, s: float, r: float) -> tuple[IntArray, FloatArray]:
    """Yaw smoothed modulo pi (doubled-angle vector, :func:`rw_smooth`) for every frame from the first to the
    last; on measured frames the branch nearest the measured yaw, elsewhere the nearest to the previous."""
    u = np.column_stack([np.cos(2 * yaw), np.sin(2 * yaw)])
    frames, us = rw_smooth(frame, u, s, r)
    base = 0.5 * np.arctan2(us[:, 1], us[:, 0])
    ref = np.interp(frames, frame, np.unwrap(yaw, period=np.pi)) if frame.size else base
    if frame.size:
        ref[frame - frame[0]] = yaw
    k = np.round((ref - base) / np.pi)
    return frames, base + k * np.pi


def _clip(d: FloatArray) -> FloatArray:
    if d.size == 0:
        return d
    med = np.median(d, axis=0)
    dev = np.abs(d - med)
    # the MAD, or where most differences are exactly equal (a held yaw) the mean absolute deviation
    mad = np.maximum(np.median(dev, axis=0) * 1.4826, dev.mean(axis=0)) + 1e-9
    return np.clip(d, med - CLIP_MADS * mad, med + CLIP_MADS * mad)


def _moments(diffs: FloatArray, valid: npt.NDArray[np.bool_]) -> tuple[int, float, float, int]:
    """Moments of the (outlier-clipped) differences ``diffs[valid]`` ((k, 2), ``valid`` (k,)): their count and
    sum of squares, and the sum and count of the products of neighbouring valid pairs (lag-1 covariance)."""
    d = _clip(diffs[valid])
    if valid.size <= 1:
        return d.size, float(np.sum(d ** 2)), 0.0, 0
    full = np.zeros((valid.size, 2))
    full[valid] = d
    both = valid[:-1] & valid[1:]
    prod = full[:-1][both] * full[1:][both]
    return d.size, float(np.sum(d ** 2)), float(np.sum(prod)), prod.size


@dataclass
class NoiseStats:
    """Per-class moments of position second differences and yaw-vector first differences (module docstring),
    accumulated track by track; :meth:`position_noise` / :meth:`yaw_noise` give the learned levels."""

    fps: float
    n2: FloatArray = field(default_factory=lambda: np.zeros(NUM_CLASSES))
    v2: FloatArray = field(default_factory=lambda: np.zeros(NUM_CLASSES))
    c2: FloatArray = field(default_factory=lambda: np.zeros(NUM_CLASSES))
    nc2: FloatArray = field(default_factory=lambda: np.zeros(NUM_CLASSES))
    n1: FloatArray = field(default_factory=lambda: np.zeros(NUM_CLASSES))
    v1: FloatArray = field(default_factory=lambda: np.zeros(NUM_CLASSES))
    c1: FloatArray = field(default_factory=lambda: np.zeros(NUM_CLASSES))
    nc1: FloatArray = field(default_factory=lambda: np.zeros(NUM_CLASSES))

    def add(self, cls: int, frame: IntArray, xy: FloatArray, yaw: FloatArray) -> None:
        """Add one track's observed rows (frame (n,), xy (n, 2) metres, yaw (n,) radians)."""
        if frame.size < 4:
            return
        # runs of consecutive frames: differences only inside a run
        step1 = np.diff(frame) == 1
        two = step1[:-1] & step1[1:]
        n, v, c, nc = _moments((xy[2:] - 2 * xy[1:-1] + xy[:-2]), two)
        self.n2[cls] += n
        self.v2[cls] += v
        self.c2[cls] += c
        self.nc2[cls] += nc
        u = np.column_stack([np.cos(2 * yaw), np.sin(2 * yaw)])
        n, v, c, nc = _moments(u[1:] - u[:-1], step1)
        self.n1[cls] += n
        self.v1[cls] += v
        self.c1[cls] += c
        self.nc1[cls] += nc

    def position_noise(self, default_q: FloatArray, default_r: FloatArray, min_samples: int = 50) -> tuple[
            FloatArray, FloatArray]:
        """(C,) acceleration noise ``q`` and measurement noise ``r`` per class; the defaults where a class has
        fewer than ``min_samples`` differences."""
        h = 1.0 / self.fps
        q, r = np.array(default_q, dtype=np.float64), np.array(default_r, dtype=np.float64)
        ok = (self.n2 >= min_samples) & (self.nc2 >= min_samples)
        V = self.v2[ok] / self.n2[ok]
        C = self.c2[ok] / self.nc2[ok]
        R = np.maximum((V - 4 * C) / 22.0, MIN_STD ** 2)
        P = np.maximum(6.0 * (C + 4 * R), 1e-3 * V)
        r[ok] = np.sqrt(R)
        q[ok] = np.sqrt(P / h ** 3)
        return q, r

    def yaw_noise(self, min_samples: int = 50) -> tuple[FloatArray, FloatArray]:
        """(C,) per-frame step ``s`` and measurement noise ``r`` of the doubled-angle yaw vector (defaults 0.05 /
        0.3 where a class has too few differences)."""
        s, r = np.full(NUM_CLASSES, 0.05), np.full(NUM_CLASSES, 0.3)
        ok = (self.n1 >= min_samples) & (self.nc1 >= min_samples)
        V = self.v1[ok] / self.n1[ok]
        C = self.c1[ok] / self.nc1[ok]
        R = np.maximum(-C, MIN_STD ** 2)
        S = np.maximum(V - 2 * R, 1e-4 * V + 1e-8)
        r[ok] = np.sqrt(R)
        s[ok] = np.sqrt(S)
        return s, r
