"""The paper's 6-step IoA box fusion and the motion-based yaw refinement."""

from __future__ import annotations

import numpy as np
import pytest

from mtmc3d.core.types import Boxes3D
from mtmc3d.geometry.boxes import ioa_3d
from mtmc3d.lift.fusion import fuse_boxes
from mtmc3d.lift.priors import ClassPriors
from mtmc3d.lift.yaw import YawRefiner


def _boxes(rows: list[tuple]) -> Boxes3D:
    """rows: (x, y, w, l, h, yaw, class, score, id)."""
    a = np.array(rows, dtype=float).reshape(-1, 9)
    return Boxes3D(centre=np.stack([a[:, 0], a[:, 1], a[:, 4] / 2], axis=1), size=a[:, 2:5], yaw=a[:, 5],
                   class_id=a[:, 6].astype(int), score=a[:, 7], track_id=a[:, 8].astype(int))


# ---------------------------------------------------------------------------------------------- fusion
def test_fusion_empty_and_single():
    assert len(fuse_boxes(Boxes3D.empty())) == 0
    one = _boxes([(0, 0, 1, 1, 1, 0, 0, 0.5, 4)])
    assert fuse_boxes(one) is one


def test_two_boxes_of_one_object_fuse_volume_weighted_min_id():
    # A: 1x1x2 (vol 2) at x=0, id 9, class 1; B: 0.5x1x2 (vol 1) at x=0.25, id 4, class 0 -> fully inside A
    b = _boxes([(0.0, 0, 1, 1, 2, 0.1, 1, 0.9, 9), (0.25, 0, 0.5, 1, 2, 0.3, 0, 0.4, 4)])
    out = fuse_boxes(b, 0.1, ioa_3d)
    assert len(out) == 1
    np.testing.assert_allclose(out.centre[0], [(2 * 0 + 1 * 0.25) / 3, 0, 1])
    np.testing.assert_allclose(out.size[0], [(2 * 1 + 0.5) / 3, 1, 2])
    assert out.track_id[0] == 4 and out.class_id[0] == 0 and out.score[0] == 0.4 and out.yaw[0] == 0.3


def test_neighbouring_objects_do_not_fuse():
    # two people 0.7 m apart: no overlap; a person touching a forklift by a sliver (IoA < 0.1)
    b = _boxes([(0, 0, 0.6, 0.5, 1.8, 0, 0, 0.9, 1), (0.7, 0, 0.6, 0.5, 1.8, 0, 0, 0.8, 2),
                (3.0, 0, 1.2, 2.0, 2.5, 0, 1, 0.8, 3), (3.85, 0, 0.6, 0.5, 1.8, 0, 0, 0.7, 4)])
    m = ioa_3d(b, b)
    assert m[2, 3] == pytest.approx(0.05 / 0.6)  # overlap 0.05 m of a 0.6 m wide box
    out = fuse_boxes(b, 0.1)
    assert sorted(out.track_id.tolist()) == [1, 2, 3, 4]


def test_fusion_groups_against_the_seed_box_in_volume_order():
    # big seed S overlaps A (IoA 1) but not C; C overlaps A only. Paper: C compared with the seed, so C stays.
    b = _boxes([(0, 0, 2, 1, 1, 0, 0, 1, 10),      # S, vol 2
                (1.1, 0, 0.8, 1, 1, 0, 0, 1, 11),  # A, vol 0.8, inside S by 0.7/0.8 of its width
                (1.8, 0, 0.6, 1, 1, 0, 0, 1, 12)])  # C, vol 0.6, overlaps A by 0.2 m, S by 0 m
    out = fuse_boxes(b, 0.1)
    assert sorted(out.track_id.tolist()) == [10, 12]
    assert out.track_id[0] == 10  # largest seed first


def test_fusion_threshold_is_strict_and_rotation_aware():
    # IoA exactly 0.5 at threshold 0.5 -> not fused (paper: greater than thr)
    b = _boxes([(0, 0, 1, 1, 1, 0, 0, 1, 1), (0.5, 0, 1, 1, 1, 0, 0, 1, 2)])
    assert len(fuse_boxes(b, 0.5)) == 2
    assert len(fuse_boxes(b, 0.49)) == 1
    # two parallel long boxes 1 m apart do not touch; turned 90 degrees one crosses the other (IoA 0.125)
    r = _boxes([(0, 0, 4, 0.5, 1, 0, 0, 1, 1), (0, 1.0, 4, 0.5, 1, 0, 0, 1, 2)])
    assert len(fuse_boxes(r, 0.1)) == 2
    r2 = r.with_(yaw=np.array([0.0, np.pi / 2]))
    assert len(fuse_boxes(r2, 0.1)) == 1


