"""Segmenters (depth, oracle, box, perception adapter) and the paper's eroded-union post-processing."""

from __future__ import annotations

import numpy as np
import pytest

from mtmc3d.core.errors import SceneFormatError
from mtmc3d.core.types import Boxes3D
from mtmc3d.geometry.camera import Camera
from mtmc3d.lift.pointcloud import PixelGeometry
from mtmc3d.lift.segment import (
    BoxSegmenter,
    CameraView,
    DepthSegmenter,
    MaskSet,
    OracleSegmenter,
    PerceptionSegmenter,
    clip_rois,
    erode_union,
)
from mtmc3d.sim.cuboids import project_boxes, render

DIAG = np.hypot([0.6, 1.16, 0.71, 1.43, 0.6, 0.54], [0.46, 2.02, 0.45, 0.65, 0.5, 0.8])


def _cam(w: int = 200, h: int = 150) -> Camera:
    return Camera.look_at("Camera", [6.0, 0.0, 3.0], [0.0, 0.0, 0.8], width=w, height=h, hfov_deg=60)


def _scene() -> tuple[Camera, Boxes3D, np.ndarray, np.ndarray, np.ndarray]:
    """A person partly occluding a second one 0.7 m behind (closer than the depth window); a far wall."""
    cam = _cam()
    boxes = Boxes3D(centre=[[1.5, 0.1, 0.9], [0.8, -0.2, 0.9], [-6.0, 0.0, 2.0]],
                    size=[[0.5, 0.4, 1.8], [0.5, 0.4, 1.8], [0.2, 30.0, 4.0]], yaw=[0, 0, 0], class_id=[0, 0, 0])
    depth, inst = render(cam, boxes)
    xyxy = project_boxes(cam, boxes[np.array([0, 1])], np.where(inst == 3, 0, inst))
    return cam, boxes, depth, inst, xyxy


@pytest.mark.parametrize("xyxy, expected", [
    (np.zeros((0, 4)), np.zeros((0, 4))),
    (np.array([[10.2, 20.7, 30.4, 40.5]]), np.array([[10, 21, 30, 40]])),
    (np.array([[-50.0, -5, 10, 10]]), np.array([[0, 0, 10, 10]])),
    (np.array([[300.0, 10, 400, 40]]), np.array([[200, 10, 200, 40]])),  # fully right of the image: empty
    (np.array([[np.nan, 0, 5, 5]]), np.array([[0, 0, 0, 0]])),
])
def test_clip_rois(xyxy, expected):
    np.testing.assert_array_equal(clip_rois(xyxy, 200, 150), expected)


def test_box_segmenter_and_outside():
    cam = _cam()
    view = CameraView(PixelGeometry.build(cam), 0, None)
    m = BoxSegmenter().segment(view, np.array([[10, 10, 20, 15], [250, 0, 300, 10]]), np.array([0, 0]))
    assert m.masks[0].shape == (5, 10) and m.masks[0].all()
    np.testing.assert_array_equal(m.outside, [False, True])
    assert len(BoxSegmenter().segment(view, np.zeros((0, 4)), np.zeros(0, int))) == 0


def test_depth_segmenter_drops_floor_background_and_nearer_occluder():
    cam, _, depth, inst, xyxy = _scene()
    seg = DepthSegmenter(DIAG)
    m = seg.segment(CameraView(PixelGeometry.build(cam), 0, depth), xyxy, np.array([0, 0]))
    for k in range(2):
        r = m.roi[k]
        truth = inst[r[1]:r[3], r[0]:r[2]] == k + 1
        got = m.masks[k]
        assert got.sum() > 0
        precision = (got & truth).sum() / got.sum()
        recall = (got & truth).sum() / truth.sum()
        assert precision > 0.97, (k, precision)
        assert recall > 0.9, (k, recall)
    # no depth: empty masks, same crops
    e = seg.segment(CameraView(PixelGeometry.build(cam), 0, None), xyxy, np.array([0, 0]))
    assert all(x.sum() == 0 for x in e.masks) and np.array_equal(e.roi, m.roi)
    # all-invalid depth in a box: empty mask, no error
    bad = depth.copy()
    r = m.roi[0]
    bad[r[1]:r[3], r[0]:r[2]] = np.nan
    b = seg.segment(CameraView(PixelGeometry.build(cam), 0, bad), xyxy, np.array([0, 0]))
    assert b.masks[0].sum() == 0 and b.masks[1].sum() > 0


