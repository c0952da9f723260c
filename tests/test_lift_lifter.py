"""The Lifter end to end on analytically rendered cuboids: modes, fusion and yaw through the stage, bad input
(never a crash or NaN: baseline fallback with counted warnings), determinism, the empty frame."""

from __future__ import annotations

import numpy as np
import pytest

from mtmc3d.core.errors import ConfigError
from mtmc3d.core.types import Boxes3D, Detections, GlobalTracks
from mtmc3d.lift import LiftConfig, Lifter
from mtmc3d.lift.edges import edge_centres
from mtmc3d.lift.priors import ClassPriors
from mtmc3d.sim.cuboids import project_boxes, render, ring_cameras

CAMS = ring_cameras(3, width=320, height_px=240, radius=7.0)


def _members(tracks: GlobalTracks) -> list[list[tuple[str, int]]]:
    return [tracks.members(i) for i in range(len(tracks))]

def _frame(gt: Boxes3D, ids=None, split: dict[int, int] | None = None):
    """Render ``gt`` in every camera; one tracked box per visible object; one output track per object
    (``ids`` global ids). ``split = {object: new id}`` gives that object a second global id in the cameras
    after the first (a spatial-association error)."""
    ids = list(range(len(gt))) if ids is None else list(ids)
    depth, inst, tracked = {}, {}, {}
    members: dict[int, list[tuple[str, int]]] = {}
    for n, (cid, cam) in enumerate(CAMS.items()):
        depth[cid], inst[cid] = render(cam, gt)
        xyxy = project_boxes(cam, gt, inst[cid])
        vis = np.flatnonzero(np.all(np.isfinite(xyxy), axis=1))
        tracked[cid] = Detections(xyxy=xyxy[vis], score=np.full(len(vis), 0.9), class_id=gt.class_id[vis])
        for row, k in enumerate(vis.tolist()):
            gid = split[k] if split and k in split and n > 0 else ids[k]
            members.setdefault(gid, []).append((cid, row))
    gids = sorted(members)
    cls = {ids[k]: gt.class_id[k] for k in range(len(gt))} | {v: gt.class_id[k] for k, v in (split or {}).items()}
    pos = {ids[k]: gt.centre[k, :2] for k in range(len(gt))} | {v: gt.centre[k, :2] for k, v in (split or {}).items()}
    tracks = GlobalTracks.from_members(track_id=np.array(gids, dtype=np.int64),
                                       class_id=np.array([cls[g] for g in gids]),
                                       xy=np.array([pos[g] for g in gids]).reshape(-1, 2),
                                       score=np.full(len(gids), 0.7), members=[members[g] for g in gids])
    return tracks, tracked, depth, inst


def _person(x: float, y: float, yaw: float = 0.0) -> tuple:
    return (x, y, 0.55, 0.45, 1.7, yaw, 0)


def _gt(rows: list[tuple]) -> Boxes3D:
    a = np.array(rows, dtype=float).reshape(-1, 7)
    return Boxes3D(centre=np.stack([a[:, 0], a[:, 1], a[:, 4] / 2], axis=1), size=a[:, 2:5], yaw=a[:, 5],
                   class_id=a[:, 6].astype(int))


def _finite(b: Boxes3D) -> bool:
    return bool(np.all(np.isfinite(b.centre)) and np.all(np.isfinite(b.size)) and np.all(np.isfinite(b.yaw)))


def test_empty_frame_and_baseline_mode():
    lifter = Lifter(LiftConfig(), CAMS)
    empty = GlobalTracks.from_members(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros(0), [])
    assert len(lifter.update(0, empty, {})) == 0
    gt = _gt([_person(0.5, 0.5)])
    tracks, tracked, depth, _ = _frame(gt)
    base = Lifter(LiftConfig(mode="baseline"), CAMS).update(0, tracks, tracked, depth.get)
    prior = ClassPriors.default().size[0]
    np.testing.assert_allclose(base.size[0], prior)
    np.testing.assert_allclose(base.centre[0], [0.5, 0.5, prior[2] / 2])


def test_two_ids_of_one_object_fuse_and_neighbours_stay_apart():
    gt = _gt([_person(-0.8, 0.0), _person(0.8, 0.2)])
    tracks, tracked, depth, inst = _frame(gt, ids=[5, 8], split={0: 3})
    assert len(tracks.track_id) == 3
    lifter = Lifter(LiftConfig(segmenter="oracle"), CAMS)
    out = lifter.update(0, tracks, tracked, depth.get, inst.get)
    assert sorted(out.track_id.tolist()) == [3, 8]  # fused into the minimum id
    assert lifter.stats["fused"] == 1
    k = int(np.flatnonzero(out.track_id == 3)[0])
    # each part sees the person from one or two cameras only (cluster means biased towards them)
    np.testing.assert_allclose(out.centre[k, :2], gt.centre[0, :2], atol=0.12)
    off = Lifter(LiftConfig(segmenter="oracle", fusion=False), CAMS).update(0, tracks, tracked, depth.get, inst.get)
    assert len(off) == 3


def _heading_along_x() -> ClassPriors:
    """Default priors with every class's heading along local X (the synthetic persons' yaw = heading)."""
    d = ClassPriors.default()
    return ClassPriors(size=d.size, volume=d.volume, yaw_offset=np.zeros_like(d.yaw_offset),
                       heading_axis=("x",) * len(d.heading_axis), samples=d.samples + 100,
                       heading_samples=d.heading_samples + 100)  # as if learned


@pytest.mark.slow
def test_yaw_refinement_through_the_lifter():
    prior = _heading_along_x()
    lifter = Lifter(LiftConfig(segmenter="oracle"), CAMS, prior)
    no_yaw = Lifter(LiftConfig(segmenter="oracle", yaw_refine=False), CAMS, prior)
    heading = 0.7
    for f in range(0, 21):
        d = 0.03 * f
        gt = _gt([_person(-0.3 + d * np.cos(heading), -0.3 + d * np.sin(heading), heading)])
        tracks, tracked, depth, inst = _frame(gt, ids=[4])
        out = lifter.update(f, tracks, tracked, depth.get, inst.get)
        out0 = no_yaw.update(f, tracks, tracked, depth.get, inst.get)
    assert out.yaw[0] == pytest.approx(heading, abs=0.1)
    assert out0.yaw[0] == 0.0
    # extents are measured in the box's own frame once the yaw is known
    np.testing.assert_allclose(out.size[0], gt.size[0], atol=0.06)


