"""Classic HSV stripe-histogram appearance: hand-computed bins, mask awareness, batching, edge cases."""

from __future__ import annotations

import numpy as np
import pytest

from mtmc3d.core.types import Detections
from mtmc3d.perception.classic import ClassicAppearance, cosine_distance
from mtmc3d.perception.config import PerceptionConfig

RED, GREEN, GREY, BLUE = (0, 0, 255), (0, 255, 0), (128, 128, 128), (255, 0, 0)
HAND = PerceptionConfig(classic_stripes=2, classic_hue_bins=8, classic_sat_bins=3, classic_val_bins=4,
                        classic_crop_height=8, classic_crop_width=4, classic_centre_sigma=0.0)


def _dets(boxes) -> Detections:
    b = np.asarray(boxes, float).reshape(-1, 4)
    return Detections(xyxy=b, score=np.ones(len(b)), class_id=np.zeros(len(b), np.int64))


def test_dimension() -> None:
    assert ClassicAppearance().dim == 6 * (16 * 3 + 1 + 8)
    assert ClassicAppearance(HAND).dim == 2 * 21


def test_hand_computed_bins() -> None:
    img = np.zeros((20, 10, 3), np.uint8)
    img[:10], img[10:] = RED, GREY
    d = ClassicAppearance(HAND).describe(img, [[0, 0, 10, 20]])
    # red: H 0, S 255 -> sat bin 2 -> joint bin 1 + 0 * 2 + 1 = 2; V 255 -> value bin 3 (at 17 + 3)
    # grey: S 0 -> achromatic bin 0; V 128 -> value bin 2; second stripe starts at 21
    want = np.zeros(42)
    want[[2, 20, 21 + 0, 21 + 17 + 2]] = 0.5
    np.testing.assert_allclose(d[0], want, atol=1e-6)
    assert d.dtype == np.float32


@pytest.mark.parametrize("boxes", [np.zeros((0, 4)), [[100, 100, 120, 140]], [[5, 5, 5, 9]]])
def test_empty_and_outside(boxes) -> None:
    img = np.full((40, 30, 3), 90, np.uint8)
    d = ClassicAppearance().embed("Camera", 0, img, _dets(boxes))
    assert d.shape == (len(np.asarray(boxes).reshape(-1, 4)), 342)
    assert np.all(d == 0)


def test_batch_equals_single_and_is_deterministic() -> None:
    rng = np.random.default_rng(4)
    img = rng.integers(0, 256, (60, 80, 3), dtype=np.uint8)
    boxes = [[0, 0, 20, 50], [30.5, 3.2, 55.1, 58.9], [60, 10, 80, 40], [-10, -10, 10, 10]]
    ca = ClassicAppearance()
    all_ = ca.describe(img, boxes)
    for k, b in enumerate(boxes):
        np.testing.assert_array_equal(ca.describe(img, [b])[0], all_[k])
    np.testing.assert_array_equal(ClassicAppearance().describe(img, boxes), all_)
    np.testing.assert_allclose(np.linalg.norm(all_, axis=1), 1.0, rtol=1e-6)


def test_mask_ignores_background_and_occluders() -> None:
    cfg = PerceptionConfig(classic_stripes=3, classic_crop_height=12, classic_crop_width=6)
    ca = ClassicAppearance(cfg)
    # the object: red top, blue bottom, 10 px wide in the middle of a 20 px box on green background
    clean = np.zeros((30, 40, 3), np.uint8)
    clean[:] = GREEN
    clean[0:15, 5:15], clean[15:30, 5:15] = RED, BLUE
    mask = np.zeros((1, 30, 40), bool)
    mask[0, :, 5:15] = True
    box = [[0, 0, 20, 30]]
    ref = ca.describe(clean, box, mask)
    # the same object alone fills its box: the masked descriptor must equal it
    alone = clean[:, 5:15].copy()
    np.testing.assert_allclose(ca.describe(alone, [[0, 0, 10, 30]]), ref, atol=1e-6)
    # an occluder (grey) over the lower third: the mask of visible pixels keeps the descriptor close
    occ = clean.copy()
    occ[20:30, :] = GREY
    vis = mask.copy()
    vis[0, 20:30] = False
    d_mask = cosine_distance(ca.describe(occ, box, vis), ref)[0, 0]
    d_nomask = cosine_distance(ca.describe(occ, box), ref)[0, 0]
    assert d_mask < d_nomask
    assert d_mask < 0.35