@pytest.mark.parametrize("fraction, back", [(None, True), (0.3, False)])
def test_depth_segmenter_mask_of_a_box_whose_occluder_has_no_box(fraction, back):
    """A person 1 m in front covers a quarter of the back person's box and has no box of its own (the
    detector missed it): the default mask is the back person's; the paper preset's (0.3: the nearest peak
    with 30 % of the largest bin) is the occluder's."""
    from mtmc3d.lift.config import LiftConfig

    cam = _cam()
    boxes = Boxes3D(centre=[[1.5, 0.1, 0.9], [0.5, -0.2, 0.9], [-6.0, 0.0, 2.0]],
                    size=[[0.5, 0.4, 1.8], [0.5, 0.4, 1.8], [0.2, 30.0, 4.0]], yaw=[0, 0, 0], class_id=[0, 0, 0])
    depth, inst = render(cam, boxes)
    xyxy = project_boxes(cam, boxes[np.array([1])], np.where(inst == 2, 1, 0))  # the back person's full box
    seg = DepthSegmenter(DIAG, mode_fraction=LiftConfig().mode_fraction if fraction is None else fraction)
    m = seg.segment(CameraView(PixelGeometry.build(cam), 0, depth), xyxy, np.array([0]))
    r = m.roi[0]
    box = inst[r[1]:r[3], r[0]:r[2]]
    assert 0.2 < (box == 1).mean() < 0.35  # the occluder's share of the box
    precision = (m.masks[0] & (box == 2)).sum() / m.masks[0].sum()
    assert (precision > 0.75) if back else (precision < 0.5), precision


def test_oracle_segmenter_takes_dominant_instance(tmp_path):
    from mtmc3d.io.masks import MaskWriter

    cam, _, _, inst, xyxy = _scene()
    geom = PixelGeometry.build(cam)
    seg = OracleSegmenter()
    m = seg.segment(CameraView(geom, 3, None, inst), xyxy, np.array([0, 0]))
    for k in range(2):
        r = m.roi[k]
        np.testing.assert_array_equal(m.masks[k], inst[r[1]:r[3], r[0]:r[2]] == k + 1)
    # from masks/<cam>.h5; a missing frame gives empty masks
    path = tmp_path / "masks" / "Camera.h5"
    with MaskWriter(path) as w:
        w.write(3, inst)
    seg2 = OracleSegmenter({"Camera": path})
    m2 = seg2.segment(CameraView(geom, 3, None), xyxy, np.array([0, 0]))
    for a, b in zip(m.masks, m2.masks, strict=True):
        np.testing.assert_array_equal(a, b)
    m3 = seg2.segment(CameraView(geom, 4, None), xyxy, np.array([0, 0]))
    assert all(x.sum() == 0 for x in m3.masks)
    seg2.close()
    assert OracleSegmenter({"Camera": tmp_path / "nope.h5"}).instance_map("Camera", 0) is None
    with pytest.raises(SceneFormatError, match="instance map has shape"):
        seg.segment(CameraView(geom, 3, None, inst[:10]), xyxy, np.array([0, 0]))


def test_perception_adapter_crops_full_masks():
    cam = _cam(40, 30)

    class Full:
        def segment(self, camera, frame, image, boxes):
            out = np.zeros((len(boxes), 30, 40), bool)
            out[:, 5:10, 5:20] = True
            return out

    m = PerceptionSegmenter(Full()).segment(CameraView(PixelGeometry.build(cam), 0, None),
                                            np.array([[0.0, 0, 10, 10]]), np.array([0]))
    assert m.masks[0].shape == (10, 10) and m.masks[0].sum() == 25


def test_erode_union_keeps_shared_borders_and_erodes_outer_edges():
    roi = np.array([[0, 0, 6, 5], [6, 0, 12, 5], [20, 20, 20, 20]])
    a = np.ones((5, 6), bool)
    b = np.ones((5, 6), bool)
    ms = MaskSet(roi, (a, b, np.zeros((0, 0), bool)))
    out = erode_union(ms, 3)
    # the union 5 x 12 block loses its outer ring only: the border between the two masks stays
    assert out.masks[0][1:4, 1:].all() and not out.masks[0][0].any() and not out.masks[0][:, 0].any()
    assert out.masks[1][1:4, :5].all() and not out.masks[1][:, 5].any()
    assert out.masks[0].sum() == 3 * 5 and out.masks[1].sum() == 3 * 5
    assert erode_union(ms, 1) is ms
    # masks laid end to end (MaskSet.flat) stay so where erosion changes none, and lose it where it does
    buf = np.concatenate([a.ravel(), b.ravel()])
    flat = MaskSet(roi[:2], (buf[:30].reshape(5, 6), buf[30:].reshape(5, 6)), flat=(buf, np.array([0, 30, 60])))
    assert erode_union(flat, 3).flat is None
    coarse = MaskSet(roi[:2], flat.masks, np.array([2, 2]), flat=flat.flat)  # steps > radius: not eroded
    assert erode_union(coarse, 3) is coarse
    empty = MaskSet(np.zeros((0, 4), np.int64), ())
    assert erode_union(empty, 3) is empty
    # the input masks are not modified
    assert a.all() and b.all()


