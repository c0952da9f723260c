"""The constant-velocity box Kalman filter of SORT / OC-SORT, batched over tracks.

State per track (image pixels, one camera): ``x = (cx, cy, s, r, vcx, vcy, vs)`` with the box centre
``(cx, cy)``, area ``s = w * h`` (px^2), aspect ``r = w / h`` (assumed constant) and the per-frame
velocities of centre and area. The measurement is ``z = (cx, cy, s, r)`` (``H`` selects the first four
state entries). All functions take and return arrays for ``T`` tracks at once — ``x (T, 7)``, ``P (T, 7, 7)``
— and never mutate their inputs.

Observation-Centric Re-Update (ORU, OC-SORT section 4.1) is :func:`reupdate`: starting from the posterior
saved at a track's last real observation, the filter is run again over a virtual trajectory that
interpolates the box linearly (centre, width, height) from that observation to the new one, one
predict + update per frame of the gap. The reference implementation restores the state frozen at the
first missed frame and then, after the virtual steps, applies the real observation a second time; we
apply it once (the last virtual box *is* the observation). The update uses ``P' = P - K H P``, equal to the
reference's Joseph form for the optimal gain (checked against a dense filterpy-style reference in tests).

Complexity: predict O(T) (sparse F P F^T as row / column additions), update O(M) batched 4x4 solves for
M matched tracks, reupdate max(gap) batched steps over all re-found tracks (speed: docs/benchmarks/sct.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mtmc3d.core.types import FloatArray, IntArray

DIM_X = 7
DIM_Z = 4


@dataclass(frozen=True)
class BoxKalmanModel:
    """The fixed matrices of the filter (diagonals of ``P0``, ``Q``, ``R``); see ``SCTConfig.kf_*``."""

    p0: FloatArray  # (7,)
    q: FloatArray   # (7,)
    r: FloatArray   # (4,)

    @classmethod
    def from_config(cls, cfg: object) -> BoxKalmanModel:
        c = cfg
        p0 = np.array([c.kf_p0_pos] * 4 + [c.kf_p0_vel] * 3, dtype=np.float64)  # type: ignore[attr-defined]
        q = np.array([c.kf_q_pos] * 4 + [c.kf_q_vel] * 2 + [c.kf_q_area_vel],  # type: ignore[attr-defined]
                     dtype=np.float64)
        r = np.array([c.kf_r_pos] * 2 + [c.kf_r_shape] * 2, dtype=np.float64)  # type: ignore[attr-defined]
        return cls(p0=p0, q=q, r=r)


def _transition() -> FloatArray:
    f = np.eye(DIM_X)
    f[0, 4] = f[1, 5] = f[2, 6] = 1.0
    return f


F = _transition()
F.setflags(write=False)


def xyxy_to_z(xyxy: FloatArray) -> FloatArray:
    """(N, 4) boxes ``[x1, y1, x2, y2]`` -> (N, 4) measurements ``(cx, cy, s, r)``. Boxes must have w, h > 0."""
    w = xyxy[:, 2] - xyxy[:, 0]
    h = xyxy[:, 3] - xyxy[:, 1]
    z = np.empty((xyxy.shape[0], DIM_Z))
    z[:, 0] = xyxy[:, 0] + 0.5 * w
    z[:, 1] = xyxy[:, 1] + 0.5 * h
    z[:, 2] = w * h
    z[:, 3] = w / h
    return z


def x_to_xyxy(x: FloatArray) -> FloatArray:
    """(N, >=4) states -> (N, 4) boxes. A negative area or aspect gives NaN (the caller drops such tracks)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        w = np.sqrt(x[:, 2] * x[:, 3])
        h = x[:, 2] / w
    hw, hh = 0.5 * w, 0.5 * h
    return np.stack([x[:, 0] - hw, x[:, 1] - hh, x[:, 0] + hw, x[:, 1] + hh], axis=1)


def initiate(z: FloatArray, model: BoxKalmanModel) -> tuple[FloatArray, FloatArray]:
    """New tracks from (N, 4) measurements: ``x (N, 7)`` with zero velocity and ``P (N, 7, 7) = diag(p0)``."""
    n = z.shape[0]
    x = np.zeros((n, DIM_X))
    x[:, :4] = z
    p = np.broadcast_to(np.diag(model.p0), (n, DIM_X, DIM_X)).copy()
    return x, p


