"""Stored-score regression: the three trackers on one synthetic camera (mtmc3d.sct.synthetic), scored with
the project's TrackEval-equal engines. Update the stored numbers only for an intended behaviour change."""

from __future__ import annotations

import numpy as np
import pytest

from mtmc3d.sct import SCTConfig, make_tracker
from mtmc3d.sct.synthetic import MovingBoxes, moving_boxes, rows, score_2d

# seed 1, 20 objects, 150 frames (HOTA, IDF1) with the reference output rule, recorded 2026-12-12
STORED = {"sort": (0.7041, 0.8713), "ocsort": (0.7041, 0.8713), "deepocsort": (0.7090, 0.8802)}
TOL = 0.005


@pytest.fixture(scope="module")
def frames():
    return list(moving_boxes(1, MovingBoxes(num_objects=20, num_frames=150)))


def _score(frames, method: str) -> dict[str, float]:
    tr = make_tracker(SCTConfig(method=method, output_confirmed=False))  # the reference output rule
    g, o = [], []
    for f, fr in enumerate(frames):
        g.append(rows(f, fr.gt_id, fr.gt_class, fr.gt_xyxy))
        d = tr.update(fr.detections)
        o.append(rows(f, d.track_id, d.class_id, d.xyxy))
    return score_2d(np.concatenate(g), np.concatenate(o))


def test_stored_scores_and_ranking(frames):
    got = {m: _score(frames, m) for m in STORED}
    for m, (hota, idf1) in STORED.items():
        assert got[m]["HOTA"] == pytest.approx(hota, abs=TOL), m
        assert got[m]["IDF1"] == pytest.approx(idf1, abs=TOL), m
    assert got["deepocsort"]["HOTA"] >= max(got["sort"]["HOTA"], got["ocsort"]["HOTA"])


def test_generator_is_deterministic():
    a = list(moving_boxes(5, MovingBoxes(num_objects=6, num_frames=5)))
    b = list(moving_boxes(5, MovingBoxes(num_objects=6, num_frames=5)))
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x.gt_xyxy, y.gt_xyxy) and np.array_equal(x.detections.xyxy, y.detections.xyxy)
        assert np.array_equal(x.detections.embedding, y.detections.embedding)
    empty = list(moving_boxes(0, MovingBoxes(num_objects=0, num_frames=3)))
    assert len(empty) == 3 and all(len(f.gt_id) == 0 for f in empty)
