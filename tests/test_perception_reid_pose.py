"""ONNX ReID (crop normalisation, batching, alignment) and YOLO-pose (decoding, COCO -> CrowdPose, matching)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("onnxruntime")

from mtmc3d.core.errors import ModelError
from mtmc3d.core.types import Detections, class_id
from mtmc3d.perception.config import PerceptionConfig
from mtmc3d.perception.pose import YoloPoseEstimator, coco17_to_crowdpose14, pairwise_iou
from mtmc3d.perception.protocols import LEFT_ANKLE, RIGHT_ANKLE
from mtmc3d.perception.reid import OnnxEmbedder, ReIDCard, crop_batch, crop_rois
from test_perception_onnxmodels import head_model, identity_embedding_model

CARD_CFG = dict(reid_height=8, reid_width=4, reid_mean=(0.5, 0.25, 0.0), reid_std=(0.25, 0.5, 1.0))


def _expected(bgr: tuple[int, int, int], rgb: bool = True) -> np.ndarray:
    """Hand-computed normalised, flattened, L2-normalised input of a constant-colour 8 x 4 crop."""
    px = np.array(bgr[::-1] if rgb else bgr, float) / 255.0
    chan = (px - np.array(CARD_CFG["reid_mean"])) / np.array(CARD_CFG["reid_std"])
    v = np.repeat(chan, 32)
    return v / np.linalg.norm(v)


def _dets(xyxy, classes=None) -> Detections:
    xyxy = np.asarray(xyxy, float).reshape(-1, 4)
    cls = np.zeros(len(xyxy), np.int64) if classes is None else np.asarray(classes)
    return Detections(xyxy=xyxy, score=np.ones(len(xyxy)), class_id=cls)


@pytest.mark.parametrize(("box", "roi"), [
    ([2.3, 1.7, 6.2, 9.1], [2, 1, 7, 10]),
    ([-5, -5, 3, 4], [0, 0, 3, 4]),          # clipped
    ([30, 0, 40, 10], [20, 0, 20, 10]),      # right of the image: empty
    ([0, 0, 20, 30], [0, 0, 20, 30]),
])
def test_crop_rois(box, roi) -> None:
    np.testing.assert_array_equal(crop_rois([box], 20, 30)[0], roi)


def test_crop_rois_empty() -> None:
    assert crop_rois(np.zeros((0, 4)), 20, 30).shape == (0, 4)


def test_crop_normalisation_by_hand() -> None:
    img = np.zeros((20, 10, 3), np.uint8)
    img[:] = (10, 20, 30)
    card = ReIDCard(height=8, width=4, mean=(0.5, 0.25, 0.0), std=(0.25, 0.5, 1.0))
    x, valid = crop_batch(img, [[0, 0, 10, 20], [50, 50, 60, 60]], card)
    assert x.shape == (2, 3, 8, 4) and valid.tolist() == [True, False]
    np.testing.assert_allclose(x[0, :, 0, 0], [(30 / 255 - 0.5) / 0.25, (20 / 255 - 0.25) / 0.5, 10 / 255],
                               rtol=1e-6)
    assert np.all(x[1] == 0)


@pytest.mark.parametrize(("batch", "cfg_batch"), [(None, 2), (None, 32), (1, 32), (4, 32)])
def test_embedder_batches_and_aligns(tmp_path: Path, batch, cfg_batch) -> None:
    colours = [(10, 20, 30), (200, 10, 10), (0, 255, 0), (90, 90, 200), (5, 100, 250)]
    img = np.zeros((20, 50, 3), np.uint8)
    for k, c in enumerate(colours):
        img[:, 10 * k:10 * k + 10] = c
    boxes = [[10 * k + 1, 2, 10 * k + 9, 18] for k in range(5)] + [[-30, 0, -10, 10]]
    emb = OnnxEmbedder(identity_embedding_model(tmp_path / "r.onnx", 8, 4, batch=batch),
                       PerceptionConfig(reid_batch=cfg_batch, **CARD_CFG))
    out = emb.embed("Camera", 0, img, _dets(boxes))
    assert out.shape == (6, 96) and out.dtype == np.float32 and emb.dim == 96
    for k, c in enumerate(colours):
        np.testing.assert_allclose(out[k], _expected(c), atol=1e-6)
    assert np.all(out[5] == 0)                      # box outside the image: no appearance
    assert emb.embed("Camera", 0, img, Detections.empty()).shape == (0, 96)


def test_embedder_bgr_card(tmp_path: Path) -> None:
    img = np.full((20, 10, 3), (10, 20, 30), np.uint8)
    emb = OnnxEmbedder(identity_embedding_model(tmp_path / "r.onnx", 8, 4),
                       PerceptionConfig(reid_rgb=False, **CARD_CFG))
    np.testing.assert_allclose(emb.embed("C", 0, img, _dets([[0, 0, 10, 20]]))[0],
                               _expected((10, 20, 30), rgb=False), atol=1e-6)


def test_embedder_wrong_models(tmp_path: Path) -> None:
    with pytest.raises(ModelError, match=r"ReID model .*gone\.onnx.*file not found"):
        OnnxEmbedder(tmp_path / "gone.onnx")
    p = identity_embedding_model(tmp_path / "r.onnx", 8, 4)
    with pytest.raises(ModelError, match=r"does not match the model card's crop size 256 x 128.*reid_height"):
        OnnxEmbedder(p)
    p = head_model(tmp_path / "h.onnx", np.zeros((6, 3)), input_shape=(None, 3, 8, 4))
    with pytest.raises(ModelError, match=r"expected output \(B, D\) embeddings, got output0"):
        OnnxEmbedder(p, PerceptionConfig(**CARD_CFG))
    with pytest.raises(ModelError, match="needs the video frame"):
        OnnxEmbedder(identity_embedding_model(tmp_path / "s.onnx", 8, 4), PerceptionConfig(**CARD_CFG)).embed(
            "Camera_01", 4, None, _dets([[0, 0, 1, 1]]))


# --------------------------------------------------------------------------------------------------------------
# Pose
# --------------------------------------------------------------------------------------------------------------


def test_coco_to_crowdpose_by_hand() -> None:
    coco = np.array([[(j, 10.0 * j, 0.05 * j) for j in range(17)]])
    cp = coco17_to_crowdpose14(coco)
    assert cp.shape == (1, 14, 3)
    np.testing.assert_allclose(cp[0, LEFT_ANKLE], [15, 150, 0.75])   # COCO 15 = left ankle
    np.testing.assert_allclose(cp[0, RIGHT_ANKLE], [16, 160, 0.8])
    np.testing.assert_allclose(cp[0, 0], [5, 50, 0.25])              # left shoulder
    np.testing.assert_allclose(cp[0, 12], [0, 0, 0])                 # head = nose
    np.testing.assert_allclose(cp[0, 13], [5.5, 55, 0.25])           # neck = shoulder midpoint, weaker conf
    assert coco17_to_crowdpose14(np.zeros((0, 17, 3))).shape == (0, 14, 3)


def test_pairwise_iou() -> None:
    np.testing.assert_allclose(pairwise_iou([[0, 0, 2, 2]], [[1, 0, 3, 2], [5, 5, 6, 6]]), [[1 / 3, 0]])
    assert pairwise_iou(np.zeros((0, 4)), [[0, 0, 1, 1]]).shape == (0, 1)


def _pose_head() -> np.ndarray:
    """(4 + 1 + 51, 3) head: a person (with keypoints), its weaker duplicate, a far person."""
    cols = []
    for cx, cy, w, h, s, base in [(32, 32, 20, 20, 0.9, 30.0), (33, 32, 20, 20, 0.5, 0.0), (8, 20, 4, 4, 0.6, 5.0)]:
        kp = np.array([(base + 0.5 * j, 20 + j, 0.8) for j in range(17)]).ravel()
        cols.append(np.concatenate([[cx, cy, w, h, s], kp]))
    return np.array(cols, np.float32).T


def test_pose_estimator_hand_computed(tmp_path: Path) -> None:
    est = YoloPoseEstimator(head_model(tmp_path / "p.onnx", _pose_head(), names={0: "person"}, kpt_shape=(17, 3)))
    assert est.num_classes == 1 and est.num_kpts == 17
    img = np.zeros((64, 128, 3), np.uint8)       # letterbox r = 0.5, pad_y = 16
    boxes, scores, kp = est.detect_poses(img)
    np.testing.assert_allclose(boxes, [[44, 12, 84, 52], [12, 4, 20, 12]])
    np.testing.assert_allclose(scores, [0.9, 0.6], rtol=1e-6)
    # left ankle = COCO 15: letterbox (30 + 7.5, 35) -> image (75, 38)
    np.testing.assert_allclose(kp[0, LEFT_ANKLE], [75, 38, 0.8], rtol=1e-6)
    dets = _dets([[45, 12, 84, 53], [45, 12, 84, 53], [100, 40, 120, 60]],
                 [class_id("Person"), class_id("Forklift"), class_id("AgilityDigit")])
    out = est.estimate("Camera", 0, img, dets)
    assert out.shape == (3, 14, 3) and out.dtype == np.float32
    np.testing.assert_allclose(out[0], kp[0])
    assert np.all(out[1] == 0) and np.all(out[2] == 0)   # not a pedestrian class; no overlapping pose
    assert est.estimate("Camera", 0, img, Detections.empty()).shape == (0, 14, 3)


def test_pose_wrong_models(tmp_path: Path) -> None:
    detect_only = head_model(tmp_path / "d.onnx", np.zeros((6, 4)), names={0: "person", 1: "car"})
    with pytest.raises(ModelError, match=r"YOLO-pose model .*at least 56 channels.*got output0\(1, 6, 4\)"):
        YoloPoseEstimator(detect_only)
    odd = head_model(tmp_path / "o.onnx", np.zeros((4 + 1 + 21 * 3, 2)), kpt_shape=(21, 3))
    with pytest.raises(ModelError, match="COCO-17 or CrowdPose-14"):
        YoloPoseEstimator(odd)


def test_pose_end_to_end_export(tmp_path: Path) -> None:
    """YOLO26-pose style (1, N, 6 + 51) rows x1, y1, x2, y2, score, class, keypoints (letterbox pixels)."""
    rows = np.zeros((60, 57), np.float32)
    kp = np.array([(30.0 + 0.5 * j, 20.0 + j, 0.8) for j in range(17)]).ravel()
    rows[0] = np.concatenate([[22, 22, 42, 42, 0.9, 0], kp])
    rows[1] = np.concatenate([[23, 22, 43, 42, 0.5, 0], kp])     # duplicate: NMS
    est = YoloPoseEstimator(head_model(tmp_path / "p.onnx", rows, names={0: "person"}, kpt_shape=(17, 3)))
    assert est.end2end
    boxes, scores, k = est.detect_poses(np.zeros((64, 128, 3), np.uint8))   # r = 0.5, pad_y = 16
    np.testing.assert_allclose(scores, [0.9], rtol=1e-6)
    np.testing.assert_allclose(boxes, [[44, 12, 84, 52]])
    np.testing.assert_allclose(k[0, LEFT_ANKLE], [75, 38, 0.8], rtol=1e-6)
