"""The 3D track state stage: pass-through of observed boxes, coasting bounds, the overlap and see-through
stops, velocity decay, size averaging, the empty case."""

from __future__ import annotations

import numpy as np
import pytest

from mtmc3d.core.errors import ConfigError
from mtmc3d.core.types import Boxes3D
from mtmc3d.geometry.camera import Camera
from mtmc3d.state import StateConfig, TrackStates
from mtmc3d.state.visibility import seen_through


def _box(gid: int, x: float, y: float, cls: int = 0, size=(0.6, 0.5, 1.8), yaw: float = 0.0) -> Boxes3D:
    return Boxes3D(centre=[[x, y, size[2] / 2]], size=[size], yaw=[yaw], class_id=[cls], score=[0.9],
                   track_id=[gid])


def _cfg(**kw) -> StateConfig:
    base = dict(enabled="on", smooth=False, coast_seconds=(1.0,) * 6, coast_min_frames=3, yaw_still_speed=0.0)
    return StateConfig(**(base | kw))


def test_config_bounds():
    with pytest.raises(ConfigError, match="state.coast_min_frames"):
        StateConfig(coast_min_frames=0)
    with pytest.raises(ConfigError, match="state.coast_seconds"):
        StateConfig(coast_seconds=(1.0,) * 5)


def test_empty_and_observed_pass_through():
    st = TrackStates(_cfg(), fps=10)
    assert len(st.update(0, Boxes3D.empty())) == 0
    out = st.update(1, _box(4, 1.0, 2.0))
    np.testing.assert_allclose(out.centre, [[1.0, 2.0, 0.9]])
    assert out.track_id.tolist() == [4] and out.score.tolist() == [0.9]


def test_coasting_is_bounded_and_needs_history():
    st = TrackStates(_cfg(coast_velocity_decay=1.0), fps=10)  # 1 s = 10 frames
    st.update(0, _box(1, 0.0, 0.0))
    st.update(1, _box(1, 0.1, 0.0))
    assert len(st.update(2, Boxes3D.empty())) == 0  # only 2 frames of history
    st = TrackStates(_cfg(coast_velocity_decay=1.0), fps=10)
    for f in range(5):  # moving at 1 m/s along x
        st.update(f, _box(1, 0.1 * f, 0.0))
    xs = []
    for f in range(5, 20):
        out = st.update(f, Boxes3D.empty())
        xs.append(out.centre[0, 0] if len(out) else None)
    assert all(x is not None for x in xs[:10]) and all(x is None for x in xs[10:])  # 1 s, then gone
    assert xs[0] > 0.4 and np.all(np.diff(xs[:10]) > 0)  # it keeps moving
    assert st.coasted == 10


def test_coast_speed_cap_and_decay():
    st = TrackStates(_cfg(coast_velocity_decay=0.5, coast_max_speed=0.5), fps=10)
    for f in range(5):
        st.update(f, _box(1, 0.3 * f, 0.0))  # 3 m/s
    out = [st.update(f, Boxes3D.empty()).centre[0, 0] for f in range(5, 9)]
    steps = np.diff([1.2, *out])
    assert steps[0] <= 0.05 + 1e-9 and np.all(np.diff(steps) < 0)  # capped at 0.5 m/s, then slowing


def test_a_coasted_box_on_an_observed_one_is_not_output():
    st = TrackStates(_cfg(), fps=10)
    for f in range(5):
        st.update(f, _box(1, 0.0, 0.0))
    out = st.update(5, _box(2, 0.1, 0.0))  # the object is back under another id
    assert out.track_id.tolist() == [2]
    out = st.update(6, _box(2, 5.0, 0.0))  # far apart: both
    assert sorted(out.track_id.tolist()) == [1, 2]


