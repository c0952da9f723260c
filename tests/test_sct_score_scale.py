"""The SCT warns (once) when a detector's scores live below det_thresh: no track would ever start."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from mtmc3d.core.types import Detections
from mtmc3d.sct import SCTConfig, make_tracker


def _frame(k: int, score: float, n: int = 5) -> Detections:
    x = 50.0 + 120.0 * np.arange(n)
    xyxy = np.stack([x + k, np.full(n, 100.0), x + k + 40, np.full(n, 200.0)], axis=1)
    return Detections(xyxy=xyxy, score=np.full(n, score), class_id=np.zeros(n, np.int64))


@pytest.mark.parametrize("score, check, frames, warned", [
    (0.35, 100, 30, True),    # every score below det_thresh 0.6: warned after 100 detections
    (0.35, 100, 10, False),   # fewer detections than the check needs yet
    (0.9, 100, 30, False),    # normal scores
    (0.35, 0, 30, False),     # check off
    (0.35, 100, 0, False),    # empty sequence
])
def test_low_score_scale_is_reported_once(caplog, score, check, frames, warned):
    tr = make_tracker(SCTConfig(score_check_detections=check), camera="Camera_07")
    with caplog.at_level(logging.WARNING, logger="mtmc3d.sct"):
        outs = [tr.update(_frame(k, score)) for k in range(frames)]
    msgs = [r.getMessage() for r in caplog.records if "det_thresh" in r.getMessage()]
    assert len(msgs) == int(warned)
    if warned:
        assert "Camera_07" in msgs[0] and "0.350" in msgs[0] and "0 of the first 100" in msgs[0]
        assert all(len(o) == 0 for o in outs)  # what the warning is about: nothing is tracked


def test_lowering_det_thresh_tracks_the_same_detections():
    tr = make_tracker(SCTConfig(det_thresh=0.3))
    outs = [tr.update(_frame(k, 0.35)) for k in range(10)]
    assert len(outs[-1]) == 5
