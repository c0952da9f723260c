"""Stored-score regression: the three trackers, and OC-SORT without each of its additions, on one synthetic
camera (the moving-boxes generator), scored with the project's TrackEval-equal engines. Update the stored
numbers only for an intended behaviour change.

The scene is crowded and fast with frequent misses (40 objects, 3-9 px / frame, 10 % random misses) so that
every OC-SORT addition changes the output: each row below differs from ``ocsort`` by more than the
tolerance, so a break in OCM, ORU or OCR moves ``ocsort`` off its stored score.
"""

from __future__ import annotations

import numpy as np
import pytest

from mtmc3d.eval.eval2d import rows, score_2d
from mtmc3d.sct import SCTConfig, make_tracker
from mtmc3d.sim.boxes2d import MovingBoxes, moving_boxes

SCENE = MovingBoxes(num_objects=40, num_frames=150, speed=(3.0, 9.0), miss_probability=0.1)
# seed 1 (HOTA, IDF1) with the default output rule
STORED = {
    "sort": (0.6206, 0.7490),
    "ocsort": (0.6300, 0.7718),
    "deepocsort": (0.6354, 0.7777),
    "ocsort without OCR": (0.6188, 0.7470),
    "ocsort without ORU": (0.6316, 0.7733),
    "ocsort without OCM": (0.6318, 0.7737),
}
VARIANTS = {
    "sort": SCTConfig(method="sort"),
    "ocsort": SCTConfig(method="ocsort"),
    "deepocsort": SCTConfig(method="deepocsort"),
    "ocsort without OCR": SCTConfig(method="ocsort", use_ocr=False),
    "ocsort without ORU": SCTConfig(method="ocsort", use_oru=False),
    "ocsort without OCM": SCTConfig(method="ocsort", inertia=0.0),
}
TOL = 0.0008  # the scores are deterministic; the nearest two rows above are 0.0016 apart


@pytest.fixture(scope="module")
def frames():
    return list(moving_boxes(1, SCENE))


def _score(frames, config: SCTConfig) -> dict[str, float]:
    tr = make_tracker(config)
    g, o = [], []
    for f, fr in enumerate(frames):
        g.append(rows(f, fr.gt_id, fr.gt_class, fr.gt_xyxy))
        d = tr.update(fr.detections)
        o.append(rows(f, d.track_id, d.class_id, d.xyxy))
    return score_2d(np.concatenate(g), np.concatenate(o))


@pytest.mark.slow
def test_stored_scores_and_ranking(frames):
    got = {name: _score(frames, cfg) for name, cfg in VARIANTS.items()}
    for name, (hota, idf1) in STORED.items():
        assert got[name]["HOTA"] == pytest.approx(hota, abs=TOL), name
        assert got[name]["IDF1"] == pytest.approx(idf1, abs=TOL), name
    assert got["deepocsort"]["HOTA"] > got["ocsort"]["HOTA"] > got["sort"]["HOTA"]


def test_each_addition_is_visible_on_the_scene():
    """The stored table can see a break: every ablation row is further than 2 TOL from ``ocsort``."""
    for name, (hota, _) in STORED.items():
        if name != "ocsort":
            assert abs(hota - STORED["ocsort"][0]) > 2 * TOL, name


def test_generator_is_deterministic():
    a = list(moving_boxes(5, MovingBoxes(num_objects=6, num_frames=5)))
    b = list(moving_boxes(5, MovingBoxes(num_objects=6, num_frames=5)))
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x.gt_xyxy, y.gt_xyxy) and np.array_equal(x.detections.xyxy, y.detections.xyxy)
        assert np.array_equal(x.detections.embedding, y.detections.embedding)
    empty = list(moving_boxes(0, MovingBoxes(num_objects=0, num_frames=3)))
    assert len(empty) == 3 and all(len(f.gt_id) == 0 for f in empty)