def test_fusion_is_deterministic_and_does_not_mutate():
    rng = np.random.default_rng(0)
    n = 12
    b = _boxes([(x, y, 0.8, 0.6, 1.5, a, 0, s, i) for x, y, a, s, i in
                zip(rng.uniform(0, 3, n), rng.uniform(0, 3, n), rng.uniform(-3, 3, n), rng.uniform(0, 1, n),
                    rng.permutation(n), strict=True)])
    before = b.centre.copy()
    o1, o2 = fuse_boxes(b), fuse_boxes(b)
    np.testing.assert_array_equal(b.centre, before)
    np.testing.assert_array_equal(o1.centre, o2.centre)
    np.testing.assert_array_equal(o1.track_id, o2.track_id)
    assert len(set(o1.track_id.tolist())) == len(o1)


def test_same_class_fusion_keeps_a_person_beside_a_forklift():
    # a person standing inside a (bloated) forklift box: the paper's fusion swallows the person; with
    # same_class only boxes of one class fuse, so two forklift boxes of one object still merge
    b = _boxes([(0.0, 0, 1.2, 2.0, 2.5, 0, 1, 0.9, 3), (0.3, 0.4, 0.6, 0.5, 1.8, 0, 0, 0.8, 7),
                (0.2, 0.1, 1.2, 2.0, 2.5, 0, 1, 0.7, 5)])
    assert sorted(fuse_boxes(b, 0.1).track_id.tolist()) == [3]
    out = fuse_boxes(b, 0.1, same_class=True)
    assert sorted(out.track_id.tolist()) == [3, 7]
    assert out.class_id[out.track_id == 7][0] == 0


def test_pairs_known_apart_never_fuse():
    # two people standing 0.25 m apart overlap in 3D; one camera saw both (two detections): they stay two boxes,
    # while a third box overlapping the first, of a track no camera saw beside it, still fuses
    b = _boxes([(0.0, 0.0, 0.57, 0.47, 1.8, 0, 0, 0.9, 2), (0.2, 0.15, 0.57, 0.47, 1.8, 0, 0, 0.8, 5),
                (0.05, -0.05, 0.57, 0.47, 1.8, 0, 0, 0.7, 9)])
    assert sorted(fuse_boxes(b, 0.1, same_class=True).track_id.tolist()) == [2]
    apart = np.zeros((3, 3), dtype=bool)
    apart[0, 1] = apart[1, 0] = True
    out = fuse_boxes(b, 0.1, same_class=True, apart=apart)
    assert sorted(out.track_id.tolist()) == [2, 5]
    np.testing.assert_allclose(out.centre[out.track_id == 5][0], b.centre[1])
    # the matrix is in the order of the input boxes, whatever order fusion sorts them in
    flip = [2, 1, 0]
    out2 = fuse_boxes(b[np.array(flip)], 0.1, same_class=True, apart=apart[np.ix_(flip, flip)])
    assert sorted(out2.track_id.tolist()) == [2, 5]


def test_lifter_keeps_apart_the_tracks_holding_two_detections_of_one_camera():
    from mtmc3d.lift.lifter import _Members, _share_a_camera

    m = _Members(obj=np.array([0, 0, 1, 2, 2]), cam=np.array([0, 1, 0, 1, 2]), row=np.array([0, 3, 1, 3, 0]),
                 cameras=("a", "b", "c"))
    got = _share_a_camera(m, 3)
    # 0 and 1: rows 0 and 1 of camera a -> apart; 0 and 2 share row 3 of camera b -> one detection, not apart;
    # 1 and 2 have no camera in common
    assert got.tolist() == [[False, True, False], [True, False, False], [False, False, False]]


# ---------------------------------------------------------------------------------------------- yaw
def _refiner(offset: float = 0.0) -> YawRefiner:
    p = ClassPriors.default()
    off = np.zeros_like(p.yaw_offset)  # heading along local X for every class but the forklift
    off[1] = offset
    p = ClassPriors(size=p.size, volume=p.volume, yaw_offset=off, heading_axis=p.heading_axis,
                    samples=p.samples, heading_samples=p.heading_samples)
    return YawRefiner(p, interval=10, min_displacement=0.15, default_yaw=0.0)