def test_yaw_second_feeds_the_fitted_centres_to_the_heading():
    """lift.yaw_second = fitted: each frame's fitted box centres go to the yaw refiner as its second series;
    'off' keeps none."""
    gt = _gt([_person(0.2, -0.1)])
    tracks, tracked, depth, inst = _frame(gt, ids=[4])
    on = Lifter(LiftConfig(segmenter="oracle", yaw_second="fitted"), CAMS, _heading_along_x())
    off = Lifter(LiftConfig(segmenter="oracle", yaw_second="off"), CAMS, _heading_along_x())
    for f in range(3):
        a = on.update(f, tracks, tracked, depth.get, inst.get)
        off.update(f, tracks, tracked, depth.get, inst.get)
    second = on.yaw._tracks[4].second
    assert second is not None and [r[0] for r in second] == [0, 1, 2]
    np.testing.assert_allclose(second[-1][1:], a.centre[0, :2])
    assert off.yaw._tracks[4].second is None


@pytest.mark.parametrize("case", ["no_depth_source", "depth_none", "wrong_shape", "all_nan", "box_outside",
                                  "bad_row", "unknown_camera", "nan_ground", "source_raises"])
def test_bad_input_falls_back_to_baseline_with_counted_warning(case):
    gt = _gt([_person(0.2, -0.1), _person(-1.0, 0.9)])
    tracks, tracked, depth, _ = _frame(gt)
    src = depth.get
    if case == "depth_none":
        src = lambda cam: None  # noqa: E731
    elif case == "wrong_shape":
        src = lambda cam: depth[cam][:-1]  # noqa: E731
    elif case == "all_nan":
        src = lambda cam: np.full_like(depth[cam], np.nan)  # noqa: E731
    elif case == "box_outside":
        tracked = {c: d.with_(xyxy=d.xyxy + 5000.0) for c, d in tracked.items()}
    elif case == "bad_row":
        tracks = GlobalTracks.from_members(tracks.track_id, tracks.class_id, tracks.xy, tracks.score,
                            [[(c, r + 10) for c, r in m] for m in _members(tracks)])
    elif case == "unknown_camera":
        tracks = GlobalTracks.from_members(tracks.track_id, tracks.class_id, tracks.xy, tracks.score,
                            [[("Nope", r) for _, r in m] for m in _members(tracks)])
    elif case == "nan_ground":
        g = tracks.xy.copy()
        g[1] = np.nan
        tracks = GlobalTracks.from_members(tracks.track_id, tracks.class_id, g, tracks.score, _members(tracks))
    elif case == "source_raises":
        def src(cam):
            raise OSError("depth file truncated")
    lifter = Lifter(LiftConfig(), CAMS)
    out = lifter.update(0, tracks, tracked, None if case == "no_depth_source" else src, None)
    assert _finite(out)
    if case == "nan_ground":
        assert len(out) == 1 and lifter.warnings["bad_track"] == 1
        return
    assert len(out) == 2
    assert lifter.stats["baseline"] == 2 and lifter.warnings["no_points"] == 2
    expected = {"no_depth_source": "depth_missing", "depth_none": "depth_missing", "source_raises": "depth_missing",
                "wrong_shape": "depth_shape", "all_nan": "empty_mask_or_invalid_depth", "box_outside": "box_outside",
                "bad_row": "bad_member_row", "unknown_camera": "unknown_camera"}[case]
    assert lifter.warnings[expected] > 0
    np.testing.assert_allclose(out.centre[:, :2], tracks.xy, atol=1e-12)


def test_partial_bad_input_keeps_the_good_cameras():
    gt = _gt([_person(0.2, -0.1)])
    tracks, tracked, depth, _ = _frame(gt)
    first = next(iter(CAMS))
    lifter = Lifter(LiftConfig(), CAMS)
    out = lifter.update(0, tracks, tracked, lambda c: None if c == first else depth[c])
    assert lifter.warnings["depth_missing"] == 1 and lifter.stats["fitted"] == 1
    # two cameras see only the faces turned to them: the cluster mean (paper) is biased towards them
    np.testing.assert_allclose(out.centre[0, :2], gt.centre[0, :2], atol=0.15)


def test_deterministic_and_inputs_untouched():
    gt = _gt([_person(0.2, -0.1), _person(-1.0, 0.9), (1.5, 1.5, 1.2, 2.0, 2.5, 0.3, 1)])
    tracks, tracked, depth, _ = _frame(gt)
    before = {c: d.copy() for c, d in depth.items()}
    a = Lifter(LiftConfig(), CAMS).update(0, tracks, tracked, depth.get)
    b = Lifter(LiftConfig(), CAMS).update(0, tracks, tracked, depth.get)
    for f in ("centre", "size", "yaw", "track_id"):
        assert getattr(a, f).tobytes() == getattr(b, f).tobytes()
    for c in depth:
        np.testing.assert_array_equal(depth[c], before[c])
    assert Lifter(LiftConfig(), CAMS).timer.seconds == {}


def test_sam_needs_a_model_and_box_segmenter_runs():
    with pytest.raises(ConfigError, match="sam"):
        Lifter(LiftConfig(segmenter="sam"), CAMS)
    gt = _gt([_person(0.2, -0.1)])
    tracks, tracked, depth, _ = _frame(gt)
    out = Lifter(LiftConfig(segmenter="box"), CAMS).update(0, tracks, tracked, depth.get)
    assert _finite(out) and len(out) == 1


def test_yaw_source_ground_uses_the_track_ground_point():
    gt = _gt([_person(0.2, -0.1)])
    tracks, tracked, depth, inst = _frame(gt)
    cfg = {"segmenter": "oracle", "static_yaw": "default"}
    by_box = Lifter(LiftConfig(yaw_source="box", **cfg), CAMS, _heading_along_x())
    by_ground = Lifter(LiftConfig(yaw_source="ground", **cfg), CAMS, _heading_along_x())
    for f in range(0, 11):  # the object stands still, its reported ground point moves along +y
        moved = GlobalTracks.from_members(tracks.track_id, tracks.class_id, tracks.xy + [0.0, 0.05 * f], tracks.score,
                           _members(tracks))
        a = by_box.update(f, moved, tracked, depth.get, inst.get)
        b = by_ground.update(f, moved, tracked, depth.get, inst.get)
    assert a.yaw[0] == 0.0
    assert b.yaw[0] == pytest.approx(np.pi / 2)


