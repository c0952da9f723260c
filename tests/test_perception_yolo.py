"""YOLO detect adapter: letterbox and its inverse, NMS, class map, decoding, batching, wrong models."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("onnxruntime")

from mtmc3d.core.errors import ConfigError, ModelError
from mtmc3d.perception.config import PerceptionConfig
from mtmc3d.perception.yolo import (
    YoloDetector,
    letterbox,
    nms,
    resolve_class_map,
    to_input_tensor,
    xywh_to_xyxy,
)
from mtmc3d.perception.yolo import pairwise_iou_xyxy as yolo_pairwise_iou
from test_perception_onnxmodels import head_model


@pytest.mark.parametrize(("hw", "shape", "ratio", "pad", "resized"), [
    ((100, 200), (64, 64), 0.32, (0, 16), (64, 32)),       # wide: bars top/bottom, 16 each
    ((10, 7), (64, 64), 6.4, (9, 0), (45, 64)),            # 7 * 6.4 = 44.8 -> 45; 19 px split 9 | 10
    ((64, 64), (64, 64), 1.0, (0, 0), (64, 64)),           # no-op
    ((30, 40), (64, 96), 2.1333333333333333, (5, 0), (85, 64)),  # non-square target
])
def test_letterbox_geometry(hw, shape, ratio, pad, resized) -> None:
    img = np.full((*hw, 3), 200, np.uint8)
    out, lb = letterbox(img, shape)
    assert out.shape == (*shape, 3)
    assert lb.ratio == pytest.approx(ratio) and (lb.pad_x, lb.pad_y) == pad
    # the resized image occupies exactly [pad, pad + resized), the rest is grey 114
    inside = np.zeros(shape, bool)
    inside[pad[1]:pad[1] + resized[1], pad[0]:pad[0] + resized[0]] = True
    assert np.all(out[inside] == 200) and np.all(out[~inside] == 114)


def test_letterbox_inverse() -> None:
    img = np.zeros((100, 200, 3), np.uint8)
    _, lb = letterbox(img, (64, 64))
    # letterbox (32, 32) is image (32 / 0.32, (32 - 16) / 0.32) = (100, 50)
    np.testing.assert_allclose(lb.to_image_points([[32.0, 32.0]]), [[100.0, 50.0]])
    np.testing.assert_allclose(lb.to_image_xyxy([[27, 22, 37, 42]]), [[84.375, 18.75, 115.625, 81.25]])
    # boxes running into the padding are clipped to the image
    np.testing.assert_allclose(lb.to_image_xyxy([[-5, 0, 70, 64]]), [[0, 0, 200, 100]])
    assert lb.to_image_xyxy(np.zeros((0, 4))).shape == (0, 4)


def test_input_tensor_is_rgb_unit_range() -> None:
    img = np.zeros((2, 3, 3), np.uint8)
    img[..., 0], img[..., 2] = 255, 51  # B = 255, R = 51
    t = to_input_tensor([img])
    assert t.shape == (1, 3, 2, 3) and t.dtype == np.float32
    np.testing.assert_allclose(t[0, :, 0, 0], [0.2, 0.0, 1.0])  # R, G, B


@pytest.mark.parametrize(("boxes", "scores", "classes", "thr", "keep"), [
    (np.zeros((0, 4)), [], [], 0.5, []),
    ([[0, 0, 10, 10]], [0.5], [0], 0.5, [0]),
    ([[0, 0, 10, 10], [1, 0, 11, 10]], [0.8, 0.9], [0, 0], 0.5, [1]),             # IoU 0.818: keep best
    ([[0, 0, 10, 10], [1, 0, 11, 10]], [0.8, 0.9], [0, 1], 0.5, [1, 0]),          # other class: both
    ([[0, 0, 10, 10], [5, 0, 15, 10]], [0.9, 0.8], [0, 0], 1 / 3, [0, 1]),        # IoU exactly 1/3: kept
    ([[0, 0, 10, 10], [4, 0, 14, 10], [8, 0, 18, 10]], [0.9, 0.8, 0.7], [0, 0, 0], 0.4, [0, 2]),  # chain
    ([[0, 0, 10, 10], [0, 0, 10, 10]], [0.5, 0.5], [0, 0], 0.5, [0]),            # tie: lower index first
])
def test_nms_table(boxes, scores, classes, thr, keep) -> None:
    np.testing.assert_array_equal(nms(boxes, scores, classes, thr), keep)


def test_nms_max_keep() -> None:
    boxes = np.array([[i * 20, 0, i * 20 + 10, 10] for i in range(5)], float)
    np.testing.assert_array_equal(nms(boxes, [0.1, 0.5, 0.3, 0.9, 0.2], None, 0.5, max_keep=2), [3, 1])


def test_class_map() -> None:
    names = {0: "person", 1: "bicycle", 2: "forklift", 3: "Nova_Carter"}
    np.testing.assert_array_equal(resolve_class_map((), names, 4), [0, -1, 1, 2])
    np.testing.assert_array_equal(resolve_class_map(("1=Transporter", "person=Person", "2=5"), names, 4),
                                  [0, 3, 5, -1])
    for bad, msg in [(("7=Person",), "out of range"), (("dog=Person",), "not a class index or a class name"),
                     (("0=Horse",), "not an AIC25 class"), (("0:Person",), "form 'MODEL=AIC'")]:
        with pytest.raises(ConfigError, match=msg):
            resolve_class_map(bad, names, 4)
    with pytest.raises(ConfigError, match="no class names"):
        resolve_class_map((), None, 4)


def _raw_head(anchors: list[tuple[float, float, float, float, float, float]]) -> np.ndarray:
    """(4 + 2, A) head output from per-anchor (cx, cy, w, h, score_person, score_car)."""
    return np.array(anchors, np.float32).T


NAMES = {0: "person", 1: "car"}


def test_detector_hand_computed(tmp_path: Path) -> None:
    raw = _raw_head([(32, 32, 10, 20, 0.9, 0.0),     # kept
                     (33, 32, 10, 20, 0.8, 0.0),     # duplicate of the first: NMS
                     (10, 40, 8, 8, 0.0, 0.95),      # car: not an AIC25 class, dropped
                     (50, 30, 6, 6, 0.1, 0.0)])      # below det_conf
    det = YoloDetector(head_model(tmp_path / "y.onnx", raw, names=NAMES))
    assert det.shape == (64, 64) and det.num_classes == 2
    out = det.detect(0, {"Camera": np.zeros((100, 200, 3), np.uint8)})["Camera"]
    np.testing.assert_allclose(out.xyxy, [[84.375, 18.75, 115.625, 81.25]])
    np.testing.assert_allclose(out.score, [0.9], rtol=1e-6)
    np.testing.assert_array_equal(out.class_id, [0])
    np.testing.assert_array_equal(out.det_index, [0])


def test_detector_explicit_class_map_and_empty(tmp_path: Path) -> None:
    raw = _raw_head([(10, 40, 8, 8, 0.0, 0.95), (32, 32, 10, 20, 0.2, 0.0)])
    cfg = PerceptionConfig(det_class_map=("car=Forklift",))
    det = YoloDetector(head_model(tmp_path / "y.onnx", raw, names=NAMES), cfg)
    out = det.detect_images([np.zeros((64, 64, 3), np.uint8)])[0]
    np.testing.assert_allclose(out.xyxy, [[6, 36, 14, 44]])
    np.testing.assert_array_equal(out.class_id, [1])
    assert det.detect_images([]) == []
    none = YoloDetector(head_model(tmp_path / "z.onnx", raw * np.array([[1], [1], [1], [1], [0], [0]], np.float32),
                                   names=NAMES))
    empty = none.detect(3, {"Camera": np.zeros((64, 64, 3), np.uint8)})["Camera"]
    assert len(empty) == 0 and empty.xyxy.shape == (0, 4)


@pytest.mark.parametrize("batch", [None, 1])
def test_detector_batches_cameras(tmp_path: Path, batch) -> None:
    raw = _raw_head([(32, 32, 10, 20, 0.2, 0.0)])
    gain = np.zeros_like(raw)
    gain[4, 0] = 0.7  # score = 0.2 + 0.7 * mean(image in [0, 1])
    dynamic = head_model(tmp_path / "y.onnx", raw, input_shape=(batch, 3, 64, 64), brightness_gain=gain,
                         names=NAMES)
    det = YoloDetector(dynamic)
    assert det.batch_dynamic is (batch is None)
    images = {"Camera": np.zeros((64, 64, 3), np.uint8), "Camera_01": np.full((64, 64, 3), 255, np.uint8),
              "Camera_02": np.full((64, 64, 3), 51, np.uint8)}
    out = det.detect(5, images)
    assert list(out) == list(images)
    assert len(out["Camera"]) == 0                                   # 0.2 < 0.25
    np.testing.assert_allclose(out["Camera_01"].score, [0.9], rtol=1e-5)
    np.testing.assert_allclose(out["Camera_02"].score, [0.2 + 0.7 * 0.2], rtol=1e-5)


def test_dynamic_input_size_uses_config(tmp_path: Path) -> None:
    raw = _raw_head([(48, 48, 16, 16, 0.9, 0.0)])
    p = head_model(tmp_path / "y.onnx", raw, input_shape=(None, 3, None, None), names=NAMES)
    det = YoloDetector(p, PerceptionConfig(det_input_size=90, det_stride=32))
    assert det.shape == (96, 96)
    out = det.detect_images([np.zeros((48, 96, 3), np.uint8)])[0]  # r = 1, pad_y = 24
    np.testing.assert_allclose(out.xyxy, [[40, 16, 56, 32]])


def test_xywh_to_xyxy() -> None:
    np.testing.assert_allclose(xywh_to_xyxy([[5, 5, 2, 4]]), [[4, 3, 6, 7]])


def test_wrong_models(tmp_path: Path) -> None:
    raw = _raw_head([(32, 32, 10, 20, 0.9, 0.0)])
    with pytest.raises(ModelError, match=r"YOLO detector model .*: file not found"):
        YoloDetector(tmp_path / "missing.onnx")
    # names metadata says 3 classes, head has 2
    p = head_model(tmp_path / "a.onnx", raw, names={0: "person", 1: "car", 2: "dog"})
    with pytest.raises(ModelError, match=r"nc = 3 classes .* 7 channels, got output0\(1, 6, 1\)"):
        YoloDetector(p)
    # an end-to-end export without class names
    p = head_model(tmp_path / "b.onnx", np.zeros((300, 6)))
    with pytest.raises(ModelError, match=r"end-to-end output \(B, N, 6\) needs class names"):
        YoloDetector(p)
    # a grey-scale input
    p = head_model(tmp_path / "c.onnx", raw, input_shape=(1, 1, 64, 64), names=NAMES)
    with pytest.raises(ModelError, match=r"expected input images\(B, 3, H, W\)"):
        YoloDetector(p)
    # a rank-2 output
    p = head_model(tmp_path / "d.onnx", raw, names=NAMES, output_shape=(6, 1))
    with pytest.raises(ModelError):
        YoloDetector(p)


def test_nms_row_by_row_path_equals_matrix_path(monkeypatch) -> None:
    import mtmc3d.perception.yolo as yolo

    rng = np.random.default_rng(1)
    xy = rng.uniform(0, 100, (200, 2))
    boxes = np.concatenate([xy, xy + rng.uniform(5, 30, (200, 2))], axis=1)
    scores, classes = rng.uniform(0, 1, 200), rng.integers(0, 3, 200)
    want = nms(boxes, scores, classes, 0.4)
    monkeypatch.setattr(yolo, "MATRIX_NMS_MAX", 0)
    np.testing.assert_array_equal(nms(boxes, scores, classes, 0.4), want)
    np.testing.assert_array_equal(nms(boxes, scores, classes, 0.4, max_keep=5), want[:5])


def test_end_to_end_output(tmp_path: Path) -> None:
    """YOLOv10 / YOLO26 style (1, N, 6) rows [x1, y1, x2, y2, score, class] in letterbox pixels."""
    rows = np.zeros((8, 6), np.float32)     # rows 4-7: padding
    rows[0] = (27, 22, 37, 42, 0.9, 0)      # person: kept
    rows[1] = (27, 22, 37, 42, 0.8, 2)      # forklift duplicate of a different AIC class: kept
    rows[2] = (5, 20, 9, 30, 0.95, 1)       # car: unmapped, dropped
    rows[3] = (40, 30, 50, 40, 0.1, 0)      # below det_conf
    det = YoloDetector(head_model(tmp_path / "e.onnx", rows, names={0: "person", 1: "car", 2: "forklift"}))
    assert det.end2end and det.num_classes == 3
    out = det.detect(0, {"Camera": np.zeros((100, 200, 3), np.uint8)})["Camera"]
    np.testing.assert_allclose(out.xyxy, [[84.375, 18.75, 115.625, 81.25]] * 2)
    np.testing.assert_array_equal(out.class_id, [0, 1])
    np.testing.assert_allclose(out.score, [0.9, 0.8], rtol=1e-6)


# --------------------------------------------------------------------------------------------------------------
# Properties
# --------------------------------------------------------------------------------------------------------------

from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=60, deadline=None)
@given(h=st.integers(1, 400), w=st.integers(1, 400), th=st.integers(32, 160), tw=st.integers(32, 160),
       pts=st.lists(st.tuples(st.floats(0, 1), st.floats(0, 1)), min_size=1, max_size=5))
def test_letterbox_inverse_property(h, w, th, tw, pts) -> None:
    out, lb = letterbox(np.zeros((h, w, 3), np.uint8), (th, tw))
    assert out.shape == (th, tw, 3)
    xy = np.array(pts) * [w, h]
    forward = xy * lb.ratio + [lb.pad_x, lb.pad_y]          # image -> letterbox
    np.testing.assert_allclose(lb.to_image_points(forward), xy, atol=1e-9)
    assert 0 <= lb.pad_x <= tw and 0 <= lb.pad_y <= th
    # the resized image fits: padding never negative, and one side is (almost) filled
    assert min(tw - 2 * lb.pad_x, th - 2 * lb.pad_y) >= -1


@settings(max_examples=60, deadline=None)
@given(n=st.integers(0, 40), thr=st.floats(0.05, 0.95), seed=st.integers(0, 10_000))
def test_nms_properties(n, thr, seed) -> None:
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0, 60, (n, 2))
    boxes = np.concatenate([xy, xy + rng.uniform(1, 30, (n, 2))], axis=1)
    scores, classes = rng.uniform(0, 1, n), rng.integers(0, 2, n)
    keep = nms(boxes, scores, classes, thr)
    kept = np.zeros(n, bool)
    kept[keep] = True
    iou = yolo_pairwise_iou(boxes, boxes)
    same = classes[:, None] == classes[None, :]
    # no two kept boxes of one class overlap above the threshold
    k = np.flatnonzero(kept)
    assert not np.any(np.triu((iou[np.ix_(k, k)] > thr) & same[np.ix_(k, k)], 1))
    # every dropped box overlaps a kept, higher-ranked box of its class above the threshold
    for i in np.flatnonzero(~kept):
        better = kept & ((scores > scores[i]) | ((scores == scores[i]) & (np.arange(n) < i)))
        assert np.any(better & same[i] & (iou[i] > thr))
    # kept in decreasing score order
    assert np.all(np.diff(scores[keep]) <= 0)
