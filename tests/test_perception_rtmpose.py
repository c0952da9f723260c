"""RTMPose adapter on a tiny ONNX graph with RTMPose's signature: input (B, 3, H, W) -> simcc_x, simcc_y.

The graph's SimCC logits are the crop's column / row mean intensity, each bin repeated twice (split ratio
2): the arg-max is the brightest column and row of the crop, so the decoded keypoint must land on a bright
cross drawn in the image; this checks the crop, the affine warp, the decoding and the inverse map together.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("onnxruntime")
onnx = pytest.importorskip("onnx")

from onnx import helper  # noqa: E402

from mtmc3d.core.errors import ModelError  # noqa: E402
from mtmc3d.core.types import Detections  # noqa: E402
from mtmc3d.perception.config import PerceptionConfig  # noqa: E402
from mtmc3d.perception.rtmpose import RTMPoseEstimator, box_centre_scale, crop_matrices, decode_simcc  # noqa: E402
from test_perception_onnxmodels import F, _const, _save  # noqa: E402

H, W = 64, 48  # model input (a small RTMPose: 256 x 192 in the released models)


def simcc_model(path: Path, k: int = 17, batch: int | str = "B", outputs: int = 2) -> Path:
    def profile(axes: list[int], n: int, name: str) -> list:
        return [
            helper.make_node("ReduceMean", ["input"], [f"{name}_m"], axes=axes, keepdims=0),  # (B, n)
            helper.make_node("Reshape", [f"{name}_m", "s3"], [f"{name}_u"]),  # (B, n, 1)
            helper.make_node("Concat", [f"{name}_u", f"{name}_u"], [f"{name}_c"], axis=2),  # (B, n, 2)
            helper.make_node("Reshape", [f"{name}_c", "s1"], [f"{name}_r"]),  # (B, 1, 2n)
            helper.make_node("Tile", [f"{name}_r", "reps"], [name]),  # (B, K, 2n)
        ]

    nodes = [_const("s3", np.array([0, -1, 1], np.int64)), _const("s1", np.array([0, 1, -1], np.int64)),
             _const("reps", np.array([1, k, 1], np.int64)),
             *profile([1, 2], W, "simcc_x"), *profile([1, 3], H, "simcc_y")]
    outs = [helper.make_tensor_value_info("simcc_x", F, [batch, k, 2 * W]),
            helper.make_tensor_value_info("simcc_y", F, [batch, k, 2 * H])][:outputs]
    graph = helper.make_graph(nodes, "rtmpose", [helper.make_tensor_value_info("input", F, [batch, 3, H, W])], outs)
    return _save(graph, path)


def cross_image(x: int, y: int) -> np.ndarray:
    img = np.zeros((240, 320, 3), np.uint8)
    img[:, x] = 255
    img[y, :] = 255
    return img


@pytest.mark.parametrize("k, batch", [(17, "B"), (14, 1)])
def test_keypoint_lands_on_the_cross(tmp_path: Path, k: int, batch):
    est = RTMPoseEstimator(simcc_model(tmp_path / "m.onnx", k, batch), PerceptionConfig())
    assert est.size == (H, W) and est.split == 2.0
    crosses = [(121, 81), (60, 150), (250, 40)]
    boxes = np.array([[100, 40, 160, 160], [30, 100, 90, 200], [230, 10, 270, 90]], np.float64)
    for (x, y), box in zip(crosses, boxes, strict=True):
        # one box per image, then all three boxes on each image in one call (batched, chunked for batch = 1)
        kp = est.keypoints(cross_image(x, y), box[None])
        assert kp.shape == (1, 14, 3)
        _, scale = box_centre_scale(box[None], W / H, est.card.padding)
        px = float(scale[0, 0]) / W  # one input pixel in image pixels
        np.testing.assert_allclose(kp[0, :, 0], x, atol=px)
        np.testing.assert_allclose(kp[0, :, 1], y, atol=px)
        assert ((kp[0, :, 2] >= 0) & (kp[0, :, 2] <= 1)).all()  # logits are normalised intensities, clipped
    kp = est.keypoints(cross_image(121, 81), boxes)
    np.testing.assert_allclose(kp[0, :, :2], [[121, 81]] * 14, atol=1.0)
    dets = Detections(xyxy=boxes, score=np.ones(3), class_id=np.array([0, 1, 5]))
    out = est.estimate("Camera", 0, cross_image(121, 81), dets)
    assert out.shape == (3, 14, 3) and (out[1] == 0).all() and (out[0, :, 2] > 0.5).all()
    with pytest.raises(ModelError, match="needs the video frame"):
        est.estimate("Camera", 3, None, dets)


def test_geometry_helpers_by_hand():
    c, s = box_centre_scale([[0, 0, 40, 40]], 0.75, 1.25)  # 50 x 50 padded, widened? no: heightened
    np.testing.assert_allclose(c, [[20, 20]])
    np.testing.assert_allclose(s, [[50, 50 / 0.75]])
    m = crop_matrices(c, s, (H, W))[0]
    np.testing.assert_allclose(m @ [20, 20, 1], [W / 2, H / 2])  # centre -> input centre
    np.testing.assert_allclose(m @ [20 + 25, 20 + 25 / 0.75, 1], [W, H])  # crop corner -> input corner
    sx = np.zeros((1, 2, 8))
    sy = np.zeros((1, 2, 6))
    sx[0, 0, 5], sx[0, 1, 2], sy[0, 0, 3], sy[0, 1, 1] = 0.9, 0.4, 0.7, 0.8
    loc, conf = decode_simcc(sx, sy, 2.0)
    np.testing.assert_allclose(loc[0], [[2.5, 1.5], [1.0, 0.5]])
    np.testing.assert_allclose(conf[0], [0.7, 0.4])


def test_wrong_signature_names_the_model(tmp_path: Path):
    with pytest.raises(ModelError, match=r"RTMPose model .*expected 2 output\(s\) simcc_x"):
        RTMPoseEstimator(simcc_model(tmp_path / "one.onnx", outputs=1))
    with pytest.raises(ModelError, match="5 keypoints"):
        RTMPoseEstimator(simcc_model(tmp_path / "five.onnx", k=5))
    assert PerceptionConfig(pose="rtmpose").pose == "rtmpose"