@pytest.mark.parametrize("per_view, total, views, expected", [(800, 2400, 1, 800), (800, 2400, 6, 400),
                                                              (0, 2400, 4, 600), (800, 0, 6, 800), (0, 0, 3, 0),
                                                              (800, 2400, 0, 800)])
def test_view_cap(per_view, total, views, expected):
    lifter = Lifter(LiftConfig(max_pixels_per_view=per_view, max_pixels_per_object=total), CAMS)
    assert lifter._view_caps(np.array([views])).tolist() == [expected]
    assert lifter._view_caps(np.zeros(0, dtype=np.int64)).shape == (0,)


@pytest.mark.parametrize("static_yaw", ["default", "footprint"])
@pytest.mark.parametrize("yaw", [0.6, -1.0])
def test_parked_forklift_gets_its_yaw_from_the_footprint(static_yaw, yaw):
    """A forklift (1.16 x 2.02, heading along local Y) that never moves: 'default' keeps default_yaw 0, the
    footprint gives its orientation modulo pi in the prior's convention."""
    gt = _gt([(0.3, -0.2, 1.16, 2.02, 2.5, yaw, 1)])
    tracks, tracked, depth, inst = _frame(gt)
    lifter = Lifter(LiftConfig(segmenter="oracle", static_yaw=static_yaw), CAMS)
    for f in range(3):
        out = lifter.update(f, tracks, tracked, depth.get, inst.get)
    err = abs((out.yaw[0] - yaw + np.pi / 2) % np.pi - np.pi / 2)
    if static_yaw == "default":
        assert out.yaw[0] == 0.0 and lifter.stats["footprint_yaw"] == 0
    else:
        assert err < np.radians(8) and lifter.stats["footprint_yaw"] == 3
        np.testing.assert_allclose(out.size[0, :2], [1.16, 2.02], atol=0.2)
        # the compiled footprint (lift.kernels) gives the numpy path's yaw, bit for bit
        ref = Lifter(LiftConfig(segmenter="oracle", static_yaw=static_yaw, kernels="numpy"), CAMS)
        for f in range(3):
            got = ref.update(f, tracks, tracked, depth.get, inst.get)
        assert got.yaw[0] == out.yaw[0] and ref.stats["footprint_yaw"] == 3


# ---------------------------------------------------------------------------------------------- observe
def _with_ids(tracked: dict) -> dict:
    return {c: d.with_(track_id=np.arange(len(d), dtype=np.int64)) for c, d in tracked.items()}


@pytest.mark.parametrize("segmenter", ["oracle", "depth"])
def test_observe_places_each_view_and_update_reuses_its_points(segmenter):
    """Every row gets its own depth position (near its object, far better than a fixed offset would), and the
    boxes of update() after observe() equal those of update() alone (objects seen by <= 3 cameras keep all
    their points)."""
    gt = _gt([_person(-2.0, 1.5, 0.4), _person(2.0, -1.5), (0.5, 0.2, 1.16, 2.02, 2.56, 0.7, 1)])
    tracks, tracked, depth, inst = _frame(gt)
    tracked = _with_ids(tracked)
    cfg = LiftConfig(segmenter=segmenter)
    ref = Lifter(cfg, CAMS).update(0, tracks, tracked, depth.get, inst.get)
    lifter = Lifter(cfg, CAMS)
    pos = lifter.observe(0, tracked, depth.get, inst.get)
    for g, mem in zip(tracks.track_id.tolist(), _members(tracks), strict=True):
        for cam, row in mem:
            err = np.hypot(*(pos[cam][row] - gt.centre[g, :2]))
            assert err < (0.5 if gt.class_id[g] == 1 else 0.2), (cam, row, err)
    out = lifter.update(0, tracks, tracked, depth.get, inst.get)
    for f in ("centre", "size", "yaw", "track_id", "class_id"):
        np.testing.assert_array_equal(getattr(out, f), getattr(ref, f))
    # the kept points are for that frame only: the next frame samples again
    assert lifter._observed is None


def test_observe_drops_positions_the_box_contradicts():
    """A depth position on the background behind a person (its box is larger than the prior box would look
    there) or far from the box's foot point falls back (NaN)."""
    gt = _gt([_person(0.0, 0.0)])
    _, tracked, depth, inst = _frame(gt)
    tracked = _with_ids(tracked)
    lifter = Lifter(LiftConfig(segmenter="oracle"), CAMS)
    cam = next(iter(CAMS))
    d = tracked[cam]
    c = CAMS[cam]
    good = lifter.observe(0, tracked, depth.get, inst.get)[cam]
    assert not lifter._implausible(cam, d, good).any()
    away = good - 3.0 * (c.centre[:2] - good) / np.linalg.norm(c.centre[:2] - good)  # 3 m farther away
    side = good + np.array([[0.0, 2.5]])
    assert lifter._implausible(cam, d, away).all() and lifter._implausible(cam, d, side).all()
    assert lifter.stats["observe_implausible"] >= 2


def test_box_edges_place_the_centre_and_vouch_for_a_hidden_bottom():
    """Both edge estimates of a forklift's centre land near it. A depth position 2.2 m in front of it (on an
    occluder) passes the bottom-centre check but not the edge check; with the box bottom hidden (raised), the
    correct position fails the bottom-centre check but the top edge vouches for it."""
    fork = ClassPriors.default().size[1]
    gt = _gt([(0.5, 0.2, *fork, 0.7, 1)])
    _, tracked, _, _ = _frame(gt)
    edges, foot_only = Lifter(LiftConfig(), CAMS), Lifter(LiftConfig(observe_box_edges=False), CAMS)
    for cam, d in tracked.items():
        c = CAMS[cam]
        size = ClassPriors.default().size[d.class_id]
        for est in edge_centres(c, d.xyxy, size, np.full((len(d), 2), np.nan)):
            assert np.hypot(*(est[0] - gt.centre[0, :2])) < 0.6, cam
        true = gt.centre[:, :2]
        ray = (true - c.centre[:2]) / np.linalg.norm(true - c.centre[:2])
        occluder = true - 2.2 * ray
        assert not foot_only._implausible(cam, d, occluder)[0] and edges._implausible(cam, d, occluder)[0]
        hidden = d.with_(xyxy=d.xyxy + np.array([[0, 0, 0, -0.45]]) * (d.xyxy[:, 3:4] - d.xyxy[:, 1:2]))
        assert foot_only._implausible(cam, hidden, true)[0] and not edges._implausible(cam, hidden, true)[0]
        assert not edges._implausible(cam, d, true)[0]
        # both edges on the image border: nothing to check against, the depth position stands
        both = d.with_(xyxy=np.array([[d.xyxy[0, 0], 0.0, d.xyxy[0, 2], c.height]]))
        lax = {"observe_range_factor": 100.0}  # (the box's height check would flag such a box by itself)
        assert not Lifter(LiftConfig(**lax), CAMS)._implausible(cam, both, occluder)[0]
        assert Lifter(LiftConfig(**lax, observe_box_edges=False), CAMS)._implausible(cam, both, occluder + 3 * ray)[0]


