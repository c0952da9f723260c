"""SAM / SAM 2 encoder + decoder adapter: pre-processing geometry, prompt coordinates, mask resizing back to
the image, candidate selection, one encoder run per frame, wrong models."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("onnxruntime")

from mtmc3d.core.errors import ConfigError, ModelError
from mtmc3d.perception.config import PerceptionConfig
from mtmc3d.perception.protocols import Segmenter
from mtmc3d.perception.sam import SamGeometry, SamSegmenter
from test_perception_onnxmodels import identity_embedding_model, sam_decoder_model, sam_encoder_model

S = 64


def _pair(tmp_path: Path, variant: str, **kw) -> SamSegmenter:
    enc = sam_encoder_model(tmp_path / f"{variant}_enc.onnx", S, variant=variant)
    dec = sam_decoder_model(tmp_path / f"{variant}_dec.onnx", S, variant=variant, **kw)
    return SamSegmenter(enc, dec, PerceptionConfig(sam_variant=variant))


def _rect(shape, x0, y0, x1, y1) -> np.ndarray:
    m = np.zeros(shape, bool)
    m[y0:y1, x0:x1] = True
    return m


@pytest.mark.parametrize(("variant", "shape", "resized", "points"), [
    ("sam", (40, 80), (32, 64), [[16, 8], [48, 24]]),     # longest side 80 -> 64: scale 0.8
    ("sam", (90, 30), (64, 21), [[14, 7.111111], [42, 21.333333]]),  # 30 * 64 / 90 = 21.33 -> 21
    ("sam2", (40, 80), (64, 64), [[16, 16], [48, 48]]),   # square resize: x * 0.8, y * 1.6
    ("sam", (1, 200), (1, 64), [[6.4, 10], [19.2, 30]]),     # extreme aspect: at least one row
])
def test_geometry(variant, shape, resized, points) -> None:
    g = SamGeometry.make(variant, S, shape)
    assert g.resized == resized
    np.testing.assert_allclose(g.to_input_points([[20, 10], [60, 30]]), points, rtol=1e-5)
    x = g.preprocess(np.full((*shape, 3), (0, 128, 255), np.uint8))
    assert x.shape == (1, 3, S, S) and x.dtype == np.float32
    if variant == "sam":
        np.testing.assert_allclose(x[0, :, 0, 0], [(255 - 123.675) / 58.395, (128 - 116.28) / 57.12,
                                                   (0 - 103.53) / 57.375], rtol=1e-5)   # RGB order
        assert np.all(x[0, :, resized[0]:, :] == 0) and np.all(x[0, :, :, resized[1]:] == 0)  # zero pad
    else:
        np.testing.assert_allclose(x[0, :, -1, -1], [(1 - 0.485) / 0.229, (128 / 255 - 0.456) / 0.224,
                                                     (0 - 0.406) / 0.225], rtol=1e-5)


def test_logits_to_image() -> None:
    g = SamGeometry.make("sam", S, (40, 80))
    full = np.arange(40 * 80, dtype=np.float32).reshape(40, 80)
    np.testing.assert_array_equal(g.logits_to_image(full), full)          # already image-sized: unchanged
    low = np.zeros((16, 16), np.float32)
    low[:4] = 1.0                  # the top quarter of the square = the top half of the unpadded 32 x 64 image
    img = g.logits_to_image(low)
    assert img.shape == (40, 80)
    assert np.all(img[:19] > 0.5) and np.all(img[21:] < 0.5)              # padding rows were cropped away
    img2 = SamGeometry.make("sam2", S, (40, 80)).logits_to_image(low)
    assert np.all(img2[:9] > 0.5) and np.all(img2[11:] < 0.5)             # stretched: a quarter of the image


@pytest.mark.parametrize("variant", ["sam", "sam2"])
def test_box_mask_back_in_the_image(tmp_path: Path, variant) -> None:
    seg = _pair(tmp_path, variant)
    assert isinstance(seg, Segmenter)
    img = np.zeros((40, 80, 3), np.uint8)
    boxes = np.array([[20, 10, 60, 30], [8, 6, 30, 34]], float)
    masks = seg.segment("Camera", 3, img, boxes)
    assert masks.shape == (2, 40, 80) and masks.dtype == bool
    for k, (x0, y0, x1, y1) in enumerate(boxes.astype(int)):
        want = _rect((40, 80), x0, y0, x1, y1)
        inner = _rect((40, 80), x0 + 1, y0 + 1, x1 - 1, y1 - 1)
        assert np.all(masks[k][inner])                      # the fake decoder's mask is the prompt box
        assert not np.any(masks[k] & ~want)                 # nothing outside it (clip_to_box)
        assert (masks[k] != want).sum() <= 0.05 * want.sum()
    assert seg.encoder_runs == 1 and seg.decoder_runs == 2  # one encoder run per frame, one decoder per box
    seg.segment("Camera", 3, img, boxes[:1])
    assert seg.encoder_runs == 1                            # same camera frame: cached embeddings
    seg.segment("Camera", 4, img, boxes[:1])
    assert seg.encoder_runs == 2


def test_without_clipping_the_mask_is_still_the_box(tmp_path: Path) -> None:
    enc = sam_encoder_model(tmp_path / "e.onnx", S, variant="sam2")
    dec = sam_decoder_model(tmp_path / "d.onnx", S, variant="sam2", low_res_name=None)  # output named 'masks'
    seg = SamSegmenter(enc, dec, PerceptionConfig(sam_variant="sam2", sam_clip_to_box=False))
    assert seg.mask_output == "masks"
    m = seg.segment("Camera", 0, np.zeros((40, 80, 3), np.uint8), np.array([[20, 10, 60, 30]], float))[0]
    assert (m != _rect((40, 80), 20, 10, 60, 30)).sum() <= 0.05 * 800


def test_best_candidate_by_iou(tmp_path: Path) -> None:
    seg = _pair(tmp_path, "sam2", num_masks=3)
    m = seg.segment("Camera", 0, np.zeros((40, 80, 3), np.uint8), np.array([[10, 5, 70, 35]], float))[0]
    # candidate 2 (highest iou_predictions) is the box shrunk by 8 input px = 10 image px in x, 5 in y
    want = _rect((40, 80), 20, 10, 60, 30)
    assert (m != want).sum() <= 0.05 * want.sum()


def test_empty_and_outside_boxes(tmp_path: Path) -> None:
    seg = _pair(tmp_path, "sam")
    img = np.zeros((40, 80, 3), np.uint8)
    assert seg.segment("Camera", 0, img, np.zeros((0, 4))).shape == (0, 40, 80)
    assert seg.encoder_runs == 0
    m = seg.segment("Camera", 0, img, np.array([[100, 50, 120, 60]], float))
    assert m.shape == (1, 40, 80) and not m.any() and seg.decoder_runs == 0


def test_wrong_models(tmp_path: Path) -> None:
    enc = sam_encoder_model(tmp_path / "e.onnx", S, variant="sam")
    dec = sam_decoder_model(tmp_path / "d.onnx", S, variant="sam")
    dec2 = sam_decoder_model(tmp_path / "d2.onnx", S, variant="sam2")
    with pytest.raises(ModelError, match=r"SAM 2 image encoder model .*none\.onnx.*file not found"):
        SamSegmenter(tmp_path / "none.onnx", dec)
    with pytest.raises(ModelError, match=r"SAM prompt decoder model .*missing input\(s\) point_coords"):
        SamSegmenter(enc, identity_embedding_model(tmp_path / "r.onnx", 8, 4), PerceptionConfig(sam_variant="sam"))
    with pytest.raises(ModelError, match=r"decoder input 'image_embed' is neither an encoder output"):
        SamSegmenter(enc, dec2, PerceptionConfig(sam_variant="sam"))
    with pytest.raises(ModelError, match="needs the video frame"):
        SamSegmenter(enc, dec, PerceptionConfig(sam_variant="sam")).segment("Camera", 0, None, np.zeros((1, 4)))


def test_from_config_and_lift_adapter(tmp_path: Path) -> None:
    """The pipeline's path: ``SamSegmenter.from_config`` wrapped by the lift stage's PerceptionSegmenter."""
    lift_segment = pytest.importorskip("mtmc3d.lift.segment")
    from mtmc3d.geometry.camera import Camera
    from mtmc3d.lift.pointcloud import PixelGeometry

    with pytest.raises(ConfigError, match="perception.sam_encoder"):
        SamSegmenter.from_config(PerceptionConfig())
    enc = sam_encoder_model(tmp_path / "e.onnx", S, variant="sam2")
    dec = sam_decoder_model(tmp_path / "d.onnx", S, variant="sam2")
    seg = SamSegmenter.from_config(PerceptionConfig(sam_encoder=str(enc), sam_decoder=str(dec)))
    cam = Camera.look_at("Camera_01", (0, -5, 4), (0, 0, 0), width=80, height=40)
    view = lift_segment.CameraView(PixelGeometry.build(cam), frame=2, aux=np.zeros((40, 80, 3), np.uint8))
    ms = lift_segment.PerceptionSegmenter(seg).segment(view, np.array([[20.0, 10.0, 60.0, 30.0]]), np.zeros(1, int))
    np.testing.assert_array_equal(ms.roi, [[20, 10, 60, 30]])
    assert ms.masks[0].shape == (20, 40) and ms.masks[0][1:-1, 1:-1].all()


def test_sam1_encoder_with_builtin_preprocessing(tmp_path: Path) -> None:
    enc = sam_encoder_model(tmp_path / "e.onnx", 1024, hwc=True)
    dec = sam_decoder_model(tmp_path / "d.onnx", 1024, variant="sam")
    seg = SamSegmenter(enc, dec, PerceptionConfig(sam_variant="sam"))
    assert seg.hwc_input and seg.size == 1024
    m = seg.segment("Camera", 0, np.zeros((40, 80, 3), np.uint8), np.array([[20.0, 10.0, 60.0, 30.0]]))[0]
    want = _rect((40, 80), 20, 10, 60, 30)
    assert (m != want).sum() <= 0.05 * want.sum()
