"""The online motion heading's lag, learned from the output and taken out (mtmc3d.refine.yawlag)."""

from __future__ import annotations

import numpy as np

from mtmc3d.refine.yawlag import YawLag, shift_moving


def _curvy(n: int = 400, lag: int = 12, seed: int = 0):
    """A track driving a slalom at 1 m/s: velocity (n, 2), its heading, and a yaw that is the heading ``lag``
    frames earlier (plus a little noise), as the online line fit gives."""
    t = np.arange(n)
    heading = 0.8 * np.sin(2 * np.pi * t / 150.0)
    v = np.column_stack([np.cos(heading), np.sin(heading)])
    rng = np.random.default_rng(seed)
    yaw = np.concatenate([np.full(lag, heading[0]), heading[: n - lag]]) + rng.normal(0.0, 0.02, n)
    return v, heading, yaw


def test_the_learned_lag_is_the_yaws_delay_behind_the_motion():
    for lag in (0, 7, 15):
        est = YawLag(30)
        for seed in range(3):
            v, _, yaw = _curvy(lag=lag, seed=seed)
            est.add(v, yaw, np.ones(v.shape[0], dtype=bool), 0.0)
        assert abs(est.lag() - lag) <= 1


def test_the_class_offset_and_the_half_turn_do_not_matter():
    v, _, yaw = _curvy(lag=9)
    est = YawLag(30)
    est.add(v, yaw + np.pi / 2 + np.pi, np.ones(v.shape[0], dtype=bool), np.pi / 2)  # yaw = heading + offset (mod pi)
    assert abs(est.lag() - 9) <= 1


def test_too_little_motion_learns_no_lag():
    v, _, yaw = _curvy(n=100, lag=10)
    est = YawLag(30, min_frames=300)
    est.add(v, yaw, np.ones(100, dtype=bool), 0.0)
    assert est.lag() == 0
    assert YawLag(30).lag() == 0


def test_shift_moving_takes_the_later_yaw_on_moving_frames_only():
    _, heading, yaw = _curvy(lag=12)
    moving = np.ones(yaw.size, dtype=bool)
    moving[100:130] = False  # a stop
    out = shift_moving(yaw, moving, 12)
    inner = np.flatnonzero(moving[:-12] & moving[12:])
    np.testing.assert_array_equal(out[inner], yaw[inner + 12])
    np.testing.assert_array_equal(out[100:130], yaw[100:130])  # still frames keep theirs
    np.testing.assert_array_equal(out[88:100], yaw[88:100])  # moving frames whose later frame is still, too
    assert np.abs(out[inner] - heading[inner]).max() < 0.1  # the shifted yaw is on the motion heading
    np.testing.assert_array_equal(shift_moving(yaw, moving, 0), yaw)