def test_colours_separate() -> None:
    img = np.zeros((40, 40, 3), np.uint8)
    img[:, :10], img[:, 10:20], img[:, 20:30] = RED, BLUE, RED
    img[:, 30:] = (20, 10, 235)  # a slightly darker, less saturated red
    d = ClassicAppearance().describe(img, [[0, 0, 10, 40], [10, 0, 20, 40], [20, 0, 30, 40], [30, 0, 40, 40]])
    dist = cosine_distance(d, d)
    assert dist[0, 2] == pytest.approx(0.0, abs=1e-6)
    assert dist[0, 3] < dist[0, 1]                      # shade of the same hue is closer than another hue


def test_bad_mask_shape() -> None:
    with pytest.raises(ValueError, match="masks of shape"):
        ClassicAppearance().describe(np.zeros((10, 10, 3), np.uint8), [[0, 0, 5, 5]], np.zeros((1, 9, 10), bool))


def test_needs_the_image() -> None:
    from mtmc3d.core.errors import SceneFormatError

    with pytest.raises(SceneFormatError, match="camera Camera_02: frame 7: the classic appearance needs the video"):
        ClassicAppearance().embed("Camera_02", 7, None, _dets([[0, 0, 5, 5]]))


@pytest.mark.skipif(not __import__("mtmc3d.core.jit", fromlist=["HAVE_NUMBA"]).HAVE_NUMBA,
                    reason="numba not installed")
@pytest.mark.parametrize("masked", [False, True])
def test_compiled_histograms_give_the_numpy_bits(masked: bool) -> None:
    """The numba pass accumulates the two histograms in numpy's order: the same descriptors bit for bit, with
    column weights (no masks) and with mask weights; and none when there are no boxes."""
    rng = np.random.default_rng(7)
    img = rng.integers(0, 256, (90, 120, 3), dtype=np.uint8)
    img[:, :30] = RED  # saturated and achromatic regions too
    img[60:, 60:] = GREY
    boxes = np.array([[0, 0, 40, 80], [25.5, 10.2, 110.7, 88.9], [100, 50, 140, 100], [3, 3, 4, 9]])
    masks = rng.random((len(boxes), 90, 120)) < 0.6 if masked else None
    numpy_, numba_ = ClassicAppearance(kernels="numpy"), ClassicAppearance(kernels="numba")
    assert numpy_._kernel is None and numba_._kernel is not None
    a, b = numpy_.describe(img, boxes, masks), numba_.describe(img, boxes, masks)
    assert np.count_nonzero(a) > 100
    np.testing.assert_array_equal(a.view(np.uint32), b.view(np.uint32))
    assert numba_.describe(img, np.zeros((0, 4))).shape == (0, numba_.dim)


def test_the_pipeline_hands_lift_kernels_to_the_descriptor(tmp_path) -> None:
    """lift.kernels reaches the classic descriptor the scene sources build (numpy forced: its numpy path)."""
    from mtmc3d.perception.config import PerceptionConfig
    from mtmc3d.pipeline.sources import build_sources
    from mtmc3d.sim.generate import generate_scene, preset_config

    scene_dir = generate_scene(tmp_path / "Warehouse_001", preset_config("tiny"))
    from mtmc3d.core.jit import HAVE_NUMBA
    from mtmc3d.io.scene import Scene

    for kernels, compiled_kernel in (("numpy", False), ("auto", HAVE_NUMBA)):
        src = build_sources(PerceptionConfig(embedder="classic"), Scene.open(scene_dir), scene_dir / "detections",
                            kernels=kernels)
        try:
            assert (src.embedder._kernel is not None) == compiled_kernel  # None = the numpy twin
        finally:
            src.close()
