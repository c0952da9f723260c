"""The surface depth learned on the scene (lift.surface_depth): the running median, and the pairwise estimate
from two views of one object that does not fill its box."""

from __future__ import annotations

import numpy as np
import pytest

from mtmc3d.lift.surface import SurfaceDepth


def test_running_median_per_class_after_enough_samples():
    sd = SurfaceDepth(3, min_samples=50)
    rng = np.random.default_rng(0)
    sd.add(np.zeros(40, dtype=np.int64), 0.1 + 0.02 * rng.standard_normal(40))
    assert sd.depth()[0] == 0.0  # fewer than min_samples: the box-face rule
    sd.add(np.zeros(40, dtype=np.int64), 0.1 + 0.02 * rng.standard_normal(40))
    assert sd.depth()[0] == pytest.approx(0.1, abs=0.015)
    # outliers beyond max_depth and NaN are not counted; other classes stay 0
    sd.add(np.array([0, 0, 1], dtype=np.int64), np.array([5.0, np.nan, 0.2]))
    assert sd.counts().tolist() == [80, 1, 0]
    assert sd.depth()[1:].tolist() == [0.0, 0.0]


def test_a_rare_class_of_a_group_takes_the_groups_pooled_median_until_it_has_its_own():
    """Classes 0 and 4 pooled (the legged ones): class 4, with too few estimates of its own, takes the median of
    the group's estimates once they are enough, then its own; class 2, outside the group, stays 0."""
    group = np.array([True, False, False, False, True, False])
    sd = SurfaceDepth(6, min_samples=50, group=group)
    rng = np.random.default_rng(1)
    sd.add(np.full(30, 4, dtype=np.int64), 0.2 + 0.01 * rng.standard_normal(30))
    sd.add(np.full(10, 2, dtype=np.int64), np.full(10, 0.3))
    assert sd.depth().tolist() == [0.0] * 6  # the group has 30 estimates: not enough
    sd.add(np.zeros(60, dtype=np.int64), 0.1 + 0.01 * rng.standard_normal(60))
    d = sd.depth()
    assert d[0] == pytest.approx(0.1, abs=0.015)  # its own
    assert 0.1 < d[4] < 0.2  # the pooled median of 90 estimates, 60 of them near 0.1 and 30 near 0.2
    assert d[4] == pytest.approx(0.105, abs=0.015) and d[2] == 0.0
    sd.add(np.full(30, 4, dtype=np.int64), 0.2 + 0.01 * rng.standard_normal(30))
    assert sd.depth()[4] == pytest.approx(0.2, abs=0.015)  # 60 of its own now
    alone = SurfaceDepth(6, min_samples=50)  # no group: each class from its own alone
    alone.add(np.zeros(60, dtype=np.int64), np.full(60, 0.1))
    alone.add(np.full(30, 4, dtype=np.int64), np.full(30, 0.2))
    assert alone.depth()[4] == 0.0


def test_a_body_thinner_than_its_box_is_measured_from_pairs_of_views_and_centred():
    """A person whose body (a 0.3 x 0.25 m cuboid) does not fill its 0.55 x 0.45 m box, seen by three cameras
    around it at several places: the pairs of views measure how far its depth positions lie beyond its
    centre, and a box fitted from one camera's view then puts the faces that far beyond the points, nearer
    the centre."""
    from mtmc3d.core.types import NUM_CLASSES, Boxes3D, Detections, GlobalTracks
    from mtmc3d.lift import LiftConfig, Lifter
    from mtmc3d.sim.cuboids import project_boxes, render, ring_cameras

    cams = ring_cameras(3, width=320, height_px=240, radius=7.0)
    places = [(0.4 * np.cos(a), 0.4 * np.sin(a), a) for a in np.linspace(0.0, 2.0 * np.pi, 8, endpoint=False)]

    def frame(x: float, y: float, yaw: float, views: int = 3):
        body = Boxes3D(centre=[[x, y, 0.85]], size=[[0.3, 0.25, 1.7]], yaw=[yaw], class_id=[0], track_id=[1])
        depth, inst, tracked, members = {}, {}, {}, []
        for cid, cam in list(cams.items())[:views]:
            depth[cid], inst[cid] = render(cam, body)
            xyxy = project_boxes(cam, body, inst[cid])
            tracked[cid] = Detections(xyxy=xyxy, score=[0.9], class_id=[0], track_id=[7])
            members.append((cid, 0))
        tracks = GlobalTracks.from_members(track_id=np.array([1]), class_id=np.array([0]), xy=np.array([[x, y]]),
                                           score=np.array([0.9]), members=[members])
        return tracks, tracked, depth, inst

    def run(on: bool) -> tuple[float, float]:
        lifter = Lifter(LiftConfig(segmenter="oracle", surface_depth=on, yaw_refine=False), cams)
        lifter.surface = SurfaceDepth(NUM_CLASSES, min_samples=6)
        errs = []
        for f, (x, y, yaw) in enumerate(places * 2):
            single = f >= len(places)  # first all three cameras (learning), then one
            tracks, tracked, depth, inst = frame(x, y, yaw, 1 if single else 3)
            lifter.observe(f, tracked, depth.get, inst.get)
            out = lifter.update(f, tracks, tracked, depth.get, inst.get)
            assert lifter._raw_pos == {}  # this frame's views only: nothing carries over to the next
            if single:
                errs.append(float(np.hypot(*(out.centre[0, :2] - [x, y]))))
        return float(lifter.surface.depth()[0]), float(np.mean(errs))

    learned, err_on = run(True)
    unused, err_off = run(False)
    assert unused == 0.0  # off: nothing learned
    assert 0.03 < learned < 0.2
    assert err_off > 0.08  # one view: the centre lands beyond the body by the surface's depth
    assert err_on < 0.6 * err_off
