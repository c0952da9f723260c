"""Cost functions (rows = tracks, columns = detections) and the assignment step, on hand-checked values."""

from __future__ import annotations

import numpy as np
import pytest

from mtmc3d.sct import association as asc

A = np.array([[0.0, 0.0, 10.0, 10.0]])
B = np.array([[5.0, 0.0, 15.0, 10.0], [20.0, 20.0, 30.0, 30.0], [0.0, 0.0, 10.0, 10.0]])


@pytest.mark.parametrize("t,n", [(0, 0), (0, 3), (1, 0)])
def test_empty_shapes(t, n):
    trk, det = A[:t].reshape(t, 4), B[:n].reshape(n, 4)
    for kind in ("iou", "giou", "diou", "ciou"):
        assert asc.box_similarity(trk, det, kind).shape == (t, n)
    assert asc.direction_consistency(trk, np.ones(t, bool), np.zeros((t, 2)), det, np.ones(n), 0.2).shape == (t, n)
    assert asc.adaptive_appearance(np.zeros((t, 4)), np.zeros((n, 4)), np.ones(t, bool),
                                   np.ones((t, n), bool), 0.75, 0.5).shape == (t, n)
    r, c = asc.assign(np.zeros((t, n)), np.ones((t, n), bool), np.ones((t, n)), 0.3)
    assert r.size == 0 and c.size == 0


def test_iou_hand_values():
    v = asc.iou(A, B)
    assert v.shape == (1, 3)
    assert np.allclose(v, [[50 / 150, 0.0, 1.0]])
    assert np.allclose(asc.iou(B, A), v.T)          # orientation: rows are the first argument


def test_rescaled_variants():
    g = asc.box_similarity(A, B, "giou")
    # box 1: enclosing 15x10 = union 150 -> giou = iou; box 2: enclose 30x30=900, union 200
    assert np.allclose(g[0, 0], (50 / 150 + 1) / 2)
    assert np.allclose(g[0, 1], (0 - (900 - 200) / 900 + 1) / 2)
    assert np.allclose(g[0, 2], 1.0)
    d = asc.box_similarity(A, B, "diou")
    assert np.allclose(d[0, 0], (50 / 150 - 25 / (15 ** 2 + 10 ** 2) + 1) / 2)
    c = asc.box_similarity(A, B, "ciou")
    assert np.allclose(c[0, 2], 1.0) and np.allclose(c[0, 0], d[0, 0])  # same aspect -> no v term
    for m in (g, d, c):
        assert ((m >= 0) & (m <= 1)).all()
    with pytest.raises(ValueError):
        asc.box_similarity(A, B, "nope")


def test_direction_consistency_hand_values():
    prev = np.array([[0.0, 0.0, 10.0, 10.0]])           # centre (5, 5)
    vel = np.array([[0.0, 1.0]])                        # (dy, dx): moving right
    dets = np.array([[10.0, 0.0, 20.0, 10.0],           # right of prev: angle 0
                     [-10.0, 0.0, 0.0, 10.0],           # left: angle pi
                     [0.0, 10.0, 10.0, 20.0]])          # below: angle pi/2
    score = np.array([1.0, 0.5, 1.0])
    v = asc.direction_consistency(prev, np.array([True]), vel, dets, score, 0.2)
    assert np.allclose(v, [[0.2 * 0.5, 0.2 * 0.5 * -0.5, 0.0]], atol=1e-3)
    assert np.allclose(asc.direction_consistency(prev, np.array([False]), vel, dets, score, 0.2), 0.0)
    assert np.allclose(asc.direction(prev, dets[:1]), [[0.0, 1.0]], atol=1e-6)


def test_adaptive_weighting_hand_values():
    te = np.array([[1.0, 0.0], [0.6, 0.8]])
    de = np.array([[1.0, 0.0], [0.0, 1.0]])
    allowed = np.ones((2, 2), bool)
    sim = te @ de.T                                     # [[1, 0], [0.6, 0.8]]
    out = asc.adaptive_appearance(te, de, np.ones(2, bool), allowed, 0.75, 0.5)
    row_gap = np.array([min(1 - 0, 0.5), min(0.8 - 0.6, 0.5)])
    col_gap = np.array([min(1 - 0.6, 0.5), min(0.8 - 0, 0.5)])
    w = 0.75 + row_gap[:, None] / 2 + col_gap[None, :] / 2
    assert np.allclose(out, w * sim)
    assert np.allclose(asc.adaptive_appearance(te, de, np.ones(2, bool), allowed, 0.75, None), 0.75 * sim)
    # a track without appearance contributes nothing; a lone candidate gets no bonus
    out2 = asc.adaptive_appearance(te, de, np.array([True, False]), allowed, 0.75, 0.5)
    assert np.allclose(out2[1], 0.0)
    assert np.allclose(out2[0], (0.75 + row_gap[0] / 2 + 0.0) * sim[0])
    # other-class pairs do not compete
    mask = np.array([[True, False], [False, True]])
    out3 = asc.adaptive_appearance(te, de, np.ones(2, bool), mask, 0.75, 0.5)
    assert np.allclose(out3, np.diag([0.75 * 1.0, 0.75 * 0.8]))