def test_a_rejected_depth_position_falls_back_to_the_top_edge_when_the_bottom_is_hidden():
    """A person behind a low occluder: the box ends at the occluder's top edge, so the bottom's floor point lies
    far beyond the person, while the top edge still places it. A depth position off by more than the check's room
    (but nearer the top edge's centre) is rejected; it falls back to the top edge's centre, not to NaN (the foot
    point); without ``observe_edge_fallback``, or where the edges agree (an uncut box), it is NaN."""
    gt = _gt([_person(0.0, 0.0)])
    _, tracked, _, _ = _frame(gt)
    on, off = Lifter(LiftConfig(), CAMS), Lifter(LiftConfig(observe_edge_fallback=False), CAMS)
    size = ClassPriors.default().size[0]
    room = LiftConfig().observe_foot_factor * np.hypot(size[0], size[1])
    true = gt.centre[:, :2]
    checked = 0
    for cam, d in tracked.items():
        c = CAMS[cam]
        ray = (true - c.centre[:2]) / np.linalg.norm(true - c.centre[:2])
        hidden = d.with_(xyxy=d.xyxy + np.array([[0, 0, 0, -0.6]]) * (d.xyxy[:, 3:4] - d.xyxy[:, 1:2]))
        foot, top = edge_centres(c, hidden.xyxy, size[None, :], np.full((1, 2), np.nan))
        if not (np.all(np.isfinite(top)) and np.hypot(*(foot[0] - top[0])) > room):
            continue  # this camera's raised bottom edge does not move its foot far enough
        checked += 1
        wrong = top - 1.3 * room * ray  # in front of the person, nearer the top edge's centre than the foot's
        alt: dict[str, np.ndarray] = {}
        assert on._implausible_many({cam: hidden}, {cam: wrong}, alt)[cam][0]
        np.testing.assert_allclose(alt[cam][0], top[0])
        assert np.hypot(*(alt[cam][0] - true[0])) < 0.5 * np.hypot(*(foot[0] - true[0]))  # far better than the foot
        alt_off: dict[str, np.ndarray] = {}
        assert off._implausible_many({cam: hidden}, {cam: wrong}, alt_off)[cam][0]
        assert np.all(np.isnan(alt_off[cam][0]))
        # an uncut box: its edges agree, a rejected position falls back to the foot point
        alt_uncut: dict[str, np.ndarray] = {}
        far = true + 3.0 * ray
        assert on._implausible_many({cam: d}, {cam: far}, alt_uncut)[cam][0]
        assert np.all(np.isnan(alt_uncut[cam][0]))
    assert checked >= 1


def test_a_cluster_far_from_its_track_gives_way_to_the_track_position_unless_another_track_is_there():
    """A parked forklift's points lie 3 m from the one track placed beside it (its views found the object, the
    association put the track elsewhere): the box goes to the track's position at the prior size; with a
    second forklift track on the object, the cloud is that one's and is kept (fusion merges the two boxes)."""
    from dataclasses import replace

    fork = ClassPriors.default().size[1]
    gt = _gt([(0.5, 0.2, *fork, 0.7, 1)])
    tracks, tracked, depth, inst = _frame(gt)
    moved = replace(tracks, xy=tracks.xy + np.array([[3.0, 0.0]]))
    lifter = Lifter(LiftConfig(segmenter="oracle"), CAMS)
    out = lifter.update(0, moved, tracked, depth.get, inst.get)
    np.testing.assert_allclose(out.centre[0, :2], moved.xy[0])
    np.testing.assert_allclose(out.size[0], fork)
    assert lifter.stats["far_cluster"] == 1 and lifter.fitted_ids.size == 0  # the box is not a fitted one
    kept = Lifter(LiftConfig(segmenter="oracle", far_cluster_fallback=False), CAMS)
    keep = kept.update(0, moved, tracked, depth.get, inst.get)
    assert kept.fitted_ids.tolist() == [0]
    assert np.hypot(*(keep.centre[0, :2] - gt.centre[0, :2])) < 0.3
    both = GlobalTracks.from_members(track_id=np.array([0, 1]), class_id=np.array([1, 1]),
                                     xy=np.concatenate([moved.xy, tracks.xy]), score=np.array([0.7, 0.7]),
                                     members=[tracks.members(0), tracks.members(0)])
    two = Lifter(LiftConfig(segmenter="oracle"), CAMS)
    fused = two.update(0, both, tracked, depth.get, inst.get)
    assert len(fused) == 1 and np.hypot(*(fused.centre[0, :2] - gt.centre[0, :2])) < 0.3
    assert two.stats["far_cluster"] == 0