@pytest.mark.parametrize("on", [True, False])
def test_a_track_whose_views_another_holds_does_not_coast(on):
    """Track 1's views went to track 2 (``absorbed``: the association's MTMCFrame.absorbed), 0.6 m away (no
    3D overlap): with ``coast_absorbed`` track 1 is not coasted, nor later while unmatched, until it has been
    output coast_min_frames again; without it a second box of the object is output."""
    st = TrackStates(_cfg(coast_absorbed=on), fps=10)
    for f in range(5):
        st.update(f, Boxes3D.concat([_box(1, 0.0, 0.0), _box(2, 0.6, 0.0)]))
    out = st.update(5, _box(2, 0.6, 0.0), absorbed=np.array([1]))
    assert sorted(out.track_id.tolist()) == ([2] if on else [1, 2])
    out = st.update(6, _box(2, 0.6, 0.0))  # no longer named: still no coasting (its history was reset)
    assert sorted(out.track_id.tolist()) == ([2] if on else [1, 2])
    assert st.absorbed == (1 if on else 0)


def test_seen_through_stops_coasting():
    st = TrackStates(_cfg(), fps=10)
    for f in range(5):
        st.update(f, _box(1, 0.0, 0.0))
    out = st.update(5, Boxes3D.empty(), absent=lambda b: np.ones(len(b), dtype=bool))
    assert len(out) == 0 and st.seen_gone == 1
    assert len(st.update(6, Boxes3D.empty())) == 0  # stopped for good (until output again)


@pytest.mark.parametrize("interval", [1, 3])
def test_seen_through_is_tested_on_the_first_coasted_frame_then_every_interval(interval):
    """The see-through test (a depth read per camera) runs on a coast's first frame and then every
    ``see_through_interval`` frames: a camera that starts to see through the box on the coast's 2nd frame stops
    it there with interval 1, on its 4th with interval 3."""
    st = TrackStates(_cfg(see_through_interval=interval), fps=10)
    for f in range(5):
        st.update(f, _box(1, 0.0, 0.0))
    asked: list[int] = []

    def absent(frame):
        def test(b):
            asked.append(frame)
            return np.full(len(b), frame >= 6, dtype=bool)
        return test

    out = [len(st.update(f, Boxes3D.empty(), absent=absent(f))) for f in range(5, 10)]
    assert asked == ([5, 6] if interval == 1 else [5, 8])
    assert out == ([1, 0, 0, 0, 0] if interval == 1 else [1, 1, 1, 0, 0])
    assert st.seen_gone == 1


def test_size_average_for_non_rigid_and_prior_for_rigid():
    rigid = np.zeros(6, dtype=bool)
    rigid[1] = True
    st = TrackStates(_cfg(size_momentum=0.5), fps=10, rigid=rigid)
    st.update(0, _box(1, 0, 0, size=(0.6, 0.5, 1.6)))
    out = st.update(1, _box(1, 0, 0, size=(0.6, 0.5, 2.0)))
    np.testing.assert_allclose(out.size[0], [0.6, 0.5, 1.8])
    np.testing.assert_allclose(out.centre[0, 2], 0.9)
    st.update(0, _box(2, 5, 5, cls=1, size=(1.2, 2.0, 2.5)))
    out = st.update(1, _box(2, 5, 5, cls=1, size=(1.1, 2.1, 2.5)))
    np.testing.assert_allclose(out.size[0], [1.1, 2.1, 2.5])


def test_smoothing_reduces_jitter():
    rng = np.random.default_rng(0)
    st = TrackStates(_cfg(smooth=True), fps=30)
    xs = 0.5 * np.arange(60) / 30 + rng.normal(0, 0.05, 60)
    out = np.array([st.update(f, _box(1, x, 0.0)).centre[0, 0] for f, x in enumerate(xs)])
    truth = 0.5 * np.arange(60) / 30
    assert np.abs(out - truth)[20:].mean() < 0.7 * np.abs(xs - truth)[20:].mean()


