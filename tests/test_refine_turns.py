"""The offline pass's turns in place at stops (mtmc3d.refine.turns)."""

from __future__ import annotations

import numpy as np
import pytest

from mtmc3d.refine.turns import stop_yaw

FPS = 30.0


def _track(segments):
    """Dense frames of a track driven by (frames, speed m/s, heading rad) segments: positions, velocities."""
    v = np.concatenate([np.tile([s * np.cos(h), s * np.sin(h)], (n, 1)) for n, s, h in segments])
    p = np.cumsum(v / FPS, axis=0)
    return np.arange(v.shape[0]), p, v


def _turn(frames, p, v, yaw, online_yaw=None, **kw):
    args = dict(rate=0.1, offset=0.0, still_speed=0.2, move_frames=15, move_distance=0.3, start=True)
    args.update(kw)
    oy = np.full(frames.size, 0.7) if online_yaw is None else online_yaw
    return stop_yaw(frames, p, v, yaw, frames, oy, **args)


def test_a_stop_between_two_moves_turns_from_the_arrival_to_the_departure_heading_at_the_rate():
    f, p, v = _track([(30, 1.0, 0.0), (20, 0.0, 0.0), (30, 1.0, 1.0)])
    online = np.concatenate([np.zeros(30), np.zeros(20), np.full(30, 1.0)])  # held during the stop
    out = _turn(f, p, v, online.copy(), online)
    stop = out[30:50]
    np.testing.assert_allclose(stop[:10], 0.1 * np.arange(1, 11))  # 1 rad at 0.1 rad/frame: done after 10
    np.testing.assert_allclose(stop[10:], 1.0)
    np.testing.assert_array_equal(out[:30], online[:30])  # moving frames unchanged
    np.testing.assert_array_equal(out[50:], online[50:])


def test_the_turn_takes_the_shorter_way_and_a_short_stop_turns_faster():
    f, p, v = _track([(30, 1.0, 3.0), (5, 0.0, 0.0), (30, 1.0, -3.0)])  # 3 -> -3 rad: +0.28 rad across pi
    online = np.zeros(f.size)
    out = _turn(f, p, v, online.copy(), online, rate=0.01)
    turn = 2 * np.pi - 6.0
    np.testing.assert_allclose(np.angle(np.exp(1j * (out[30:35] - 3.0))), turn * np.arange(1, 6) / 5, atol=1e-9)


def test_an_observed_yaw_at_a_stop_is_kept_and_so_is_a_stop_at_the_end():
    f, p, v = _track([(30, 1.0, 0.0), (20, 0.0, 0.0), (30, 1.0, 1.0), (20, 0.0, 0.0)])
    online = np.linspace(0.0, 1.0, f.size)  # the footprint told the orientation on every frame
    np.testing.assert_array_equal(_turn(f, p, v, online.copy(), online), online)
    held = np.concatenate([np.zeros(80), np.full(20, 0.5)])
    out = _turn(f, p, v, held.copy(), held)
    np.testing.assert_array_equal(out[80:], held[80:])  # ends still: no departure


def test_a_held_start_takes_the_departure_and_then_the_moving_heading():
    f, p, v = _track([(40, 0.0, 0.0), (40, 1.0, 2.0)])
    online = np.concatenate([np.zeros(60), np.full(20, 2.3)])  # default yaw until the online heading came
    out = _turn(f, p, v, online.copy(), online, offset=0.3)
    np.testing.assert_allclose(out[:60], 2.3)  # still: the departure heading, then the smoothed one
    np.testing.assert_array_equal(out[60:], online[60:])
    off = _turn(f, p, v, online.copy(), online, start=False)
    np.testing.assert_array_equal(off, online)