def test_people_are_sized_from_their_measured_height():
    """With priors in which a person's footprint scales with the height, a short person's box is the measured
    height times the learned ratios (not the prior size); the paper's volume-gated size keeps the prior."""
    from dataclasses import replace

    pri = ClassPriors.default()
    ratio = np.full((6, 2), np.nan)
    ratio_std = np.full((6, 2), np.nan)
    ratio[0], ratio_std[0] = (0.32, 0.25), (0.005, 0.005)
    std = np.full((6, 3), np.nan)
    std[0] = (0.03, 0.03, 0.12)
    pri = replace(pri, size=pri.size.copy(), size_std=std, shape_ratio=ratio, shape_ratio_std=ratio_std)
    pri.size[0] = (0.6, 0.46, 1.84)
    assert pri.height_scaled().tolist() == [True] + [False] * 5
    gt = _gt([(0.3, -0.2, 0.6, 0.5, 1.62, 0.3, 0)])  # broader than the ratios say
    tracks, tracked, depth, inst = _frame(gt)
    scaled = Lifter(LiftConfig(segmenter="oracle"), CAMS, pri).update(0, tracks, tracked, depth.get, inst.get)
    assert scaled.size[0, 2] == pytest.approx(1.62, abs=0.03)
    np.testing.assert_allclose(scaled.size[0, :2], np.array([0.32, 0.25]) * scaled.size[0, 2], rtol=1e-9)
    gated = Lifter(LiftConfig(segmenter="oracle", size_from_height=False), CAMS, pri).update(
        0, tracks, tracked, depth.get, inst.get)
    assert gated.size[0, 0] > scaled.size[0, 0] + 0.04  # the fitted footprint
    tall = _gt([(0.3, -0.2, 0.8, 0.6, 2.5, 0.3, 0)])  # 5.5 sigma above the mean height: the prior
    tracks, tracked, depth, inst = _frame(tall)
    out = Lifter(LiftConfig(segmenter="oracle"), CAMS, pri).update(0, tracks, tracked, depth.get, inst.get)
    np.testing.assert_allclose(out.size[0], pri.size[0])  # the volume gate's prior


@pytest.mark.parametrize("measured", [False, True])
def test_height_measured_where_the_footprint_does_not_scale(measured):
    """Priors in which people's heights vary but their footprints do not scale with them (no shape ratios): a
    short person whose fitted volume fails the gate gets the prior footprint and, with ``height_measured``,
    the measured height; a height beyond size_height_sigmas keeps the prior."""
    from dataclasses import replace

    pri = ClassPriors.default()
    std = np.full((6, 3), np.nan)
    std[0] = (0.03, 0.03, 0.12)
    pri = replace(pri, size=pri.size.copy(), size_std=std, samples=pri.samples + 100)
    pri.size[0] = (0.6, 0.46, 1.84)
    assert not pri.height_scaled()[0] and not pri.rigid(0.05)[0]
    cfg = LiftConfig(segmenter="oracle", height_measured=measured)
    gt = _gt([(0.3, -0.2, 0.3, 0.25, 1.62, 0.3, 0)])  # too small a volume for the gate: the prior footprint
    tracks, tracked, depth, inst = _frame(gt)
    out = Lifter(cfg, CAMS, pri).update(0, tracks, tracked, depth.get, inst.get)
    np.testing.assert_allclose(out.size[0, :2], pri.size[0, :2])
    if measured:
        assert out.size[0, 2] == pytest.approx(1.62, abs=0.03)
        assert out.centre[0, 2] == pytest.approx(0.5 * out.size[0, 2])
    else:
        assert out.size[0, 2] == pri.size[0, 2]
    tall = _gt([(0.3, -0.2, 0.3, 0.25, 2.5, 0.3, 0)])  # 5.5 sigma above the mean height: the prior
    tracks, tracked, depth, inst = _frame(tall)
    out = Lifter(cfg, CAMS, pri).update(0, tracks, tracked, depth.get, inst.get)
    assert out.size[0, 2] == pytest.approx(pri.size[0, 2])


def _box_shaped(c: int, error: float = 1.0) -> ClassPriors:
    from dataclasses import replace

    bye = np.full(6, np.nan)
    bye[c] = error
    return replace(ClassPriors.default(), box_yaw_error=bye)


@pytest.mark.parametrize("yaw", [0.5, 2.3])
def test_a_still_box_shaped_object_takes_the_yaw_of_its_2d_boxes(yaw):
    """A parked transporter without depth (no cloud, no footprint): with its class learned box-shaped, the
    silhouette of its boxes in three cameras gives its yaw; without (box_yaw_error unknown) it keeps 0."""
    size = ClassPriors.default().size[3]
    gt = _gt([(0.4, -0.3, *size, yaw, 3)])
    tracks, tracked, _, _ = _frame(gt)
    learned = Lifter(LiftConfig(segmenter="oracle"), CAMS, _box_shaped(3))
    unknown = Lifter(LiftConfig(segmenter="oracle"), CAMS, ClassPriors.default())
    a = learned.update(0, tracks, tracked, None)
    b = unknown.update(0, tracks, tracked, None)
    assert abs((a.yaw[0] - yaw + np.pi / 2) % np.pi - np.pi / 2) < np.radians(4)
    assert learned.stats["silhouette_yaw"] == 1
    assert b.yaw[0] == 0.0 and unknown.stats["silhouette_yaw"] == 0
    off = Lifter(LiftConfig(segmenter="oracle", silhouette_max_error=0.0), CAMS, _box_shaped(3))
    assert off.update(0, tracks, tracked, None).yaw[0] == 0.0


@pytest.mark.parametrize("hysteresis", [0.02, 0.0])
def test_a_still_box_keeps_its_yaw_through_jittering_boxes_but_follows_a_turn(hysteresis):
    """A parked transporter (no depth: its yaw from its boxes) whose boxes grow by a pixel on the next frame
    keeps the yaw decided on the first (``silhouette_hysteresis``; without it the yaw moves with the boxes); one
    that turned by 50 degrees takes its new yaw."""
    size = ClassPriors.default().size[3]
    gt = _gt([(0.4, -0.3, *size, 0.5, 3)])
    tracks, tracked, _, _ = _frame(gt)
    lifter = Lifter(LiftConfig(segmenter="oracle", silhouette_hysteresis=hysteresis), CAMS, _box_shaped(3))
    first = lifter.update(0, tracks, tracked, None).yaw[0]
    jitter = {c: d.with_(xyxy=d.xyxy + np.array([-1.0, -1.0, 1.0, 1.0])) for c, d in tracked.items()}
    second = lifter.update(1, tracks, jitter, None).yaw[0]
    assert (second == first) == (hysteresis > 0)
    assert abs((second - 0.5 + np.pi / 2) % np.pi - np.pi / 2) < np.radians(4)
    turned = _gt([(0.4, -0.3, *size, 0.5 + np.radians(50), 3)])
    t2, tr2, _, _ = _frame(turned)
    third = lifter.update(2, t2, tr2, None).yaw[0]
    assert abs((third - 0.5 - np.radians(50) + np.pi / 2) % np.pi - np.pi / 2) < np.radians(4)