def test_assign_forbids_disallowed_and_gates():
    sim = np.array([[0.9, 0.8], [0.85, 0.1]])
    allowed = np.array([[True, True], [False, True]])
    gate = np.array([[0.9, 0.8], [0.85, 0.1]])
    r, c = asc.assign(sim, allowed, gate, 0.3)
    # track 1 may only take det 1 (gated out); track 0 takes det 0
    assert r.tolist() == [0] and c.tolist() == [0]
    r, c = asc.assign(sim, np.ones((2, 2), bool), gate, 0.3)
    assert sorted(zip(r.tolist(), c.tolist(), strict=True)) == [(0, 1), (1, 0)]
    # rectangular: more detections than tracks
    r, c = asc.assign(np.array([[0.2, 0.7, 0.5]]), np.ones((1, 3), bool), np.ones((1, 3)), 0.3)
    assert r.tolist() == [0] and c.tolist() == [1]


@pytest.mark.parametrize("t, n", [(0, 0), (0, 3), (3, 0), (1, 1), (4, 6)])
def test_iou_masked_divide_equals_where_form_bit_for_bit(t, n):
    rng = np.random.default_rng(t * 10 + n)
    def boxes(k):
        xy = rng.uniform(0, 200, (k, 2))
        b = np.column_stack([xy, xy + rng.uniform(0, 80, (k, 2))])
        b[: k // 2, 2:] = b[: k // 2, :2]          # zero-area boxes: an empty union with each other
        return b
    a, b = boxes(t), boxes(n)
    aa, bb = a[:, None, :], b[None, :, :]
    iw = np.maximum(np.minimum(aa[..., 2], bb[..., 2]) - np.maximum(aa[..., 0], bb[..., 0]), 0.0)
    ih = np.maximum(np.minimum(aa[..., 3], bb[..., 3]) - np.maximum(aa[..., 1], bb[..., 1]), 0.0)
    inter = iw * ih
    union = (aa[..., 2] - aa[..., 0]) * (aa[..., 3] - aa[..., 1]) + (bb[..., 2] - bb[..., 0]) * (
        bb[..., 3] - bb[..., 1]) - inter
    with np.errstate(invalid="ignore", divide="ignore"):
        ref = np.where(union > 0, inter / union, 0.0)
    got = asc.iou(a, b)
    assert got.shape == (t, n) and got.tobytes() == ref.tobytes()


@pytest.mark.parametrize("t, n", [(0, 0), (1, 1), (1, 4), (4, 1), (5, 7)])
@pytest.mark.parametrize("cap", [0.5, 0.05])
def test_adaptive_appearance_equals_where_form_bit_for_bit(t, n, cap):
    rng = np.random.default_rng(100 + t * 10 + n)
    te = rng.normal(size=(t, 8))
    de = rng.normal(size=(n, 8))
    te /= np.linalg.norm(te, axis=1, keepdims=True)
    de /= np.linalg.norm(de, axis=1, keepdims=True)
    has = rng.uniform(size=t) > 0.2
    allowed = rng.uniform(size=(t, n)) > 0.3

    def top_gap(sim, ok, axis):
        masked = np.where(ok, sim, -np.inf)
        if masked.shape[axis] < 2:
            return np.zeros(masked.shape[1 - axis])
        part = np.sort(masked, axis=axis)
        top1, top2 = (part[:, -1], part[:, -2]) if axis == 1 else (part[-1], part[-2])
        with np.errstate(invalid="ignore"):
            gap = np.minimum(top1 - top2, cap)
        return np.where(np.count_nonzero(ok, axis=axis) >= 2, gap, 0.0)

    got = asc.adaptive_appearance(te, de, has, allowed, 0.75, cap)
    if t == 0 or n == 0:
        assert got.shape == (t, n)
        return
    ok = allowed & has[:, None]
    sim = np.where(ok, te @ de.T, 0.0)
    ref = (0.75 + 0.5 * top_gap(sim, ok, 1)[:, None] + 0.5 * top_gap(sim, ok, 0)[None, :]) * sim
    assert got.tobytes() == ref.tobytes()
