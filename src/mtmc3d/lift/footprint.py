"""Yaw of an object that has not moved yet, from the footprint of its point cloud.

The motion-based yaw refinement (:mod:`mtmc3d.lift.yaw`) knows nothing about a track before it has moved
``yaw_min_displacement`` metres: every parked forklift, idle robot or person standing still since the start of
the sequence keeps ``default_yaw`` (a world-axis-aligned box), which for an elongated class rotated by 90
degrees against it loses more than half of the 3D IoU. The footprint gives the orientation modulo pi/2
without any convention: the visible faces of a box (one or two sides of an "L" from a single camera, more
from several) lie on the sides of a rectangle aligned with the box. The long / short side of
that rectangle is then matched with the class prior's ``(w, l)`` (learned from the scene's GT convention,
:class:`mtmc3d.lift.priors.ClassPriors`), so the result is right whichever local axis the GT's yaw rotates.

Method (the "closeness" criterion of L-shape fitting for range data; the smallest-area rectangle is no good:
for an L of two faces it ties with the rectangle on the L's hypotenuse): the cloud's xy points are rotated by
``steps`` angles spanning [0, pi/2); for each, the ``low`` / ``high`` percentiles along both axes bound a
rectangle, and the angle whose rectangle sides lie closest to the points (mean distance of each point to its
nearest side, clipped) wins; a second pass of ``steps`` angles within one coarse step refines it. The result
is ``None`` (keep the default yaw) when the cloud is too small, when
the prior is nearly square, when no angle fits clearly better than the others (a blob), or when the
rectangle's sides fit the prior's long and short sides either way round (a short face seen alone).

Cost: O(steps * n) with n <= ``max_points`` (points are subsampled with a fixed stride, deterministic):
a few (steps, n) array passes and one ``np.percentile`` along the last axis. :func:`footprint_yaws` runs
many objects at once, either by this per-object function (the numpy path and test oracle) or by its compiled
twin (:func:`mtmc3d.lift.kernels.footprint_yaws`: one call for all objects, the percentiles by selection
instead of a partition of a (2 steps, n) array, the same bits).

Walkers are no boxes: no rectangle fits a humanoid's cloud, so the method above leaves a person standing still
undecided. :func:`principal_axes` gives such blobs the direction of their widest spread (the 2x2 covariance's
major axis of the points above the hips), and :class:`AxisCalibration` learns per class, from the walkers
whose motion gives their yaw, along which side of the box that axis lies: scenes differ there (a body wide
across the shoulders in a box longest across them, or a box drawn longest along the stride). O(steps * m)
per blob. :class:`Steadiness` compares two yaw estimates of moving objects (a vehicle's motion heading and its
cloud's axis) by how much each changes over a lag, per class: the steadier one carries less noise. O(1) per
track and frame.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from mtmc3d.core.angles import wrap_half_turn
from mtmc3d.core.types import FloatArray

#: below this ratio of its prior's long to short side a class counts as square: its orientation matters little
MIN_ASPECT = 1.15


def footprint_yaw(points_xy: npt.ArrayLike, prior_wl: npt.ArrayLike, *, steps: int = 18, low: float = 5.0,
                  high: float = 95.0, min_points: int = 20, max_points: int = 600,
                  edge_cap: float = 0.2, max_edge_ratio: float = 0.6, min_aspect: float = MIN_ASPECT,
                  min_margin: float = 0.15) -> float | None:
    """Yaw (rad, in [-pi/2, pi)) of a box fitting the footprint of ``points_xy``, or ``None``.

    Args:
        points_xy: (n, 2) world xy of the object's cluster (metres).
        prior_wl: (2,) the class prior's ``(w, l)``: the yaw puts the rectangle's longer side along local X
            when ``w >= l``, else along local Y.
        steps: angles tried in [0, pi/2) (18 = 5 degree steps).
        low, high: percentiles of the points along each axis that bound the rectangle.
        min_points: fewer points -> ``None``.
        max_points: larger clouds are subsampled with a fixed stride.
        edge_cap: distances of points to the rectangle's nearest side are clipped at this (m).
        max_edge_ratio: ``None`` unless the best angle's mean (clipped) distance is at most this fraction of
            the median over the angles (the orientation must be visible in the data).
        min_aspect: ``None`` when the prior is nearly square (``max(w, l) / min(w, l)`` below this: the
            orientation does not matter much for the box).
        min_margin: the rectangle's sides ``(a, b)`` are matched with the prior's long / short sides by how
            much they would exceed them (relative, summed over both sides) in each of the two assignments;
            ``None`` unless one assignment exceeds less by at least this (a single face seen edge-on, a thin
            line, fits both and stays undecided).
    """
    p = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    wl = np.asarray(prior_wl, dtype=np.float64).reshape(2)
    p = p[np.all(np.isfinite(p), axis=1)]
    if p.shape[0] < max(min_points, 3) or not np.all(wl > 0):
        return None
    if max(wl) / min(wl) < min_aspect:
        return None
    if p.shape[0] > max_points:
        p = p[:: int(np.ceil(p.shape[0] / max_points))]
    p = p - p.mean(axis=0)
    theta = np.arange(steps) * (0.5 * np.pi / steps)
    eu, ev, score = _closeness(p, theta, low, high, edge_cap)
    best = int(np.argmin(score))
    if not (eu[best] > 0 and ev[best] > 0) or score[best] > max_edge_ratio * float(np.median(score)):
        return None
    # refine: the same criterion on ``steps`` angles within one coarse step around the best
    fine = theta[best] + (np.arange(steps) / steps - 0.5) * (np.pi / steps)
    fu, fv, fscore = _closeness(p, fine, low, high, edge_cap)
    if fscore.min() < score[best]:
        k = int(np.argmin(fscore))
        theta, eu, ev, best = fine, fu, fv, k
    a, b = float(eu[best]), float(ev[best])  # extents along theta and theta + pi/2
    big, small = float(max(wl)), float(min(wl))
    # which prior side lies along theta? the visible extents cannot much exceed the true ones: a single face
    # seen edge-on (a thin line) fits both ways and stays undecided
    over_long = max(0.0, a / big - 1.0) + max(0.0, b / small - 1.0)  # long side along theta
    over_short = max(0.0, a / small - 1.0) + max(0.0, b / big - 1.0)  # long side along theta + pi/2
    if abs(over_long - over_short) < min_margin:
        return None
    long_along_theta = over_long < over_short
    yaw = theta[best] if long_along_theta == (wl[0] >= wl[1]) else theta[best] + 0.5 * np.pi
    return float(wrap_half_turn(yaw))


def footprint_yaws(clouds_xy: Sequence[npt.ArrayLike], prior_wl: npt.ArrayLike, *, compiled: bool = False
                   ) -> npt.NDArray[np.float64]:
    """(n,) :func:`footprint_yaw` (default settings) of each cloud ``clouds_xy[k]`` ((m_k, 2) xy) with the prior
    ``prior_wl[k]`` ((n, 2)), NaN where it is ``None``; ``compiled`` runs the numba kernel (same bits)."""
    n = len(clouds_xy)
    wl = np.asarray(prior_wl, dtype=np.float64).reshape(n, 2)
    if not compiled:
        got = [footprint_yaw(p, wl[k]) for k, p in enumerate(clouds_xy)]
        return np.array([np.nan if g is None else g for g in got], dtype=np.float64)
    from mtmc3d.lift.kernels import footprint_yaws as compiled_yaws

    pts = [np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in clouds_xy]
    bounds = np.r_[0, np.cumsum([p.shape[0] for p in pts], dtype=np.int64)].astype(np.int64)
    return compiled_yaws(np.concatenate(pts) if pts else np.zeros((0, 2)), bounds, wl)


def principal_axes(clouds: Sequence[npt.ArrayLike], *, min_z: npt.ArrayLike | None = None,
                   min_ratio: float = 1.25, min_points: int = 20, max_points: int = 600, steps: int = 18,
                   low: float = 5.0, high: float = 95.0, edge_cap: float = 0.2, max_edge_ratio: float = 0.6
                   ) -> npt.NDArray[np.float64]:
    """(n,) direction (rad, in [-pi/2, pi/2)) of the widest spread of each blob's xy points, NaN where the
    cloud is no elongated blob. ``clouds[k]``: (m, 2) or (m, 3) world points; with ``min_z`` (n,) only the
    (m, 3) points at or above ``min_z[k]`` count.

    A blob is a cloud no rectangle fits (no angle's rectangle of :func:`footprint_yaw` lies clearly closer to
    the points than the others, ``max_edge_ratio``): a humanoid, not a box. A cloud a rectangle does fit is
    left to :func:`footprint_yaw` (when that is undecided, only one face shows, and a face's spread says
    nothing about which side it is). NaN also for fewer than ``min_points`` points or standard deviations
    along the two principal axes within ``min_ratio`` of each other (round). How the widest spread lies in the
    class's box is not assumed: :class:`AxisCalibration` learns it from moving objects. O(steps * m) per
    cloud of m <= ``max_points`` points (subsampled as :func:`footprint_yaw`)."""
    out = np.full(len(clouds), np.nan)
    theta = np.arange(steps) * (0.5 * np.pi / steps)
    zmin = None if min_z is None else np.asarray(min_z, dtype=np.float64).reshape(-1)
    for k, c in enumerate(clouds):
        p = np.asarray(c, dtype=np.float64)
        if zmin is not None:
            p = p[p[:, 2] >= zmin[k]]
        p = p[:, :2]
        p = p[np.all(np.isfinite(p), axis=1)]
        if p.shape[0] < max(min_points, 3):
            continue
        if p.shape[0] > max_points:
            p = p[:: int(np.ceil(p.shape[0] / max_points))]
        q = p - p.mean(axis=0)
        score = _closeness(q, theta, low, high, edge_cap)[2]
        if float(score.min()) <= max_edge_ratio * float(np.median(score)):
            continue  # a rectangle fits: not a blob
        sxx, syy, sxy = float(q[:, 0] @ q[:, 0]), float(q[:, 1] @ q[:, 1]), float(q[:, 0] @ q[:, 1])
        half = 0.5 * (sxx + syy)
        root = float(np.hypot(0.5 * (sxx - syy), sxy))
        if half - root <= 0 or (half + root) < (min_ratio ** 2) * (half - root):
            continue
        major = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)
        out[k] = wrap_half_turn(major)
    return out


class AxisCalibration:
    """Per class, along which side of the class's box a blob's widest spread (:func:`principal_axes`) lies,
    learned online from objects whose yaw their motion gives.

    Each sample is the angle (modulo pi) from the box's long side to the cloud's principal axis; the mean
    cosine of the doubled angles says which side: near +1 the long side, near -1 the short side, near 0
    neither (a box seen from one side spreads along that side whichever it is). Only the side is taken, not the
    mean angle itself: a view's shell and a walker's stride tilt the axis of moving objects by 10-30 degrees in
    ways that do not carry over to standing ones. Until a class has ``min_samples`` samples its axis lies along
    the long side (a box drawn around a body is longest where the body is); then the sign of the mean cosine
    decides, or nothing when it is below ``min_agreement`` in size. O(1) memory per class.
    """

    def __init__(self, num_classes: int, min_samples: int = 20, min_agreement: float = 0.4) -> None:
        self.cos = np.zeros(num_classes)
        self.count = np.zeros(num_classes, dtype=np.int64)
        self.min_samples = int(min_samples)
        self.min_agreement = float(min_agreement)

    def add(self, class_id: npt.ArrayLike, axis: npt.ArrayLike, long_side: npt.ArrayLike) -> None:
        """Add samples: per object its class, principal axis (NaN = none) and box long side direction (rad)."""
        c = np.asarray(class_id, dtype=np.int64).reshape(-1)
        d = 2.0 * (np.asarray(axis, dtype=np.float64) - np.asarray(long_side, dtype=np.float64)).reshape(-1)
        ok = np.isfinite(d)
        np.add.at(self.cos, c[ok], np.cos(d[ok]))
        np.add.at(self.count, c[ok], 1)

    def offset(self, class_id: npt.ArrayLike, *, assume_long_side: bool = True) -> FloatArray:
        """(n,) angle from the long side to the principal axis: 0 or pi/2, NaN where the samples disagree (and,
        without ``assume_long_side``, where a class has fewer than ``min_samples``)."""
        c = np.asarray(class_id, dtype=np.int64).reshape(-1)
        mean = self.cos[c] / np.maximum(self.count[c], 1)
        early = (self.count[c] < self.min_samples) & assume_long_side
        if not assume_long_side:
            mean = np.where(self.count[c] < self.min_samples, 0.0, mean)
        ok = early | (np.abs(mean) >= self.min_agreement)
        return np.where(ok, np.where(early | (mean > 0), 0.0, 0.5 * np.pi), np.nan)


class Steadiness:
    """Per class, which of two yaw estimates of the same moving objects is steadier: the mean square of each
    one's change (modulo pi) over about ``lag`` frames of a track, compared once a class has ``min_samples``
    such changes.

    Both estimates see the same real turns, so the one that changes less carries less noise. Over a lag much
    shorter than the motion heading's line-fit window the heading looks steady even when it is off by tens of
    degrees (its error drifts slowly as the centres shift), hence the lag. Per track one (frame, first,
    second) entry, forgotten after ``3 lag`` frames; O(tracks) memory.
    """

    def __init__(self, num_classes: int, lag: int = 12, min_samples: int = 10) -> None:
        self.sq = np.zeros((num_classes, 2))
        self.count = np.zeros(num_classes, dtype=np.int64)
        self.lag = max(int(lag), 1)
        self.min_samples = int(min_samples)
        self._last: dict[int, tuple[int, float, float]] = {}

    def add(self, frame: int, track_ids: npt.ArrayLike, class_ids: npt.ArrayLike, first: npt.ArrayLike,
            second: npt.ArrayLike) -> None:
        """Both estimates (rad) of the tracks at ``frame``; non-finite pairs are skipped."""
        ids = np.asarray(track_ids, dtype=np.int64).reshape(-1)
        cls = np.asarray(class_ids, dtype=np.int64).reshape(-1)
        a = np.asarray(first, dtype=np.float64).reshape(-1)
        b = np.asarray(second, dtype=np.float64).reshape(-1)
        for j in np.flatnonzero(np.isfinite(a) & np.isfinite(b)).tolist():
            gid = int(ids[j])
            prev = self._last.get(gid)
            if prev is not None and self.lag <= frame - prev[0] <= 3 * self.lag:
                d = wrap_half_turn([a[j] - prev[1], b[j] - prev[2]])
                self.sq[cls[j]] += d * d
                self.count[cls[j]] += 1
            elif prev is not None and frame - prev[0] < self.lag:
                continue
            self._last[gid] = (frame, float(a[j]), float(b[j]))
        if len(self._last) > 256:
            for gid in [g for g, (f, _, _) in self._last.items() if frame - f > 3 * self.lag]:
                del self._last[gid]

    def second_steadier(self, class_ids: npt.ArrayLike) -> npt.NDArray[np.bool_]:
        """(n,) whether the second estimate changed less than the first over the class's samples."""
        c = np.asarray(class_ids, dtype=np.int64).reshape(-1)
        return (self.count[c] >= self.min_samples) & (self.sq[c, 1] < self.sq[c, 0])