@pytest.mark.parametrize("hold", [True, False])
def test_an_undecided_frame_keeps_the_last_decided_still_yaw(hold):
    """A parked forklift's footprint decides its yaw while depth lasts; when depth goes, its box keeps that yaw
    (still_yaw_hold) instead of falling back to default_yaw."""
    gt = _gt([(0.3, -0.2, 1.16, 2.02, 2.5, 0.6, 1)])
    tracks, tracked, depth, inst = _frame(gt)
    lifter = Lifter(LiftConfig(segmenter="oracle", still_yaw_hold=hold, footprint_interval=1), CAMS)
    first = lifter.update(0, tracks, tracked, depth.get, inst.get)
    later = lifter.update(1, tracks, tracked, None)
    assert abs((first.yaw[0] - 0.6 + np.pi / 2) % np.pi - np.pi / 2) < np.radians(8)
    assert later.yaw[0] == (first.yaw[0] if hold else 0.0)


def test_repeated_fallbacks_are_counted_not_logged_as_warnings(caplog):
    import logging

    lifter = Lifter(LiftConfig(), CAMS)
    with caplog.at_level(logging.INFO, logger="mtmc3d.lift"):
        for frame in range(3):
            lifter._warn("no_points", 2, frame, camera="Camera")
    assert lifter.warnings["no_points"] == 6  # the end-of-run counter lift_no_points
    records = [r for r in caplog.records if "no points" in r.getMessage()]
    assert len(records) == 1 and records[0].levelno == logging.INFO  # -v shows the first; never a warning


def test_a_view_cut_by_the_image_border_is_placed_beyond_its_visible_end():
    """The visible half of a forklift's side (the rest beyond the image border): the midrange of its points
    sits a quarter of the side off; anchored on the visible end plus half the mean side, it is near the
    centre. Without a cut the midrange stays."""
    from types import SimpleNamespace

    from mtmc3d.lift.boxfit import view_positions

    w, l = 1.16, 2.02
    half = 0.25 * (w + l)
    rng = np.random.default_rng(0)
    # camera at the origin looking along +x at an object centred at (8, 0); its near face x = 8 - w / 2;
    # points only on y in [-half, 0.1] (the part of the face inside the image)
    y = rng.uniform(-half, 0.1, 400)
    pts = np.column_stack([np.full(400, 8.0 - w / 2), y, rng.uniform(0, 2, 400)])
    clouds = [(pts, np.ones(400))]
    views = SimpleNamespace(obj=np.array([0]), xy=np.array([[0.0, 0.0]]))
    wl = np.array([[w, l]])
    plain = view_positions(clouds, views, wl)[0]
    cut = view_positions(clouds, views, wl, cut=np.array([[0.0, 1.0]]))[0]  # cut on the +y side
    assert abs(plain[1] - 0.0) > 0.3
    assert abs(cut[1] - 0.0) < 0.15
    np.testing.assert_allclose(view_positions(clouds, views, wl, cut=np.zeros((1, 2)))[0], plain)
    # a cloud spanning the whole side is not moved even when its box touches the border
    full = np.column_stack([np.full(400, 8.0 - w / 2), rng.uniform(-1.1, 1.1, 400), np.zeros(400)])
    a = view_positions([(full, np.ones(400))], views, wl)[0]
    b = view_positions([(full, np.ones(400))], views, wl, cut=np.array([[0.0, 1.0]]))[0]
    np.testing.assert_allclose(a, b)


def test_cut_sides_point_towards_the_border_the_box_touches():
    cam_id, cam = next(iter(CAMS.items()))
    d = Detections(xyxy=np.array([[cam.width - 40.0, 100, cam.width - 1.0, 180], [0.0, 100, 30, 180],
                                  [100.0, 100, 140, 180]]), score=np.ones(3), class_id=np.ones(3, dtype=int))
    lifter = Lifter(LiftConfig(), CAMS)
    cut = lifter._cut_dirs(cam_id, d.xyxy)
    g = cam.ground_point(np.array([[cam.width - 40.0, 180.0], [cam.width - 1.0, 180.0]]))
    right = g[1] - g[0]
    assert cut[0] @ right > 0.99 * np.linalg.norm(right)
    assert cut[1] @ right < -0.99 * np.linalg.norm(right)
    np.testing.assert_array_equal(cut[2], [0.0, 0.0])


@pytest.mark.parametrize("across", [False, True])
def test_still_walkers_take_the_principal_axis_on_the_box_side_moving_ones_show(across):
    """AgilityDigit priors: w 0.54 < l 0.80, so the box's long side is its local Y (yaw + pi/2). Moving Digits'
    blobs spread along their long side (or, ``across``, along their short side); a still Digit's blob along
    angle a then gets yaw a - pi/2 (or a), modulo pi; vehicles never take it."""
    from types import SimpleNamespace

    rng = np.random.default_rng(0)

    def blob(angle: float) -> SimpleNamespace:
        r, t = np.sqrt(rng.uniform(0, 1, 300)), rng.uniform(0, 2 * np.pi, 300)
        local = np.c_[0.3 * r * np.cos(t), 0.15 * r * np.sin(t)]
        c, s = np.cos(angle), np.sin(angle)
        return SimpleNamespace(points=np.c_[local @ np.array([[c, s], [-s, c]]), np.full(300, 1.2)])

    lifter = Lifter(LiftConfig(principal_min_samples=5), CAMS)
    digit = 5
    assert lifter.priors.size[digit, 0] < lifter.priors.size[digit, 1]
    yaws = rng.uniform(-np.pi, np.pi, 6)
    for k, y in enumerate(yaws):  # one moving Digit per sample frame; its long side is along y + pi/2
        axis = y + (0.0 if across else np.pi / 2)
        lifter._calibrate_axes(10 * k, np.array([digit]), np.array([True]), [blob(axis)], np.array([y]))
    assert lifter._axes.count[digit] == 6
    got = lifter._axis_yaw(np.array([digit, 1]), [blob(0.4).points, blob(0.4).points])
    want = 0.4 if across else 0.4 - np.pi / 2
    assert abs((got[0] - want + np.pi / 2) % np.pi - np.pi / 2) < np.radians(4)
    assert np.isnan(got[1])  # a forklift: boxes are left to the footprint
    assert np.isnan(Lifter(LiftConfig(principal_yaw_ratio=3.0), CAMS)._axis_yaw(np.array([digit]), [blob(0.4).points]))


