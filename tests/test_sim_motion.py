"""Agents and motion: yaw convention, obstacle avoidance, no overlaps, entering / leaving, config checks."""

from __future__ import annotations

import numpy as np
import pytest

from mtmc3d.core.errors import ConfigError
from mtmc3d.core.types import CLASSES
from mtmc3d.sim.agents import wrap
from mtmc3d.sim.config import SimConfig
from mtmc3d.sim.generate import SceneModel, preset_config

SHORT = {"num_frames": 240, "num_cameras": 1, "num_agents": 10, "late_enter_fraction": 0.3,
         "early_leave_fraction": 0.4}


@pytest.fixture(scope="module")
def model() -> SceneModel:
    return SceneModel.build(preset_config("tiny", **SHORT))


@pytest.mark.slow
@pytest.mark.parametrize("axis", ["x", "y"])
def test_yaw_follows_heading(axis: str) -> None:
    m = SceneModel.build(preset_config("tiny", **SHORT, heading_axis=(axis,) * 6))
    tr = m.traj
    yaw = m.yaw
    off = 0.0 if axis == "x" else -np.pi / 2
    np.testing.assert_allclose(wrap(yaw - tr.heading - off)[tr.active], 0.0, atol=1e-9)
    # heading is the direction of travel when walking steadily
    d = np.diff(tr.xy, axis=0) * 30.0
    sp = np.hypot(d[..., 0], d[..., 1])
    moving = tr.active[1:] & tr.active[:-1] & (sp > 0.5)
    err = np.abs(wrap(np.arctan2(d[..., 1], d[..., 0]) - tr.heading[1:]))[moving]
    assert moving.sum() > 100
    assert np.median(err) < 0.05 and np.mean(err < 0.5) > 0.85


@pytest.mark.slow
def test_agents_stay_clear_of_shelves_and_each_other(model: SceneModel) -> None:
    tr, a, w = model.traj, model.agents, model.world
    half_width = 0.5 * a.size[:, :2].min(axis=1)
    for f in range(tr.xy.shape[0]):
        idx = np.flatnonzero(tr.active[f])
        if len(idx) == 0:
            continue
        # grid clearance is quantised to the cell size
        assert np.all(w.clearance(tr.xy[f, idx]) >= half_width[idx] - w.nav_res), f
        p, r = tr.xy[f, idx], a.radius[idx]
        d = np.hypot(*(p[:, None] - p[None]).transpose(2, 0, 1))
        np.fill_diagonal(d, np.inf)
        assert np.all(d >= 0.95 * (r[:, None] + r[None, :])), f


def test_entering_and_leaving(model: SceneModel) -> None:
    act = model.traj.active
    first = np.array([np.flatnonzero(c)[0] if c.any() else -1 for c in act.T])
    last = np.array([np.flatnonzero(c)[-1] if c.any() else -1 for c in act.T])
    assert np.any(first > 0), "some identity enters mid-sequence"
    assert np.any((last >= 0) & (last < act.shape[0] - 1)), "some identity leaves mid-sequence"
    for i in range(act.shape[1]):  # ids are never reused: one contiguous presence interval
        if first[i] >= 0:
            assert act[first[i]:last[i] + 1, i].all()


def test_speeds_and_sizes_per_class(model: SceneModel) -> None:
    tr, a = model.traj, model.agents
    d = np.hypot(*np.diff(tr.xy, axis=0).transpose(2, 0, 1)) * 30.0
    both = tr.active[1:] & tr.active[:-1]
    for c in set(a.class_id.tolist()):
        sel = both & (a.class_id[None, :] == c)
        if not sel.any():
            continue
        pref = model.cfg.speed[c]
        assert d[sel].max() < 2.0 * pref, CLASSES[c].name
    base = np.array([CLASSES[c].size for c in a.class_id.tolist()])
    assert np.all(np.abs(a.size / base - 1) < 0.25)


def test_class_counts_and_empty() -> None:
    assert SimConfig(num_agents=20).counts() == (11, 2, 2, 2, 2, 1)  # largest remainder, ties by class id
    assert SimConfig(num_agents=0).counts() == (0,) * 6
    assert SimConfig(class_counts=(1, 0, 0, 0, 0, 2)).counts() == (1, 0, 0, 0, 0, 2)
    m = SceneModel.build(preset_config("tiny", num_agents=0, num_frames=5))
    assert m.traj.active.shape == (5, 0) and len(m.boxes(0)) == 0


@pytest.mark.parametrize("kw", [{"num_cameras": 0}, {"width": 8}, {"det_noise": "extreme"},
                                {"class_counts": (1, 2)}, {"camera_height_min": 9.0, "camera_height_max": 4.0},
                                {"heading_axis": ("x", "y", "z", "x", "y", "y")}, {"class_weights": (1.0,)}])
def test_config_rejects_bad_values(kw: dict) -> None:
    with pytest.raises(ConfigError):
        SimConfig(**kw)


def test_cameras_look_down_at_the_room() -> None:
    m = SceneModel.build(preset_config("tiny", num_frames=2, num_cameras=5))
    ids = [c.id for c in m.cameras]
    assert ids == ["Camera", "Camera_01", "Camera_02", "Camera_03", "Camera_04"]
    for cam in m.cameras:
        assert m.cfg.camera_height_min <= cam.centre[2] <= m.cfg.camera_height_max
        assert cam.R[2, 2] < -np.sin(np.deg2rad(14.0))  # optical axis pitched down >= 15 degrees
        centre = np.array([[m.world.room[0] / 2, m.world.room[1] / 2, 0.0]])
        _, z = cam.project(centre)
        assert z[0] > 0


def test_walking_pairs_stay_together() -> None:
    cfg = preset_config("tiny", num_frames=300, num_cameras=1, class_counts=(4, 0, 0, 0, 0, 0), pair_fraction=1.0,
                        late_enter_fraction=0.0, early_leave_fraction=0.0, meet_prob=0.0)
    m = SceneModel.build(cfg)
    xy, act = m.traj.xy, m.traj.active
    d = np.hypot(*(xy[:, :, None] - xy[:, None, :]).transpose(3, 0, 1, 2))  # (T, N, N)
    n = d.shape[1]
    d[:, np.arange(n), np.arange(n)] = np.inf
    assert act.all()
    nearest = d[60:].min(axis=2)  # after the start-up, everyone has a partner close by
    assert np.median(nearest) < 1.0 and np.mean(nearest < 1.6) > 0.9
    r = m.agents.radius
    assert np.all(d >= 0.95 * (r[:, None] + r[None, :])[None])