def _closeness(p: FloatArray, theta: FloatArray, low: float, high: float, edge_cap: float
               ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """For (k,) angles: the extents (k,) along theta and along theta + pi/2, and the mean distance (k,) of the
    points (n, 2) to the nearest side of the percentile rectangle, clipped at ``edge_cap``."""
    c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]
    u = p[None, :, 0] * c + p[None, :, 1] * s  # (k, n) along the rotated local X
    v = -p[None, :, 0] * s + p[None, :, 1] * c  # along the rotated local Y
    q = percentiles_rows(np.concatenate([u, v]), low, high)  # (2, 2k)
    qu, qv = q[:, : u.shape[0]], q[:, u.shape[0]:]
    d = np.minimum(np.minimum(np.abs(u - qu[0][:, None]), np.abs(u - qu[1][:, None])),
                   np.minimum(np.abs(v - qv[0][:, None]), np.abs(v - qv[1][:, None])))
    return qu[1] - qu[0], qv[1] - qv[0], np.minimum(d, edge_cap).mean(axis=1)


def percentiles_rows(x: FloatArray, low: float, high: float) -> FloatArray:
    """``np.percentile(x, [low, high], axis=1)`` (linear interpolation) of a (k, n) array, bit for bit, from one
    ``np.partition`` of the four order statistics it needs (``np.percentile`` costs about three times as
    much on the (36, 600) arrays of :func:`footprint_yaw`)."""
    n = x.shape[1]
    q = np.array([low, high], dtype=np.float64) / 100.0
    virtual = (n - 1) * q
    prev = np.floor(virtual).astype(np.intp)
    nxt = np.minimum(prev + 1, n - 1)
    gamma = virtual - prev
    part = np.partition(x, np.unique(np.concatenate([prev, nxt])), axis=1)
    a, b = part[:, prev].T, part[:, nxt].T  # (2, k)
    t = gamma[:, None]
    diff = b - a
    out = a + diff * t
    return np.where(t >= 0.5, b - diff * (1 - t), out)


__all__ = ["MIN_ASPECT", "AxisCalibration", "Steadiness", "footprint_yaw", "footprint_yaws", "percentiles_rows",
           "principal_axes"]
