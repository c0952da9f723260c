"""Views cut by the image border in the box fit: a low rigid object whose near part lies below the image
(``lift.fit_bottom_cut``) and an object that goes on beyond the left or right border (``lift.fit_truncated``)."""

from __future__ import annotations

import numpy as np
import pytest

from mtmc3d.core.types import Boxes3D, Detections, GlobalTracks
from mtmc3d.geometry.camera import Camera
from mtmc3d.lift import LiftConfig, Lifter
from mtmc3d.lift.priors import ClassPriors
from mtmc3d.sim.cuboids import project_boxes, render


def _priors(cls: int, size: tuple[float, float, float]) -> ClassPriors:
    d = ClassPriors.default()
    sz = d.size.copy()
    sz[cls] = size
    return ClassPriors(size=sz, volume=np.prod(sz, axis=1), yaw_offset=d.yaw_offset, heading_axis=d.heading_axis,
                       samples=np.full(6, 100), heading_samples=d.heading_samples, size_std=np.zeros((6, 3)))


def _fit(cam: Camera, gt: Boxes3D, **cfg: object) -> tuple[float, np.ndarray]:
    """(centre error in m, the 2D box) of the lift's box for one camera's view of the single object ``gt``."""
    depth, inst = render(cam, gt)
    xyxy = project_boxes(cam, gt, inst)
    cls = int(gt.class_id[0])
    tracked = {"Camera": Detections(xyxy=xyxy, score=[0.9], class_id=[cls])}
    tracks = GlobalTracks.from_members(track_id=np.array([1]), class_id=np.array([cls]),
                                       xy=gt.centre[:, :2].copy(), score=np.array([0.9]), members=[[("Camera", 0)]])
    config = LiftConfig(segmenter="oracle", yaw_refine=False, default_yaw=float(gt.yaw[0]), xy_centre="surface",
                        rigid_size_cv=0.05, **cfg)
    out = Lifter(config, {"Camera": cam}, _priors(cls, tuple(gt.size[0]))).update(
        0, tracks, tracked, {"Camera": depth}.get, {"Camera": inst}.get)
    return float(np.hypot(*(out.centre[0, :2] - gt.centre[0, :2]))), xyxy[0]


def test_a_low_object_cut_at_the_image_bottom_is_placed_from_its_far_face():
    """A transporter (1.43 x 0.65 x 0.21 m) whose near half lies below the image: its visible points are the
    far part of its top, so the centre is half a side in front of the far face, not beyond the near points."""
    cam = Camera.look_at("Camera", [6.0, 0.0, 4.0], [0.0, 0.0, 0.0], width=480, height=320, hfov_deg=60)
    bottom = cam.ground_point(np.array([[240.0, 319.0]]))[0]  # where the image's bottom row meets the floor
    size = (1.43, 0.65, 0.21)
    gt = Boxes3D(centre=[[bottom[0] - 0.1, bottom[1], size[2] / 2]], size=[size], yaw=[0.0], class_id=[3],
                 track_id=[1])
    plain, box = _fit(cam, gt, fit_bottom_cut=False)
    assert box[3] >= cam.height - 1  # the view is cut at the bottom
    far, _ = _fit(cam, gt, fit_bottom_cut=True)
    assert plain > 0.3  # the near-face rule puts the box behind the object
    assert far < 0.1


def test_a_low_object_whose_near_top_edge_shows_keeps_the_near_face_rule():
    """A NovaCarter (0.71 x 0.45 x 0.43 m) whose wheels are below the image but whose near top edge is inside
    it: its points still mark the near face, so fit_bottom_cut changes nothing."""
    cam = Camera.look_at("Camera", [6.0, 0.0, 4.0], [0.0, 0.0, 0.0], width=480, height=320, hfov_deg=60)
    size = (0.71, 0.45, 0.43)
    # the bottom row meets the floor at x = 3.16 and the top height at x = 3.47; near edges at x = 3.355
    gt = Boxes3D(centre=[[3.0, 0.0, size[2] / 2]], size=[size], yaw=[0.0], class_id=[2], track_id=[1])
    plain, box = _fit(cam, gt, fit_bottom_cut=False)
    assert box[3] >= cam.height - 1
    assert _fit(cam, gt, fit_bottom_cut=True)[0] == pytest.approx(plain)
    assert plain < 0.1


def test_a_tall_object_cut_at_the_image_bottom_keeps_the_near_face_rule():
    """A forklift's visible points above the image's bottom row are its near face: fit_bottom_cut leaves it alone
    (it applies to rigid classes no taller than long)."""
    cam = Camera.look_at("Camera", [6.0, 0.0, 4.0], [0.0, 0.0, 0.0], width=480, height=320, hfov_deg=60)
    bottom = cam.ground_point(np.array([[240.0, 319.0]]))[0]
    size = (1.16, 2.02, 2.56)
    gt = Boxes3D(centre=[[bottom[0] - 0.3, bottom[1], size[2] / 2]], size=[size], yaw=[0.0], class_id=[1],
                 track_id=[1])
    plain, box = _fit(cam, gt, fit_bottom_cut=False)
    assert box[3] >= cam.height - 1
    assert _fit(cam, gt, fit_bottom_cut=True)[0] == pytest.approx(plain)


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_an_object_cut_at_a_side_border_goes_on_beyond_it(side):
    """A forklift that only its near part shows inside the image's right (left) border: with fit_truncated the box
    goes on beyond the border, placed from the visible end opposite the cut."""
    cam = Camera.look_at("Camera", [8.0, 0.0, 4.0], [0.0, 0.0, 0.0], width=480, height=320, hfov_deg=60)
    u = cam.width - 1.0 if side > 0 else 0.0
    edge = cam.ground_point(np.array([[u, 200.0]]))[0]  # a floor point on the cut border
    inward = cam.ground_point(np.array([[240.0, 200.0]]))[0] - edge
    inward /= np.hypot(*inward)
    size = (1.16, 2.02, 2.56)
    # the centre 0.4 m beyond the border: about a third of the 2 m side inside the image
    gt = Boxes3D(centre=[[*(edge - 0.4 * inward), size[2] / 2]], size=[size], yaw=[float(np.arctan2(*inward[::-1]))
                                                                                    + np.pi / 2],
                 class_id=[1], track_id=[1])
    plain, box = _fit(cam, gt, fit_truncated=False)
    assert (box[2] >= cam.width - 1) if side > 0 else (box[0] <= 1)
    cut, _ = _fit(cam, gt, fit_truncated=True)
    assert cut < plain - 0.2
    assert cut < 0.3