def test_yaw_follows_a_turning_path_and_holds_when_stopped():
    ref = _refiner()
    # 1 m/s at 30 fps along +x for 60 frames, then a quarter circle of radius 2 m, then standing still
    xs, ys = [], []
    for f in range(60):
        xs.append(f / 30), ys.append(0.0)
    for k in range(1, 95):
        a = -np.pi / 2 + (np.pi / 2) * k / 94
        xs.append(2.0 + 2 * np.cos(a)), ys.append(2.0 + 2 * np.sin(a))
    stop = len(xs)
    for _ in range(60):
        xs.append(xs[-1] + 0.001), ys.append(ys[-1])
    yaws = np.array([ref.update(f, [7], [0], [[x, y]])[0] for f, (x, y) in enumerate(zip(xs, ys, strict=True))])
    assert np.all(yaws[:10] == 0.0)  # default until the first interval
    assert yaws[30] == pytest.approx(0.0, abs=1e-9)
    assert abs(yaws[100]) > 0.2  # turning
    assert yaws[stop - 1] == pytest.approx(np.pi / 2, abs=0.15)
    assert np.all(yaws[stop:] == yaws[stop + 9])  # held while (almost) still
    # updated only at the 10-frame samples
    assert np.all(np.diff(yaws[61:69]) == 0)


def test_yaw_uses_class_offset_and_per_track_state():
    ref = _refiner(offset=-np.pi / 2)
    for f in range(0, 21):
        y = ref.update(f, [1, 2], [1, 0], [[0.05 * f, 0.0], [0.0, 0.05 * f]])
    assert y[0] == pytest.approx(-np.pi / 2)  # forklift moving along +x, heading along local Y
    assert y[1] == pytest.approx(np.pi / 2)  # person moving along +y
    assert ref.has_heading([1, 2, 99]).tolist() == [True, True, False]
    assert ref.has_heading([]).shape == (0,)
    assert ref.update(21, [], [], np.zeros((0, 2))).shape == (0,)


def test_yaw_ignores_nan_and_forgets_stale_tracks():
    ref = YawRefiner(ClassPriors.default(), forget_frames=5)
    ref.update(0, [1], [0], [[0, 0]])
    out = ref.update(10, [1], [0], [[np.nan, 0]])
    assert out[0] == 0.0
    ref.update(30, [2], [0], [[0, 0]])
    assert len(ref) == 1