@pytest.mark.parametrize("seed, kernel", [(0, 3), (1, 3), (2, 5), (3, 3)])
def test_erode_union_equals_full_image_erosion(seed, kernel):
    import cv2

    rng = np.random.default_rng(seed)
    H, W = 40, 50
    n = 6
    x0 = rng.integers(-5, W - 3, n)
    y0 = rng.integers(-5, H - 3, n)
    xyxy = np.stack([x0, y0, x0 + rng.integers(3, 20, n), y0 + rng.integers(3, 20, n)], axis=1).astype(float)
    roi = clip_rois(xyxy, W, H)
    crops = tuple(rng.random((int(r[3] - r[1]), int(r[2] - r[0]))) < 0.8 for r in roi)
    ms = MaskSet(roi, crops)
    union = np.zeros((H, W), np.uint8)
    for r, m in zip(roi, crops, strict=True):
        union[r[1]:r[3], r[0]:r[2]] |= m
    ref = cv2.erode(union, np.ones((kernel, kernel), np.uint8)).astype(bool)  # default border: no erosion
    out = erode_union(ms, kernel, (H, W))
    for r, m, o in zip(roi, crops, out.masks, strict=True):
        np.testing.assert_array_equal(o, m & ref[r[1]:r[3], r[0]:r[2]])


@pytest.mark.parametrize("step", [1, 2, 3])
def test_sampled_masks_match_the_full_resolution_ones(step):
    cam, _, depth, inst, xyxy = _scene()
    geom = PixelGeometry.build(cam)
    steps = np.full(len(xyxy), step)
    full_o = OracleSegmenter().segment(CameraView(geom, 0, None, inst), xyxy, np.array([0, 0]))
    samp_o = OracleSegmenter().segment(CameraView(geom, 0, None, inst), xyxy, np.array([0, 0]), steps)
    full_d = DepthSegmenter(DIAG).segment(CameraView(geom, 0, depth), xyxy, np.array([0, 0]))
    samp_d = DepthSegmenter(DIAG).segment(CameraView(geom, 0, depth), xyxy, np.array([0, 0]), steps)
    box = BoxSegmenter().segment(CameraView(geom, 0, None), xyxy, np.array([0, 0]), steps)
    for k in range(len(xyxy)):
        np.testing.assert_array_equal(samp_o.masks[k], full_o.masks[k][::step, ::step])
        agree = (samp_d.masks[k] == full_d.masks[k][::step, ::step]).mean()
        assert agree > 0.98, agree
        assert box.masks[k].shape == full_o.masks[k][::step, ::step].shape and box.masks[k].all()
    assert np.array_equal(samp_d.step, steps)
    # erosion radius in pixels: a 3x3 kernel erodes full-resolution masks, not those sampled with step >= 2;
    # a 5x5 kernel (radius 2 px) erodes one sample at step 2
    e = erode_union(samp_o, 3, (cam.height, cam.width))
    e5 = erode_union(samp_o, 5, (cam.height, cam.width))
    for k in range(len(xyxy)):
        if step == 1:
            assert e.masks[k].sum() < samp_o.masks[k].sum()
        else:
            np.testing.assert_array_equal(e.masks[k], samp_o.masks[k])
        if step == 2:
            assert not (e5.masks[k] & ~samp_o.masks[k]).any() and e5.masks[k].sum() < samp_o.masks[k].sum()
    with pytest.raises(ValueError, match="sampling steps"):
        BoxSegmenter().segment(CameraView(geom, 0, None), xyxy, np.array([0, 0]), np.array([1]))


def test_erode_union_counts_coarse_masks_in_the_union():
    """A full-resolution box next to a box sampled with step 3 (not eroded itself) keeps its shared border:
    the coarse mask is part of the union; the outer borders are eroded."""
    roi = np.array([[10, 10, 40, 40], [40, 10, 70, 40]], dtype=np.int64)
    ms = MaskSet(roi, (np.ones((30, 30), bool), np.ones((10, 10), bool)), np.array([1, 3]))
    out = erode_union(ms, 3, (100, 100))
    a = out.masks[0]
    assert a[1:-1, -1].all()  # shared border with the coarse box: kept
    assert not a[:, 0].any() and not a[0, :].any() and not a[-1, :].any()  # outer borders: eroded
    np.testing.assert_array_equal(out.masks[1], ms.masks[1])
