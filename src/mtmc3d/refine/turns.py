"""Turning in place at stops: the yaw of a track while it stands still between two moves (offline pass).

Moving objects face where they go, so the online yaw comes from the motion (:mod:`mtmc3d.lift.yaw`); when an
object stops, the online system holds its last heading (or, for box-shaped classes, reads the footprint).
Objects in warehouse scenes stop and then turn towards where they go next, at a rate of their own (a person
fast, a forklift slowly; :attr:`mtmc3d.lift.priors.ClassPriors.turn_rate`, learned from a training scene's
ground truth). The offline pass knows both headings, so it rebuilds the stop:

- **a stop between two moves** (the smoothed speed below ``still_speed`` on a run of frames with moving
  frames on both sides; moves shorter than ``move_frames`` or ``move_distance`` are jitter and count as
  still) whose online yaw did not change (held: no camera told the orientation; a yaw the footprint measured
  is kept): from the arrival heading ``h_a`` (of the last ``heading_frames`` frames before it) the yaw turns by
  the shorter way to the departure heading ``h_d`` (of the first ``heading_frames`` after it) at the class's
  rate, starting on the stop's first frame; a stop too short for that turn turns faster, so that it ends
  facing ``h_d``;
- **a stop whose online yaw was told, then held** (``held_tail``): a camera told the orientation on the stop's
  first frames (the online yaw changes: the object turns in view) and then none did (the yaw holds to the stop's
  end): from the last told yaw the held frames turn the shorter way (modulo pi: a box's yaw) to the departure
  heading at the class's rate;
- **a track whose online yaw was held from its start** (``start``): while it is still before its first move,
  the departure heading (the orientation before the object turned to leave is unknown; the departure heading
  is right for the turn's end, and no worse than any other constant before it); while it moves before the
  online yaw first changed (the online line fit needs a window of positions first), the smoothed velocity's
  heading.

Yaw is ``heading + yaw_offset[class]`` as online. Stops at a track's end (no departure) keep their yaw.
Cost: O(m) for a track of m frames.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from mtmc3d.core.angles import wrap_angle, wrap_half_turn
from mtmc3d.core.types import FloatArray


def _runs(mask: npt.NDArray[np.bool_]) -> list[tuple[int, int]]:
    """Inclusive (first, last) index pairs of the runs of True in ``mask``."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


def still_frames(position: FloatArray, velocity: FloatArray, *, still_speed: float, move_frames: int,
                 move_distance: float) -> npt.NDArray[np.bool_]:
    """(m,) which of a track's dense frames are still: the smoothed speed below ``still_speed``, or inside a
    move shorter than ``move_frames`` frames or ``move_distance`` metres (jitter of a still track)."""
    p = np.asarray(position, dtype=np.float64).reshape(-1, 2)
    v = np.asarray(velocity, dtype=np.float64).reshape(-1, 2)
    still = np.hypot(v[:, 0], v[:, 1]) < still_speed
    for a, b in _runs(~still):  # short or small moves are jitter, not moves
        if b - a + 1 < move_frames or np.hypot(*(p[b] - p[a])) < move_distance:
            still[a: b + 1] = True
    return still


def _turn(start: float, turn: float, n: int, rate: float) -> FloatArray:
    """(n,) yaws turning from ``start`` by ``turn`` (signed, rad) at ``rate`` rad per frame (faster if ``n``
    frames are too few, so that the last one has turned all of it), then holding."""
    step = max(rate, abs(turn) / n)
    done = np.minimum(step * np.arange(1, n + 1), abs(turn))
    return wrap_angle(start + np.sign(turn) * done)


def stop_yaw(frames: npt.ArrayLike, position: FloatArray, velocity: FloatArray, yaw: FloatArray,
             online_frame: npt.ArrayLike, online_yaw: npt.ArrayLike, *, rate: float, offset: float,
             still_speed: float, move_frames: int, move_distance: float, start: bool,
             held_tail: bool = False, heading_frames: int = 0) -> FloatArray:
    """(m,) the yaw of one track's dense frames with its stops rebuilt (module docstring).

    Args:
        frames: (m,) consecutive frames; position, velocity: (m, 2) their smoothed floor position (m) and
            velocity (m/s); yaw: (m,) their yaw (rad).
        online_frame, online_yaw: the track's observed online rows (whether its first still stretch's yaw was
            held).
        rate: the class's turn rate (rad per frame; not finite or <= 0: the yaw is returned unchanged).
        offset: the class's ``yaw - heading`` (rad).
        still_speed: m/s below which a frame is still; move_frames, move_distance: a move is a run of at least
            that many frames that covers at least that distance (m), shorter ones count as still.
        start: whether a held first still stretch takes the departure heading.
        heading_frames: the arrival / departure headings are those of this many frames of the moves around a
            stop (0: ``move_frames``).
        held_tail: a stop whose online yaw changed and then stayed held up to its end (a camera told the
            orientation, then none did) turns from the last told yaw to the departure heading over the held
            frames, as a stop held throughout turns from the arrival heading.
    """
    out = np.array(yaw, dtype=np.float64, copy=True)
    m = out.shape[0]
    if m < 3 or not (np.isfinite(rate) and rate > 0):
        return out
    f = np.asarray(frames, dtype=np.int64).reshape(m)
    p = np.asarray(position, dtype=np.float64).reshape(m, 2)
    v = np.asarray(velocity, dtype=np.float64).reshape(m, 2)
    still = still_frames(p, v, still_speed=still_speed, move_frames=move_frames, move_distance=move_distance)
    k = max(int(move_frames), 1)
    kh = max(int(heading_frames), 1) if heading_frames > 0 else k
    of = np.asarray(online_frame, dtype=np.int64)
    oy = np.asarray(online_yaw, dtype=np.float64)
    for a, b in _runs(still):
        if b >= m - 1:
            continue  # the track ends still: no departure to turn to
        inside = (of >= f[a]) & (of <= f[b])
        held = oy[inside]
        d = p[min(b + kh, m - 1)] - p[b + 1]
        h_d = np.arctan2(d[1], d[0])
        if not (held.size and np.all(held == held[0])):  # the online yaw changed over the stop: a camera saw it
            if held_tail and held.size > 1:
                last = int(np.flatnonzero(held[1:] != held[:-1])[-1]) + 1  # first row of the final held value
                told = int(of[inside][last])  # the frame the last told yaw was first output
                lo = int(np.searchsorted(f, told)) + 1
                if lo <= b:
                    # from the last told yaw (a box's yaw: known modulo pi) the shorter way to the departure
                    turn = -float(wrap_half_turn(float(out[lo - 1]) - (h_d + offset)))
                    out[lo: b + 1] = _turn(float(out[lo - 1]), turn, b + 1 - lo, rate)
            continue
        if a == 0:
            if start:
                out[: b + 1] = wrap_angle(np.full(b + 1, h_d + offset))
            continue
        d = p[a - 1] - p[max(a - kh, 0)]
        h_a = np.arctan2(d[1], d[0])
        out[a: b + 1] = _turn(h_a + offset, (h_d - h_a + np.pi) % (2 * np.pi) - np.pi, b - a + 1, rate)
    if start and oy.size:  # moving from the start before the online yaw first changed: the smoothed heading
        changed = np.flatnonzero(oy != oy[0])
        head = ~still & (f < (of[changed[0]] if changed.size else f[-1] + 1))
        out[head] = wrap_angle(np.arctan2(v[head, 1], v[head, 0]) + offset)
    return out