def _jittery_straight_path(seed: int, n: int = 150, speed: float = 0.6, noise: float = 0.15) -> np.ndarray:
    """(n, 2) positions of an object driving along +x at ``speed`` m/s (30 fps), each with Gaussian jitter."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 30.0
    return np.column_stack([speed * t, np.zeros(n)]) + rng.normal(0.0, noise, (n, 2))


def test_line_fit_heading_is_steady_on_jittery_centres_where_two_points_swing():
    p = _refiner().priors  # heading offset 0 for class 0
    errs = {}
    for window in (0, 30):
        e = []
        for seed in range(5):
            ref = YawRefiner(p, interval=10, min_displacement=0.15, window=window, min_z=6.0)
            xy = _jittery_straight_path(seed)
            yaws = np.array([ref.update(f, [1], [0], [xy[f]])[0] for f in range(len(xy))])
            had = ref.has_heading([1])[0]
            assert had
            e.append(np.abs(np.angle(np.exp(1j * (yaws[60:] - 0.0)))))  # heading along +x, offset 0
        errs[window] = np.concatenate(e)
    assert np.percentile(errs[0], 90) > np.radians(30)  # the paper's two-point heading swings
    assert np.percentile(errs[30], 90) < np.radians(20)  # heading standard error ~9 deg here
    assert np.percentile(errs[30], 90) < 0.5 * np.percentile(errs[0], 90)


def test_line_fit_does_not_invent_a_heading_for_a_still_jittery_object():
    ref = YawRefiner(ClassPriors.default(), interval=10, min_displacement=0.15, window=30, min_z=6.0)
    rng = np.random.default_rng(3)
    for f in range(300):
        ref.update(f, [4], [0], [rng.normal(0.0, 0.1, 2)])
    assert not ref.has_heading([4])[0] and not ref.moving([4])[0]
    two = YawRefiner(ClassPriors.default(), interval=10, min_displacement=0.15)
    rng = np.random.default_rng(3)
    for f in range(300):
        two.update(f, [4], [0], [rng.normal(0.0, 0.1, 2)])
    assert two.has_heading([4])[0]  # the two-point rule reads the jitter as motion


def test_line_fit_refits_between_samples_follow_a_turn_sooner_and_moving_keeps_the_sample_clock():
    p = _refiner().priors
    # along +x at 0.6 m/s, then turning left at 1.5 deg per frame
    xy, h = [np.zeros(2)], 0.0
    for f in range(1, 150):
        h = 0.0 if f < 60 else h + np.radians(1.5)
        xy.append(xy[-1] + 0.02 * np.array([np.cos(h), np.sin(h)]))
    heading = np.array([0.0 if f < 60 else np.radians(1.5) * (f - 59) for f in range(150)])
    lag = {}
    for refit in (0, 2):
        ref = YawRefiner(p, interval=10, min_displacement=0.15, window=30, min_z=6.0, refit=refit)
        yaws, moving = [], []
        for f in range(150):
            yaws.append(ref.update(f, [1], [0], [xy[f]])[0])
            moving.append(ref.moving([1])[0])
        err = np.abs(np.angle(np.exp(1j * (np.array(yaws) - heading))))[80:]
        lag[refit] = float(err.mean())
        changes = np.flatnonzero(np.diff(np.array(moving, dtype=int)) != 0) + 1
        assert np.all(changes % 10 == 0)  # moving or not is decided at the 10-frame samples only
        if refit:
            assert np.count_nonzero(np.diff(yaws[80:])) > 20  # refitted between the samples
    assert lag[2] < 0.8 * lag[0]


def test_refit_every_sample_is_the_default():
    p = _refiner().priors
    xy = _jittery_straight_path(1)
    a = YawRefiner(p, interval=10, min_displacement=0.15, window=30, min_z=6.0)
    b = YawRefiner(p, interval=10, min_displacement=0.15, window=30, min_z=6.0, refit=10)
    ya = [a.update(f, [1], [0], [xy[f]])[0] for f in range(len(xy))]
    yb = [b.update(f, [1], [0], [xy[f]])[0] for f in range(len(xy))]
    assert ya == yb


def test_second_series_gives_the_heading_where_the_first_jumps_between_two_parts():
    """A cloud centre that alternates between two parts of a truncated view (0.8 m apart) fails the line fit's
    significance test although the object drives along -x; a steady second series (the fitted box centres)
    gives its heading. Without a second series the heading stays unknown."""
    p = _refiner().priors
    rng = np.random.default_rng(5)
    n = 90
    truth = np.column_stack([21.5 - 0.6 * np.arange(n) / 30.0, np.full(n, 19.0)])
    jump = np.where(rng.random(n) < 0.5, 0.0, 1.0)[:, None] * np.array([-0.8, 0.25])
    cloud = truth + jump
    fitted = truth + rng.normal(0.0, 0.03, (n, 2))
    one = YawRefiner(p, interval=10, min_displacement=0.15, window=30, min_z=6.0, refit=2)
    two = YawRefiner(p, interval=10, min_displacement=0.15, window=30, min_z=6.0, refit=2)
    for f in range(n):
        one.update(f, [3], [0], [cloud[f]])
        two.update(f, [3], [0], [cloud[f]])
        two.add_second(f, [3], [fitted[f]])
    assert not one.has_heading([3])[0]
    assert two.has_heading([3])[0] and two.moving([3])[0]
    assert abs(np.angle(np.exp(1j * (two.current([3], [0])[0] - np.pi)))) < np.radians(5)


def test_second_series_does_not_make_a_still_object_move():
    """The fitted centres drift with the yaw they were fitted at: where the first series did not move, a
    drifting second series gives no heading."""
    p = _refiner().priors
    rng = np.random.default_rng(6)
    ref = YawRefiner(p, interval=10, min_displacement=0.15, window=30, min_z=6.0, refit=2)
    for f in range(120):
        ref.update(f, [8], [0], [rng.normal(0.0, 0.01, 2)])
        ref.add_second(f, [8], [[0.01 * f, 0.0]])  # 0.3 m/s of drift, perfectly smooth
    assert not ref.has_heading([8])[0] and not ref.moving([8])[0]


def test_second_series_is_ignored_by_the_two_point_heading_and_the_more_significant_line_wins():
    p = _refiner().priors
    two_point = YawRefiner(p, interval=10, min_displacement=0.15)
    two_point.add_second(0, [1], [[0.0, 0.0]])  # no track yet, and no line fit: nothing kept
    assert len(two_point) == 0
    ref = YawRefiner(p, interval=10, min_displacement=0.15, window=30, min_z=6.0)
    for f in range(60):  # both series significant: the first along +x (exact), the second along +y (noisy)
        ref.update(f, [2], [0], [[0.02 * f, 0.0]])
        ref.add_second(f, [2], [[0.0, 0.02 * f + 0.01 * (-1) ** f]])
    assert ref.current([2], [0])[0] == pytest.approx(0.0, abs=1e-9)


def test_the_more_significant_of_two_significant_lines_gives_the_heading():
    """Both series pass the test; the second's line is the steadier (larger |v| / s_v): its heading is taken.
    With the first steadier, the first's."""
    p = _refiner().priors
    rng = np.random.default_rng(7)
    f = np.arange(60)
    along = np.column_stack([0.02 * f, np.zeros(60)])  # +x at 0.6 m/s
    noisy = along + rng.normal(0.0, 0.02, (60, 2))
    tilted = np.column_stack([0.02 * f, 0.004 * f]) + rng.normal(0.0, 0.002, (60, 2))  # 11 deg off, steadier
    got = {}
    for name, (first, second) in {"second steadier": (noisy, tilted), "first steadier": (tilted, noisy)}.items():
        ref = YawRefiner(p, interval=10, min_displacement=0.15, window=30, min_z=6.0)
        for k in range(60):
            ref.update(k, [2], [0], [first[k]])
            ref.add_second(k, [2], [second[k]])
        got[name] = ref.current([2], [0])[0]
    assert got["second steadier"] == pytest.approx(np.arctan2(0.004, 0.02), abs=np.radians(2))
    assert got["first steadier"] == pytest.approx(np.arctan2(0.004, 0.02), abs=np.radians(2))
    one = YawRefiner(p, interval=10, min_displacement=0.15, window=30, min_z=6.0)
    for k in range(60):
        one.update(k, [2], [0], [noisy[k]])
    assert abs(one.current([2], [0])[0]) < np.radians(5)  # the noisy series alone: along +x