@pytest.mark.parametrize("kernels", ["numpy", "auto"])
def test_moving_vehicles_take_the_footprint_yaw_near_their_heading(kernels):
    """A forklift (1.16 x 2.02) driving along heading 0.5 rad, its footprint 12 degrees off that line (the line
    fit through jittering centres is what errs): the yaw becomes the footprint's, on the heading's side; a
    footprint 70 degrees off (a face fitted the wrong way round) leaves the heading, and so do walkers."""
    from types import SimpleNamespace

    def outline(yaw: float) -> SimpleNamespace:
        t = np.linspace(0, 1, 100, endpoint=False)
        w, l = 1.16 / 2, 2.02 / 2
        local = np.concatenate([np.c_[-w + 2 * w * t, np.full(100, -l)], np.c_[np.full(100, w), -l + 2 * l * t],
                                np.c_[w - 2 * w * t, np.full(100, l)], np.c_[np.full(100, -w), l - 2 * l * t]])
        c, s = np.cos(yaw), np.sin(yaw)
        return SimpleNamespace(points=np.c_[local @ np.array([[c, s], [-s, c]]), np.full(400, 1.0)])

    heading = 0.5
    ids, cls = np.array([3, 4, 5]), np.array([1, 1, 0])  # two forklifts, a person

    lifter = Lifter(LiftConfig(moving_footprint_tol=45.0, kernels=kernels), CAMS, _heading_along_x())
    for f in range(31):
        xy = np.repeat([[0.05 * f * np.cos(heading), 0.05 * f * np.sin(heading)]], 3, axis=0)
        yaw = lifter.yaw.update(f, ids, cls, xy)
    assert lifter.yaw.moving(ids).all() and np.allclose(yaw, heading)
    stats = [outline(heading + np.radians(12) + np.pi), outline(heading + np.radians(70)), outline(0.0)]
    lifter._moving_footprint(30, ids, cls, np.ones(3, dtype=bool), stats, yaw)
    assert yaw[0] == pytest.approx(heading + np.radians(12), abs=np.radians(2))  # the heading's side, not + pi
    assert yaw[1] == yaw[2] == pytest.approx(heading)
    assert lifter.stats["moving_footprint_yaw"] == 1


def test_a_moving_vehicle_seen_from_above_takes_its_principal_axis_once_steadier_than_the_heading():
    """A Transporter-like low box whose cloud is its filled top (no L-shape: the footprint fit is undecided)
    drives straight at yaw 0.3 while its line-fit heading swings +-20 deg: after 20 samples show the side and
    10 changes over the lag show the axis steadier, the axis gives the yaw (modulo pi); before that, NaN."""
    from types import SimpleNamespace

    from mtmc3d.lift.footprint import footprint_yaw

    rng = np.random.default_rng(1)
    lifter = Lifter(LiftConfig(), CAMS, _heading_along_x())
    cls = np.array([3])
    w, l = lifter.priors.size[3, :2]
    true = 0.3 + (0.0 if w >= l else np.pi / 2)  # the box's long side along the cloud's long axis

    def top(yaw: float) -> SimpleNamespace:
        local = np.c_[rng.uniform(-max(w, l) / 2, max(w, l) / 2, 500), rng.uniform(-min(w, l) / 2, min(w, l) / 2, 500)]
        c, s = np.cos(yaw), np.sin(yaw)
        return SimpleNamespace(points=np.c_[local @ np.array([[c, s], [-s, c]]), np.full(500, 0.2)])

    assert footprint_yaw(top(0.3).points[:, :2], (w, l)) is None
    got = []
    for f in range(200):
        heading = true + np.radians(20) * np.sin(f / 7.0)
        got.append(lifter._moving_axis(f, np.array([7]), cls, [top(0.3)], np.array([heading]))[0])
    assert np.isnan(got[0]) and np.isfinite(got[-1])
    assert abs((got[-1] - true + np.pi / 2) % np.pi - np.pi / 2) < np.radians(3)
    assert LiftConfig().moving_axis_lag > 0


def _surface_reference(lifter: Lifter, tracks: GlobalTracks, raw: dict, xy: np.ndarray, u: np.ndarray,
                       lim2: float) -> list[tuple[int, float]]:
    """The pairwise surface-depth estimates per track, one track at a time (the loop the Lifter vectorises)."""
    out = []
    for t in range(len(tracks)):
        k = [raw[m] for m in tracks.members(t) if m in raw]
        for i in range(len(k)):
            for j in range(i + 1, len(k)):
                du = u[k[i]] - u[k[j]]
                nn = float(du @ du)
                if nn >= lim2:
                    out.append((int(tracks.class_id[t]), float((xy[k[i]] - xy[k[j]]) @ du) / nn))
    return out


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_learn_surface_counts_every_pair_of_each_tracks_views(seed):
    """_learn_surface counts the estimates of all view pairs of each track (tracks of 1-5 views, views without
    a kept position skipped, rows outside the camera's rows ignored) into the histograms, as the per-track
    loop does."""
    rng = np.random.default_rng(seed)
    cams = sorted(CAMS)
    nrows = {c: 8 for c in cams}
    lifter = Lifter(LiftConfig(surface_min_angle=5.0), CAMS)
    lifter.surface = type(lifter.surface)(6, min_samples=1)
    ref = type(lifter.surface)(6, min_samples=1)
    kept = [(c, r) for c in cams for r in range(nrows[c]) if rng.random() < 0.8]
    xy = rng.uniform(-3, 3, size=(len(kept), 2))
    ang = rng.uniform(-np.pi, np.pi, len(kept))
    u = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    raw = {m: j for j, m in enumerate(kept)}
    lifter._raw_pos = {c: np.full(nrows[c], -1, dtype=np.intp) for c in cams}
    for (c, r), j in raw.items():
        lifter._raw_pos[c][r] = j
    lifter._raw_xy, lifter._raw_u = xy, u
    members, free = [], [(c, r) for c in cams for r in range(nrows[c])]
    rng.shuffle(free)
    while free:
        k = int(rng.integers(1, 6))
        members.append(free[:k] + ([(cams[0], 99)] if rng.random() < 0.1 else []))
        free = free[k:]
    n = len(members)
    tracks = GlobalTracks.from_members(np.arange(n), rng.integers(0, 6, n), rng.normal(size=(n, 2)), np.ones(n),
                                       members, camera_ids=cams)
    lifter._learn_surface(tracks)
    lim2 = (2.0 * np.sin(0.5 * np.radians(5.0))) ** 2
    est = _surface_reference(lifter, tracks, raw, xy, u, lim2)
    assert est
    ref.add(np.array([c for c, _ in est], dtype=np.int64), np.array([e for _, e in est]))
    np.testing.assert_array_equal(lifter.surface.hist, ref.hist)


