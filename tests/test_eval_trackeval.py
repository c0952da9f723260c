"""Cross-check of our HOTA / CLEAR / Identity against TrackEval 1.3.0 on many random sequences (1e-9)."""

from __future__ import annotations

import numpy as np
import pytest

from mtmc3d.eval.clear import clear_sequence
from mtmc3d.eval.hota import ARRAY_FIELDS, COUNT_FIELDS, hota_sequence
from mtmc3d.eval.identity import identity_sequence
from mtmc3d.eval.sequence import Sequence

trackeval = pytest.importorskip("trackeval")


def random_data(rng: np.random.Generator, *, frames: int, n_gt_ids: int, n_tr_ids: int, p_gt: float,
                p_tr: float, density: float) -> dict:
    """A TrackEval data dict: contiguous ids, random presence, sparse random similarities in [0, 1]."""
    gt_ids, tr_ids, sims = [], [], []
    for _ in range(frames):
        g = np.nonzero(rng.random(n_gt_ids) < p_gt)[0]
        t = np.nonzero(rng.random(n_tr_ids) < p_tr)[0]
        s = rng.random((g.size, t.size))
        s[rng.random(s.shape) > density] = 0.0
        # sometimes a near-perfect match and an exact threshold value
        s[rng.random(s.shape) < 0.05] = 0.5
        gt_ids.append(g)
        tr_ids.append(t)
        sims.append(s)
    all_g = np.concatenate(gt_ids) if gt_ids else np.zeros(0, int)
    all_t = np.concatenate(tr_ids) if tr_ids else np.zeros(0, int)
    # relabel to contiguous ids present in the sequence, as TrackEval's datasets do
    ug, ut = np.unique(all_g), np.unique(all_t)
    gt_ids = [np.searchsorted(ug, g) for g in gt_ids]
    tr_ids = [np.searchsorted(ut, t) for t in tr_ids]
    return {"gt_ids": gt_ids, "tracker_ids": tr_ids, "similarity_scores": sims, "num_timesteps": frames,
            "num_gt_ids": int(ug.size), "num_tracker_ids": int(ut.size), "num_gt_dets": int(all_g.size),
            "num_tracker_dets": int(all_t.size), "seq": "rand"}


CASES = [
    # frames, gt ids, tracker ids, p_gt, p_tr, density
    (30, 6, 8, 0.7, 0.7, 0.5),
    (50, 4, 12, 0.6, 0.4, 0.3),
    (20, 10, 10, 0.9, 0.9, 0.8),
    (40, 3, 3, 0.5, 0.5, 1.0),
    (10, 5, 0, 0.7, 0.0, 0.5),  # empty prediction
    (10, 0, 5, 0.0, 0.7, 0.5),  # empty GT
    (0, 0, 0, 0.0, 0.0, 0.5),  # empty sequence
    (25, 8, 8, 0.3, 0.9, 0.2),
]


def _seq(data: dict) -> Sequence:
    return Sequence.from_dense(data["gt_ids"], data["tracker_ids"], data["similarity_scores"])


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("seed", range(6))
def test_hota_matches_trackeval(case, seed):
    data = random_data(np.random.default_rng(1000 * seed + CASES.index(case)), frames=case[0],
                       n_gt_ids=case[1], n_tr_ids=case[2], p_gt=case[3], p_tr=case[4], density=case[5])
    ref = trackeval.metrics.HOTA().eval_sequence(data)
    got = hota_sequence(_seq(data))
    for k in ARRAY_FIELDS + COUNT_FIELDS:
        np.testing.assert_allclose(got[k], ref[k], atol=1e-9, rtol=0, err_msg=k)


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("seed", range(6))
def test_clear_and_identity_match_trackeval(case, seed):
    data = random_data(np.random.default_rng(7 + 1000 * seed + CASES.index(case)), frames=case[0],
                       n_gt_ids=case[1], n_tr_ids=case[2], p_gt=case[3], p_tr=case[4], density=case[5])
    seq = _seq(data)
    ref = trackeval.metrics.CLEAR({"PRINT_CONFIG": False}).eval_sequence(data)
    got = clear_sequence(seq)
    for k, v in ref.items():
        assert got[k] == pytest.approx(float(v), abs=1e-9), k
    ref = trackeval.metrics.Identity({"PRINT_CONFIG": False}).eval_sequence(data)
    got = identity_sequence(seq)
    for k, v in ref.items():
        assert got[k] == pytest.approx(float(v), abs=1e-9), k


def test_clear_continuation_across_empty_frames():
    """Ambiguous frame after a frame without predictions: TrackEval keeps the older match as 'previous'."""
    gt = [np.array([0, 1]), np.array([0, 1]), np.array([0, 1])]
    tr = [np.array([0, 1]), np.array([], dtype=int), np.array([0, 1])]
    s0 = np.array([[0.9, 0.0], [0.0, 0.9]])
    s2 = np.array([[0.6, 0.7], [0.7, 0.6]])  # similarity prefers swapping, continuation prefers keeping
    data = {"gt_ids": gt, "tracker_ids": tr, "similarity_scores": [s0, np.zeros((2, 0)), s2],
            "num_timesteps": 3, "num_gt_ids": 2, "num_tracker_ids": 2, "num_gt_dets": 6,
            "num_tracker_dets": 4, "seq": "gap"}
    ref = trackeval.metrics.CLEAR({"PRINT_CONFIG": False}).eval_sequence(data)
    got = clear_sequence(_seq(data))
    assert ref["IDSW"] == 0 and got["IDSW"] == 0
    for k, v in ref.items():
        assert got[k] == pytest.approx(float(v), abs=1e-12), k