def predict(x: FloatArray, p: FloatArray, model: BoxKalmanModel) -> tuple[FloatArray, FloatArray]:
    """One constant-velocity step for every track. As SORT, an area velocity that would make the area
    non-positive is zeroed first."""
    x = x.copy()
    bad = x[:, 6] + x[:, 2] <= 0
    if bad.any():
        x[bad, 6] = 0.0
    x[:, 0:3] += x[:, 4:7]
    # F P F^T for the sparse F = I + e0 e4^T + e1 e5^T + e2 e6^T: add rows 4..6 to rows 0..2, then columns
    # 4..6 to columns 0..2 (in place is safe: rows / columns 4..6 are not changed by either step).
    fpf = p.copy()
    fpf[:, 0:3, :] += p[:, 4:7, :]
    fpf[:, :, 0:3] += fpf[:, :, 4:7]
    fpf.reshape(-1, DIM_X * DIM_X)[:, ::DIM_X + 1] += model.q   # the diagonal, as a strided view
    return x, fpf


def update(x: FloatArray, p: FloatArray, z: FloatArray, model: BoxKalmanModel) -> tuple[FloatArray, FloatArray]:
    """Kalman update of M tracks with (M, 4) measurements.

    Uses ``P' = P - K H P`` (equal to filterpy's Joseph form for the optimal gain; symmetrised)."""
    if x.shape[0] == 0:
        return x.copy(), p.copy()
    y = z - x[:, :4]
    hp = p[:, :4, :]                                    # H P             (M, 4, 7)
    s = hp[:, :, :4].copy()
    s.reshape(-1, DIM_Z * DIM_Z)[:, ::DIM_Z + 1] += model.r   # S = H P H^T + R (M, 4, 4), diagonal view
    k = np.swapaxes(np.linalg.solve(s, hp), 1, 2)       # K = P H^T S^-1  (M, 7, 4), S symmetric
    x_new = x + (k @ y[:, :, None])[:, :, 0]
    p_new = p - k @ hp
    p_new = 0.5 * (p_new + np.swapaxes(p_new, 1, 2))
    return x_new, p_new


def reupdate(x_saved: FloatArray, p_saved: FloatArray, box_from: FloatArray, box_to: FloatArray,
             gap: IntArray, model: BoxKalmanModel) -> tuple[FloatArray, FloatArray]:
    """ORU for M tracks: re-run ``gap[i]`` predict + update steps along each virtual trajectory.

    Args:
        x_saved, p_saved: (M, 7), (M, 7, 7) posteriors saved right after each track's last real observation.
        box_from: (M, 4) xyxy of those observations; box_to: (M, 4) xyxy of the new observations.
        gap: (M,) frames between the two observations (>= 1; 1 is an ordinary predict + update).
    Returns:
        The posteriors ``(x (M, 7), P (M, 7, 7))`` after the new observations. Batched per step over the
        tracks whose gap is not yet exhausted: max(gap) steps in all.
    """
    gap = np.asarray(gap, dtype=np.int64)
    m = gap.shape[0]
    g_max = int(gap.max(initial=0))
    x, p = x_saved.copy(), p_saved.copy()
    if m == 0 or g_max == 0:
        return x, p
    # all virtual boxes at once: (M, g_max, 4), step s of track i at fraction (s + 1) / gap_i
    frac = (np.arange(1, g_max + 1)[None, :] / gap[:, None])[:, :, None]
    c1 = 0.5 * (box_from[:, None, :2] + box_from[:, None, 2:])
    c2 = 0.5 * (box_to[:, None, :2] + box_to[:, None, 2:])
    wh1 = box_from[:, None, 2:] - box_from[:, None, :2]
    wh2 = box_to[:, None, 2:] - box_to[:, None, :2]
    c = c1 + frac * (c2 - c1)
    wh = wh1 + frac * (wh2 - wh1)
    virtual = np.concatenate([c - 0.5 * wh, c + 0.5 * wh], axis=2)
    virtual[np.arange(m), gap - 1] = box_to                  # the last step is the real observation
    z = xyxy_to_z(virtual.reshape(-1, 4)).reshape(m, g_max, DIM_Z)
    for s in range(g_max):
        if s < int(gap.min()):                               # every track still on its virtual path
            x, p = predict(x, p, model)
            x, p = update(x, p, z[:, s], model)
        else:
            act = np.flatnonzero(gap > s)
            xa, pa = predict(x[act], p[act], model)
            x[act], p[act] = update(xa, pa, z[act, s], model)
    return x, p


def affine_correct(x: FloatArray, p: FloatArray, m: FloatArray, t: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Camera-motion compensation of T states: centre ``c -> m c + t``, velocity ``v -> m v`` (and the
    matching covariance blocks), as Deep OC-SORT's CMC. ``m (2, 2)``, ``t (2,)`` map previous-frame pixels
    to current-frame pixels. Area and aspect are left unchanged (as the reference)."""
    x = x.copy()
    p = p.copy()
    x[:, 0:2] = x[:, 0:2] @ m.T + t
    x[:, 4:6] = x[:, 4:6] @ m.T
    p[:, 0:2, 0:2] = m @ p[:, 0:2, 0:2] @ m.T
    p[:, 4:6, 4:6] = m @ p[:, 4:6, 4:6] @ m.T
    return x, p
