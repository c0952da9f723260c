"""Sparse sequence building: same-frame pair enumeration in chunks, dense conversion, duplicates."""

from __future__ import annotations

import numpy as np
import pytest

from mtmc3d.eval.matching import max_weight_matching
from mtmc3d.eval.sequence import Sequence, build_sequence, duplicate_rows, same_time_pairs


@pytest.mark.parametrize("chunk", [1, 5, 37, 10_000])
def test_same_time_pairs_enumerates_every_pair_once(chunk):
    rng = np.random.default_rng(0)
    gt_t = rng.integers(0, 20, 60)
    tr_t = rng.integers(0, 20, 45)
    got = set()
    for g, t in same_time_pairs(gt_t, tr_t, chunk=chunk):
        assert np.all(gt_t[g] == tr_t[t])
        got |= set(zip(g.tolist(), t.tolist(), strict=True))
    want = {(i, j) for i in range(60) for j in range(45) if gt_t[i] == tr_t[j]}
    assert got == want


@pytest.mark.parametrize("n_gt,n_tr", [(0, 0), (0, 4), (3, 0)])
def test_empty_sides(n_gt, n_tr):
    assert list(same_time_pairs(np.zeros(n_gt, np.int64), np.zeros(n_tr, np.int64))) == []
    seq = build_sequence(np.zeros(n_gt), np.arange(n_gt), np.zeros(n_tr), np.arange(n_tr),
                         lambda g, t: np.ones(g.size))
    assert seq.pair_sim.size == 0 and seq.num_gt == n_gt and seq.num_tr == n_tr


def test_build_sequence_drops_zero_similarity_and_matches_dense():
    gt_t, gt_i = np.array([0, 0, 1]), np.array([5, 6, 5])
    tr_t, tr_i = np.array([0, 1, 1]), np.array([9, 9, 8])
    sims = {(0, 0): 0.7, (1, 0): 0.0, (2, 1): 0.4, (2, 2): 0.9}
    seq = build_sequence(gt_t, gt_i, tr_t, tr_i,
                         lambda g, t: np.array([sims[(a, b)] for a, b in zip(g, t, strict=True)]))
    assert sorted(zip(seq.pair_gt.tolist(), seq.pair_tr.tolist(), seq.pair_sim.tolist(), strict=True)) == [
        (0, 0, 0.7), (2, 1, 0.4), (2, 2, 0.9)]
    dense = Sequence.from_dense([[5, 6], [5]], [[9], [9, 8]], [[[0.7], [0.0]], [[0.4, 0.9]]])
    np.testing.assert_array_equal(dense.pair_gt, seq.pair_gt)
    np.testing.assert_array_equal(dense.pair_sim, seq.pair_sim)


def test_duplicate_rows():
    t = np.array([0, 0, 1, 0, 1])
    i = np.array([3, 4, 3, 3, 4])
    np.testing.assert_array_equal(duplicate_rows(t, i), [0, 3])
    assert duplicate_rows(np.zeros(0, np.int64), np.zeros(0, np.int64)).size == 0


def test_max_weight_matching_components():
    # component 1: a 2x2 where the diagonal beats the anti-diagonal; component 2: a lone pair
    rows = np.array([0, 0, 1, 1, 2])
    cols = np.array([0, 1, 0, 1, 2])
    score = np.array([0.9, 0.8, 0.85, 0.9, 0.3])
    np.testing.assert_array_equal(max_weight_matching(rows, cols, score, 3, 3), [True, False, False, True, True])
    assert not max_weight_matching(rows, cols, np.zeros(5), 3, 3).any()


@pytest.mark.parametrize("reach,chunk", [(0.5, 10_000), (2.0, 50), (1e-13, 10_000), (0.0, 10_000)])
def test_near_pairs_contains_every_close_pair_once(reach, chunk):
    from mtmc3d.eval.sequence import near_pairs

    rng = np.random.default_rng(4)
    gt_t, tr_t = rng.integers(0, 5, 80), rng.integers(0, 5, 70)
    gt_xy, tr_xy = rng.uniform(-3, 3, (80, 2)), rng.uniform(-3, 3, (70, 2))
    tr_xy[0] = gt_xy[0] + [reach, 0.0]  # exactly at the reach
    tr_t[0] = gt_t[0]
    got = []
    for g, t in near_pairs(gt_t, gt_xy, tr_t, tr_xy, reach, chunk=chunk):
        assert np.all(gt_t[g] == tr_t[t])
        got += list(zip(g.tolist(), t.tolist(), strict=True))
    assert len(got) == len(set(got))
    d = np.linalg.norm(gt_xy[:, None] - tr_xy[None], axis=2)
    close = {(i, j) for i, j in zip(*np.nonzero((d <= reach) & (gt_t[:, None] == tr_t[None])), strict=True)}
    assert close <= set(got)
    assert (0, 0) in set(got)