def test_the_second_series_keeps_only_the_window_while_the_track_is_not_fitted():
    """A track fitted (second series fed) while driving along +y, then only updated along +x: the old fitted
    centres leave the window and do not hold the heading at +y."""
    p = _refiner().priors
    ref = YawRefiner(p, interval=10, min_displacement=0.15, window=30, min_z=6.0)
    for k in range(30):
        ref.update(k, [5], [0], [[0.0, 0.02 * k]])
        ref.add_second(k, [5], [[0.0, 0.02 * k]])
    assert ref.current([5], [0])[0] == pytest.approx(np.pi / 2, abs=1e-6)
    for k in range(30, 120):
        ref.update(k, [5], [0], [[0.02 * (k - 30), 0.6 + 0.001 * np.sin(k)]])
    assert abs(ref.current([5], [0])[0]) < np.radians(5)
    assert not ref._tracks[5].second


def test_curvature_heading_follows_a_turn_without_the_lines_lag_and_keeps_straight_paths():
    """``lift.yaw_curvature``: on a turning path the heading of a quadratic's velocity at the newest position
    lags less than the line's (the heading of the window's middle); on a jittery straight path the bend is not
    significant and the line's heading stays, bit for bit."""
    p = _refiner().priors
    xy, h = [np.zeros(2)], 0.0
    for f in range(1, 150):  # along +x at 0.6 m/s, then turning left at 1.5 deg per frame
        h = 0.0 if f < 60 else h + np.radians(1.5)
        xy.append(xy[-1] + 0.02 * np.array([np.cos(h), np.sin(h)]))
    heading = np.array([0.0 if f < 60 else np.radians(1.5) * (f - 59) for f in range(150)])
    lag = {}
    for curv in (False, True):
        ref = YawRefiner(p, interval=10, min_displacement=0.15, window=30, min_z=6.0, refit=2, curvature=curv)
        yaws = np.array([ref.update(f, [1], [0], [xy[f]])[0] for f in range(150)])
        lag[curv] = float(np.abs(np.angle(np.exp(1j * (yaws - heading))))[80:].mean())
    assert lag[True] < 0.3 * lag[False]
    for seed in range(3):
        straight = _jittery_straight_path(seed)
        a = YawRefiner(p, interval=10, min_displacement=0.15, window=30, min_z=6.0, refit=2)
        b = YawRefiner(p, interval=10, min_displacement=0.15, window=30, min_z=6.0, refit=2, curvature=True)
        ya = np.array([a.update(f, [1], [0], [straight[f]])[0] for f in range(len(straight))])
        yb = np.array([b.update(f, [1], [0], [straight[f]])[0] for f in range(len(straight))])
        assert np.mean(ya == yb) > 0.9
