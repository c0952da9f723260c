"""The silhouette yaw (mtmc3d.lift.boxyaw): a box's yaw from its 2D boxes in several cameras, and its per-class
error learned from ground truth into the priors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mtmc3d.core.types import Boxes3D
from mtmc3d.geometry.boxes import corners_bev
from mtmc3d.geometry.camera import Camera
from mtmc3d.lift.boxyaw import SilhouetteErrors, silhouette_costs, silhouette_yaw
from mtmc3d.lift.priors import ClassPriors

CAMS = [Camera.look_at("a", [0.0, 0.0, 5.0], [6.0, 4.0, 0.0], width=640, height=360),
        Camera.look_at("b", [12.0, 0.0, 5.0], [6.0, 4.0, 0.0], width=640, height=360),
        Camera.look_at("c", [6.0, 10.0, 5.0], [6.0, 4.0, 0.0], width=640, height=360)]


def _box2d(cam: Camera, xy: np.ndarray, size: np.ndarray, yaw: float) -> np.ndarray:
    bev = corners_bev(xy[None], size[None, :2], [yaw])[0]
    pts = np.vstack([np.c_[bev, np.zeros(4)], np.c_[bev, np.full(4, size[2])]])
    uv, _ = cam.project(pts)
    return np.r_[uv.min(axis=0), uv.max(axis=0)]


def _views(xy: np.ndarray, size: np.ndarray, yaw: float, cams: list[Camera]):
    P = np.array([c.P for c in cams])
    wh = np.array([(c.width, c.height) for c in cams], dtype=np.float64)
    boxes = np.array([_box2d(c, xy, size, yaw) for c in cams])
    return np.zeros(len(cams), dtype=np.intp), P, wh, boxes, np.arange(len(cams))


@pytest.mark.parametrize("truth", [0.1, 0.7, 1.3, 2.0, 2.9])
def test_two_cameras_recover_the_yaw_of_an_elongated_box(truth: float) -> None:
    xy, size = np.array([6.0, 4.0]), np.array([1.4, 0.6, 0.3])
    obj, P, wh, boxes, cam = _views(xy, size, truth, CAMS[:2])
    got = silhouette_yaw(xy[None], size[None], obj, P, wh, boxes, cam)
    err = abs(np.angle(np.exp(2j * (got[0] - truth)))) / 2
    assert np.degrees(err) < 3.0


def test_one_camera_or_no_view_is_undecided() -> None:
    xy, size = np.array([6.0, 4.0]), np.array([1.4, 0.6, 0.3])
    obj, P, wh, boxes, cam = _views(xy, size, 0.7, CAMS[:1])
    assert np.isnan(silhouette_yaw(xy[None], size[None], obj, P, wh, boxes, cam)[0])
    # the same camera twice is still one camera
    obj2, P2, wh2, boxes2, _ = _views(xy, size, 0.7, [CAMS[0], CAMS[0]])
    assert np.isnan(silhouette_yaw(xy[None], size[None], obj2, P2, wh2, boxes2, np.zeros(2))[0])
    assert np.isnan(silhouette_yaw(xy[None], size[None], np.zeros(0, dtype=np.intp), P[:0], wh[:0], boxes[:0],
                                   np.zeros(0))[0])


def test_a_square_box_is_undecided_and_objects_do_not_mix() -> None:
    sq, el = np.array([1.0, 1.0, 1.0]), np.array([1.4, 0.6, 0.3])
    xy = np.array([[6.0, 4.0], [4.0, 6.0]])
    o1, P, wh, b1, c1 = _views(xy[0], sq, 0.4, CAMS)
    o2, _, _, b2, c2 = _views(xy[1], el, 1.1, CAMS)
    got = silhouette_yaw(xy, np.stack([sq, el]), np.r_[o1, o2 + 1], np.r_[P, P], np.r_[wh, wh], np.r_[b1, b2],
                         np.r_[c1, c2])
    # a cube's silhouette repeats every quarter turn: no single yaw in [0, pi) fits clearly best
    assert np.isnan(got[0]) or abs(np.angle(np.exp(4j * (got[0] - 0.4)))) / 4 < np.radians(3)
    assert np.degrees(abs(np.angle(np.exp(2j * (got[1] - 1.1)))) / 2) < 3.0


def test_a_centre_per_candidate_yaw_scores_each_candidate_at_its_own_centre() -> None:
    """With (N, steps, 2) centres each candidate yaw is scored at its own centre: the same centre for every
    candidate gives the (N, 2) answer; a centre that is right only with the true yaw picks it even when the
    centre of another candidate, used for all, would pick that one."""
    from mtmc3d.lift.boxyaw import SILHOUETTE_STEPS

    truth, size = 0.7, np.array([1.4, 0.6, 0.3])
    xy = np.array([6.0, 4.0])
    obj, P, wh, boxes, cam = _views(xy, size, truth, CAMS[:2])
    same = np.repeat(xy[None, None], SILHOUETTE_STEPS, axis=1)
    np.testing.assert_array_equal(silhouette_yaw(same, size[None], obj, P, wh, boxes, cam),
                                  silhouette_yaw(xy[None], size[None], obj, P, wh, boxes, cam))
    theta = np.arange(SILHOUETTE_STEPS) * (np.pi / SILHOUETTE_STEPS)
    d = np.abs(np.angle(np.exp(2j * (theta - truth)))) / 2  # each candidate's error, modulo pi
    off = xy + np.c_[0.6 * np.sin(d), 0.6 * np.sin(d)]  # the centre drifts the farther the candidate is off
    per = silhouette_yaw(off[None], size[None], obj, P, wh, boxes, cam)[0]
    assert np.degrees(abs(np.angle(np.exp(2j * (per - truth)))) / 2) < 3.0
    wrong = int(np.argmax(d))  # the centre of the candidate most off, for every candidate
    one = silhouette_yaw(off[wrong][None], size[None], obj, P, wh, boxes, cam)[0]
    assert not abs(np.angle(np.exp(2j * (one - truth)))) / 2 < np.radians(3.0)
    costs = silhouette_costs(off[None], size[None], obj, P, wh, boxes, theta)
    for k in (0, 9, 20):  # column k is the (N, 2) cost at candidate k's centre
        np.testing.assert_allclose(costs[0, k], silhouette_costs(off[k][None], size[None], obj, P, wh, boxes,
                                                                 theta[k:k + 1])[0, 0])


def test_a_previous_yaw_stays_unless_clearly_beaten() -> None:
    """With ``previous`` and ``hysteresis`` the previous yaw stays while the best candidate costs less than
    ``hysteresis`` per view below the candidate nearest it; a clearly better one (the object turned) wins."""
    truth, size = 0.7, np.array([1.4, 0.6, 0.3])
    xy = np.array([6.0, 4.0])
    obj, P, wh, boxes, cam = _views(xy, size, truth, CAMS[:2])
    free = silhouette_yaw(xy[None], size[None], obj, P, wh, boxes, cam)[0]
    # 2 degrees off: its nearest candidate is the best one, kept
    near = silhouette_yaw(xy[None], size[None], obj, P, wh, boxes, cam, previous=[truth + 0.03], hysteresis=0.02)
    assert near[0] == pytest.approx(truth + 0.03) and near[0] != free
    # 9 degrees off: its nearest candidate costs 0.14 per view more than the best (exact boxes)
    far = silhouette_yaw(xy[None], size[None], obj, P, wh, boxes, cam, previous=[truth + 0.15], hysteresis=0.02)
    assert far[0] == free
    held = silhouette_yaw(xy[None], size[None], obj, P, wh, boxes, cam, previous=[truth + 0.15], hysteresis=0.2)
    assert held[0] == pytest.approx(truth + 0.15)  # a hysteresis above that: kept
    for prev, h in (([np.nan], 0.02), ([truth + 0.03], 0.0), (None, 0.02)):
        assert silhouette_yaw(xy[None], size[None], obj, P, wh, boxes, cam, previous=prev, hysteresis=h)[0] == free
    wrapped = silhouette_yaw(xy[None], size[None], obj, P, wh, boxes, cam, previous=[truth + 0.03 - np.pi],
                             hysteresis=0.02)
    assert wrapped[0] == pytest.approx(truth + 0.03)  # modulo pi, in [0, pi)


def test_occlusion_shrinking_a_side_costs_less_than_a_box_too_large() -> None:
    xy, size = np.array([6.0, 4.0]), np.array([1.4, 0.6, 0.3])
    obj, P, wh, boxes, _ = _views(xy, size, 0.7, CAMS[:1])
    h = boxes[0, 3] - boxes[0, 1]
    shrunk, grown = boxes.copy(), boxes.copy()
    shrunk[0, 0] += 0.05 * h  # the left side hidden by an occluder
    grown[0, 0] -= 0.05 * h  # a box larger than the object
    c_true = silhouette_costs(xy[None], size[None], obj, P, wh, boxes, [0.7])[0, 0]
    c_shr = silhouette_costs(xy[None], size[None], obj, P, wh, shrunk, [0.7])[0, 0]
    c_grow = silhouette_costs(xy[None], size[None], obj, P, wh, grown, [0.7])[0, 0]
    assert c_true < 1e-9 < c_shr < c_grow


def test_learned_errors_separate_box_shaped_from_narrow_classes(tmp_path) -> None:
    cams = {c.id: c for c in CAMS}
    sil = SilhouetteErrors(6)
    rng = np.random.default_rng(3)
    for _ in range(20):
        xy = rng.uniform([4.0, 3.0], [8.0, 5.0])
        yaw = float(rng.uniform(0, np.pi))
        box = np.array([1.4, 0.6, 0.3])
        vis = {c.id: (np.array([7]), _box2d(c, xy, box, yaw)[None]) for c in CAMS}
        # class 4: a round body inside its GT box (a cylinder's silhouette does not turn with the yaw)
        ring = np.linspace(0, 2 * np.pi, 24, endpoint=False)
        body = np.c_[xy[0] + 0.25 * np.cos(ring), xy[1] + 0.25 * np.sin(ring)]
        pts = np.vstack([np.c_[body, np.zeros(24)], np.c_[body, np.full(24, 1.7)]])
        narrow = {c.id: (np.array([8]), np.r_[c.project(pts)[0].min(axis=0), c.project(pts)[0].max(axis=0)][None])
                  for c in CAMS}
        both = {k: (np.r_[vis[k][0], narrow[k][0]], np.r_[vis[k][1], narrow[k][1]]) for k in vis}
        boxes = Boxes3D(centre=np.array([[*xy, 0.15], [*xy, 0.85]]), size=np.array([box, [0.8, 0.5, 1.7]]),
                        yaw=np.array([yaw, yaw]), class_id=np.array([3, 4]), track_id=np.array([7, 8]),
                        score=np.ones(2))
        sil.add(boxes, both, cams)
    med = sil.median()
    assert med[3] < 2.0 and med[4] > 10.0 and np.isnan(med[0])
    pri = ClassPriors.default()
    from dataclasses import replace
    pri = replace(pri, box_yaw_error=med)
    path = tmp_path / "p.json"
    pri.save(path)
    back = ClassPriors.load(path)
    np.testing.assert_allclose(back.box_yaw_error, med, equal_nan=True)
    assert "box_yaw_error" not in json.loads(path.read_text())["classes"]["Person"]