def test_implausible_many_equals_the_check_per_camera():
    """The plausibility check of all cameras' rows at once flags the rows the per-camera check flags."""
    gt = _gt([_person(0.0, 0.0), _person(1.5, -1.0), _person(-1.2, 1.4)])
    _, tracked, _, _ = _frame(gt)
    rng = np.random.default_rng(2)
    xy = {c: gt.centre[:len(d), :2] + rng.normal(0, 0.8, (len(d), 2)) for c, d in tracked.items()}
    first = next(iter(xy))
    xy[first][0] = np.nan
    for cfg in (LiftConfig(), LiftConfig(observe_box_edges=False)):
        many = Lifter(cfg, CAMS)._implausible_many(tracked, xy)
        one = Lifter(cfg, CAMS)
        for c, d in tracked.items():
            np.testing.assert_array_equal(many[c], one._implausible(c, d, xy[c]))


def _border_cams(shift: float) -> dict:
    """Two cameras 90 degrees apart, each looking ``shift`` m to the left of the origin (an object at the origin
    lies towards their images' right sides)."""
    from mtmc3d.geometry.camera import Camera

    cams = {}
    for name, eye in (("Camera", (-7.0, 1.0, 4.0)), ("Camera_01", (1.0, -7.0, 4.0))):
        e = np.array(eye)
        d = -e[:2] / np.hypot(*e[:2])
        cams[name] = Camera.look_at(name, e, np.r_[-shift * np.array([d[1], -d[0]]), 0.0], width=320, height=240)
    return cams


def _one_object_frame(cams: dict, gt: Boxes3D):
    depth, inst, tracked, members = {}, {}, {}, []
    for cid, cam in cams.items():
        depth[cid], inst[cid] = render(cam, gt)
        xyxy = project_boxes(cam, gt, inst[cid])
        tracked[cid] = Detections(xyxy=xyxy, score=np.full(1, 0.9), class_id=gt.class_id)
        members.append((cid, 0))
    tracks = GlobalTracks.from_members(track_id=np.array([0]), class_id=gt.class_id, xy=gt.centre[:, :2],
                                       score=np.full(1, 0.7), members=[members])
    return tracks, tracked, depth, inst


@pytest.mark.parametrize(("yaw", "shift"), [(0.4, 3.0), (2.0, 4.5), (2.6, 3.0), (2.6, 4.5)])
def test_the_silhouette_scores_each_yaw_at_the_box_fitted_at_that_yaw(yaw, shift):
    """A parked transporter (a low box: its footprint undecided from above) seen by two cameras: each candidate
    yaw of its silhouette is scored at the centre of the box fitted at that yaw (``silhouette_refit``), and the
    yaw comes out within a few degrees on every frame, the same on each; scored at the centre fitted at the
    frame's first yaw it was 5-16 degrees off here."""
    size = ClassPriors.default().size[3]
    gt = Boxes3D(centre=np.array([[0.0, 0.0, size[2] / 2]]), size=size[None], yaw=np.array([yaw]),
                 class_id=np.array([3]))
    cams = _border_cams(shift)
    tracks, tracked, depth, inst = _one_object_frame(cams, gt)
    errors = {}
    for refit in (True, False):
        lifter = Lifter(LiftConfig(segmenter="oracle", silhouette_refit=refit), cams, _box_shaped(3))
        got = [lifter.update(f, tracks, tracked, depth.get, inst.get).yaw[0] for f in range(4)]
        assert lifter.stats["silhouette_yaw"] == 4 and lifter.stats["footprint_yaw"] == 0
        errors[refit] = np.degrees(np.abs(np.angle(np.exp(2j * (np.array(got) - yaw)))) / 2)
        if refit:
            assert len(set(got)) == 1
    assert np.all(errors[True] < 7.0)
    if (yaw, shift) == (0.4, 3.0):
        assert np.all(errors[False] > 12.0)


def test_the_candidate_centres_are_the_boxes_fitted_at_each_yaw(monkeypatch):
    """The silhouette's candidate centres (every object's cluster fitted at every candidate yaw in one pass,
    each view of an object once per candidate) equal the box centres fitted one yaw at a time."""
    from mtmc3d.lift import lifter as lifter_module
    from mtmc3d.lift.boxyaw import SILHOUETTE_STEPS

    monkeypatch.setattr(lifter_module, "SILHOUETTE_POINTS", 10**9)  # no thinning: the whole clusters
    gt = _gt([(0.4, -0.3, 1.43, 0.65, 0.21, 0.3, 3), (-1.2, 0.8, 1.16, 2.02, 2.5, 1.1, 1), _person(1.5, 1.0)])
    tracks, tracked, depth, inst = _frame(gt)
    lifter = Lifter(LiftConfig(segmenter="oracle"), CAMS)
    seen: dict = {}
    real = lifter._extent_rows

    def spy(rows, stats, cls, yaw_rows, views, **kw):
        seen.update(stats=stats, cls=cls, views=views)
        return real(rows, stats, cls, yaw_rows, views, **kw)

    monkeypatch.setattr(lifter, "_extent_rows", spy)
    lifter.update(0, tracks, tracked, depth.get, inst.get)
    stats, cls, views = seen["stats"], seen["cls"], seen["views"]
    n = len(stats)
    fitted = np.array([s is not None for s in stats])
    centre = np.zeros((n, 3))
    per = lifter._centres_per_yaw(fitted, stats, cls, views, centre)
    assert per.shape == (n, SILHOUETTE_STEPS, 2)
    for k in (0, 7, 23):
        theta = np.full(n, k * np.pi / SILHOUETTE_STEPS)
        c, s = centre.copy(), np.zeros((n, 3))
        lifter._extents(0, np.flatnonzero(fitted), stats, cls, theta, views, c, s, count=False)
        np.testing.assert_array_equal(per[fitted, k], c[fitted, :2])