def test_jitter_of_a_still_track_is_no_move_and_unknown_rates_change_nothing():
    f, p, v = _track([(30, 0.0, 0.0), (3, 1.0, 0.5), (30, 0.0, 0.0)])  # a 3-frame blip: still throughout
    online = np.zeros(f.size)
    np.testing.assert_array_equal(_turn(f, p, v, online.copy(), online), online)
    f, p, v = _track([(30, 1.0, 0.0), (20, 0.0, 0.0), (30, 1.0, 1.0)])
    for rate in (np.nan, 0.0):
        np.testing.assert_array_equal(_turn(f, p, v, online.copy(), online, rate=rate), online)


@pytest.mark.parametrize("m", [0, 1, 2])
def test_tiny_tracks(m):
    f = np.arange(m)
    out = stop_yaw(f, np.zeros((m, 2)), np.zeros((m, 2)), np.zeros(m), f, np.zeros(m), rate=0.1, offset=0.0,
                   still_speed=0.2, move_frames=15, move_distance=0.3, start=True)
    assert out.shape == (m,)


def test_the_offline_passes_online_run_is_unbounded_unless_asked():
    from mtmc3d.config import PipelineConfig
    from mtmc3d.refine.refiner import online_config

    cfg = PipelineConfig()
    assert cfg.state.speed_cap > 0
    assert online_config(cfg).state.speed_cap == 0.0
    kept = cfg.with_overrides({"refine.unbounded_online": False})
    assert online_config(kept).state.speed_cap == cfg.state.speed_cap


def test_a_stop_whose_yaw_was_told_then_held_turns_from_the_told_yaw_over_the_held_frames():
    """A camera told the orientation on the stop's first frames (the online yaw changes: the object turns),
    then none did (held to the stop's end): with held_tail the held frames turn on from the last told yaw to
    the departure heading at the rate; without it (and for a stop the cameras told throughout) the yaw stays."""
    f, p, v = _track([(30, 1.0, 0.0), (40, 0.0, 0.0), (40, 1.0, 1.5)])
    online = np.concatenate([np.zeros(30), np.linspace(0.0, 0.5, 11), np.full(29, 0.5), np.full(40, 1.5)])
    out = _turn(f, p, v, online.copy(), online, held_tail=True, heading_frames=30)
    held = out[41:70]  # from the last told 0.5 to 1.5 at 0.1 rad/frame: done after 10 frames, then facing 1.5
    np.testing.assert_allclose(held[:10], 0.5 + 0.1 * np.arange(1, 11), atol=1e-9)
    np.testing.assert_allclose(held[10:], 1.5, atol=1e-9)
    np.testing.assert_array_equal(out[:41], online[:41])  # moving and told frames unchanged
    np.testing.assert_array_equal(out[70:], online[70:])
    np.testing.assert_array_equal(_turn(f, p, v, online.copy(), online, held_tail=False), online)
    told = np.concatenate([np.zeros(30), np.linspace(0.0, 1.5, 40), np.full(40, 1.5)])  # changing to the end
    np.testing.assert_array_equal(_turn(f, p, v, told.copy(), told, held_tail=True), told)


def test_the_held_tail_turns_modulo_pi_the_shorter_way():
    """A box's yaw is known modulo pi: a told yaw of pi - 0.2 before a departure along 0.1 turns by +0.3."""
    f, p, v = _track([(30, 1.0, 0.0), (40, 0.0, 0.0), (40, 1.0, 0.1)])
    online = np.concatenate([np.zeros(30), np.linspace(0.0, -0.2, 11), np.full(29, -0.2), np.full(40, 0.1)])
    online[30:70] += np.pi  # the same box orientation, written the other way round
    out = _turn(f, p, v, online.copy(), online, held_tail=True, heading_frames=30)
    np.testing.assert_allclose(np.angle(np.exp(2j * (out[69] - 0.1))) / 2, 0.0, atol=1e-9)
    steps = np.diff(np.unwrap(out[40:70]))
    assert np.all(steps > -1e-9) and abs(float(np.unwrap(out[40:70])[-1] - out[40])) < 0.31