def test_seen_through_by_depth():
    cam = Camera.look_at("Camera", [0.0, -8.0, 3.0], [0.0, 0.0, 0.8], width=320, height=240, hfov_deg=60)
    box = _box(1, 0.0, 0.0)
    _, z = cam.project(box.centre)
    far = np.full((240, 320), float(z[0]) + 3.0, dtype=np.float32)  # background well behind the box
    near = np.full((240, 320), float(z[0]) - 2.0, dtype=np.float32)  # an occluder in front
    on = np.full((240, 320), float(z[0]) - 0.2, dtype=np.float32)  # the object's own surface

    def src(d):
        return lambda cid, roi: d[roi[1]:roi[3], roi[0]:roi[2]]

    cams = {"Camera": cam}
    assert seen_through(box, cams, src(far)).tolist() == [True]
    assert seen_through(box, cams, src(near)).tolist() == [False]
    assert seen_through(box, cams, src(on)).tolist() == [False]
    assert seen_through(box, cams, lambda cid, roi: None).tolist() == [False]  # no depth: no evidence
    outside = _box(1, 0.0, -20.0)  # behind the camera
    assert seen_through(outside, cams, src(far)).tolist() == [False]
    assert seen_through(Boxes3D.empty(), cams, src(far)).shape == (0,)


def test_an_unfitted_box_takes_the_filtered_centre():
    """A still object fitted at (1, 2) for 10 frames, then boxed 0.6 m away at the association's position
    (the lift had no cloud): with unfitted_noise the output stays near the fitted place; with 1 it jumps; a
    fitted box there is taken as measured."""
    def run(noise: float, fitted: bool) -> float:
        st = TrackStates(_cfg(unfitted_noise=noise), fps=10)
        for f in range(10):
            st.update(f, _box(1, 1.0, 2.0), fitted=np.array([True]))
        out = st.update(10, _box(1, 1.6, 2.0), fitted=np.array([fitted]))
        return float(out.centre[0, 0])

    assert run(10.0, False) < 1.05
    assert run(1.0, False) == pytest.approx(1.6)
    assert run(10.0, True) == pytest.approx(1.6)
    # without the flags every box counts as fitted
    st = TrackStates(_cfg(unfitted_noise=10.0), fps=10)
    st.update(0, _box(1, 1.0, 2.0))
    assert st.update(1, _box(1, 1.6, 2.0)).centre[0, 0] == pytest.approx(1.6)


def test_output_moves_no_faster_than_the_speed_bound():
    top = np.array([1.0, np.nan, 2.0, np.nan, np.nan, np.nan])  # m/s; unknown classes: the fastest known (2)
    st = TrackStates(_cfg(speed_cap=2.0), fps=10, max_speed=top)
    st.update(0, _box(1, 0.0, 0.0))
    out = st.update(1, _box(1, 1.0, 0.0))  # a 1 m jump in 0.1 s: at most 2 x 1 m/s x 0.1 s = 0.2 m
    np.testing.assert_allclose(out.centre[0, :2], [0.2, 0.0])
    out = st.update(2, _box(1, 1.0, 0.0))  # from the last output, not the measurement
    np.testing.assert_allclose(out.centre[0, :2], [0.4, 0.0])
    out = st.update(5, _box(1, 1.0, 0.0))  # three frames later: 0.6 m allowed
    np.testing.assert_allclose(out.centre[0, :2], [1.0, 0.0])
    st2 = TrackStates(_cfg(speed_cap=2.0), fps=10, max_speed=top)
    st2.update(0, _box(7, 0.0, 0.0, cls=1))
    np.testing.assert_allclose(st2.update(1, _box(7, 0.0, 1.0, cls=1)).centre[0, :2], [0.0, 0.4])
    for kw in ({"speed_cap": 0.0}, {}):  # no bound: off, or no top speeds
        st3 = TrackStates(_cfg(**kw), fps=10, max_speed=top if kw else None)
        st3.update(0, _box(1, 0.0, 0.0))
        np.testing.assert_allclose(st3.update(1, _box(1, 1.0, 0.0)).centre[0, :2], [1.0, 0.0])


def test_the_bound_starts_from_a_coasted_output():
    st = TrackStates(_cfg(speed_cap=1.0, coast_velocity_decay=1.0), fps=10, max_speed=np.full(6, 1.0))
    for f in range(5):  # 0.5 m/s along x
        st.update(f, _box(1, 0.05 * f, 0.0))
    coasted = st.update(5, Boxes3D.empty())
    assert len(coasted) == 1
    out = st.update(6, _box(1, 3.0, 0.0))
    assert out.centre[0, 0] == pytest.approx(coasted.centre[0, 0] + 0.1)
