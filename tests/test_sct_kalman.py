"""The batched box Kalman filter against a dense single-track reference, and ORU."""

from __future__ import annotations

import numpy as np
import pytest

from mtmc3d.sct import kalman as kf
from mtmc3d.sct.config import SCTConfig

MODEL = kf.BoxKalmanModel.from_config(SCTConfig())


def _dense_reference():
    f = np.eye(7)
    f[0, 4] = f[1, 5] = f[2, 6] = 1.0
    h = np.zeros((4, 7))
    h[np.arange(4), np.arange(4)] = 1.0
    return f, h, np.diag(MODEL.q), np.diag(MODEL.r)


def _ref_predict(x, p):
    f, _, q, _ = _dense_reference()
    x = x.copy()
    if x[6] + x[2] <= 0:
        x[6] = 0.0
    return f @ x, f @ p @ f.T + q


def _ref_update(x, p, z):
    _, h, _, r = _dense_reference()
    s = h @ p @ h.T + r
    k = p @ h.T @ np.linalg.inv(s)
    x = x + k @ (z - h @ x)
    ikh = np.eye(7) - k @ h
    return x, ikh @ p @ ikh.T + k @ r @ k.T


def test_model_defaults_are_sort_values():
    assert np.allclose(np.diag(kf.initiate(np.zeros((1, 4)), MODEL)[1][0]), [10, 10, 10, 10, 1e4, 1e4, 1e4])
    assert np.allclose(MODEL.q, [1, 1, 1, 1, 0.01, 0.01, 1e-4])
    assert np.allclose(MODEL.r, [1, 1, 10, 10])


@pytest.mark.parametrize("n", [0, 1, 5])
def test_batched_predict_update_match_dense_reference(n):
    rng = np.random.default_rng(n)
    boxes = np.column_stack([rng.uniform(0, 100, (n, 2)), np.zeros((n, 2))])
    boxes[:, 2:] = boxes[:, :2] + rng.uniform(5, 50, (n, 2))
    x, p = kf.initiate(kf.xyxy_to_z(boxes), MODEL)
    x0, p0 = x.copy(), p.copy()
    zs = kf.xyxy_to_z(boxes + rng.normal(0, 2, boxes.shape))
    for _ in range(3):
        x, p = kf.predict(x, p, MODEL)
        x, p = kf.update(x, p, zs, MODEL)
    assert x.shape == (n, 7) and p.shape == (n, 7, 7)
    for i in range(n):
        xr, pr = x0[i], p0[i]
        for _ in range(3):
            xr, pr = _ref_predict(xr, pr)
            xr, pr = _ref_update(xr, pr, zs[i])
        assert np.allclose(x[i], xr) and np.allclose(p[i], pr)
    # inputs are not mutated
    assert np.array_equal(x0, kf.initiate(kf.xyxy_to_z(boxes), MODEL)[0])


def test_area_velocity_clamped_before_predict():
    x = np.array([[10.0, 10.0, 5.0, 1.0, 0.0, 0.0, -8.0]])
    p = np.broadcast_to(np.eye(7), (1, 7, 7)).copy()
    xp, _ = kf.predict(x, p, MODEL)
    assert xp[0, 2] == 5.0 and xp[0, 6] == 0.0 and x[0, 6] == -8.0


@pytest.mark.parametrize("boxes", [np.zeros((0, 4)), np.array([[0.0, 0.0, 10.0, 20.0], [5.0, 5.0, 7.0, 6.0]])])
def test_box_state_round_trip(boxes):
    z = kf.xyxy_to_z(boxes)
    assert np.allclose(kf.x_to_xyxy(z), boxes)
    if len(boxes):
        assert np.allclose(z[0], [5.0, 10.0, 200.0, 0.5])


def test_negative_area_gives_nan_box():
    assert np.isnan(kf.x_to_xyxy(np.array([[0.0, 0.0, -4.0, 1.0]]))).all()


def test_reupdate_gap_one_equals_plain_step():
    b0 = np.array([[0.0, 0.0, 20.0, 40.0]])
    b1 = np.array([3.0, 1.0, 23.0, 41.0])
    x, p = kf.initiate(kf.xyxy_to_z(b0), MODEL)
    xr, pr = kf.reupdate(x, p, b0, b1[None], np.array([1]), MODEL)
    xp, pp = kf.predict(x, p, MODEL)
    xu, pu = kf.update(xp, pp, kf.xyxy_to_z(b1[None]), MODEL)
    assert np.allclose(xr, xu) and np.allclose(pr, pu)
    xe, pe = kf.reupdate(x[:0], p[:0], b0[:0], b0[:0], np.zeros(0, np.int64), MODEL)
    assert xe.shape == (0, 7) and pe.shape == (0, 7, 7)


def test_oru_runs_the_filter_along_the_virtual_linear_trajectory():
    """A track moving +3 px/frame is lost for 20 frames while the object stops and grows; ORU = predict +
    update along boxes interpolated linearly (centre, width, height) from the last observation to the new."""
    box = np.array([0.0, 0.0, 20.0, 40.0])
    x, p = kf.initiate(kf.xyxy_to_z(box[None]), MODEL)
    for _ in range(30):
        box = box + np.array([3.0, 0.0, 3.0, 0.0])
        x, p = kf.predict(x, p, MODEL)
        x, p = kf.update(x, p, kf.xyxy_to_z(box[None]), MODEL)
    assert abs(x[0, 4] - 3.0) < 0.1
    gap = 21
    new = np.array([box[0] + 6.0, 2.0, box[2] + 6.0 + 10.0, 44.0])
    xo, po = kf.reupdate(x, p, box[None], new[None], np.array([gap]), MODEL)
    xo, po = xo[0], po[0]
    # by hand: the virtual boxes
    c0, c1 = (box[:2] + box[2:]) / 2, (new[:2] + new[2:]) / 2
    s0, s1 = box[2:] - box[:2], new[2:] - new[:2]
    xr, pr = x, p
    for i in range(1, gap + 1):
        c = c0 + (c1 - c0) * i / gap
        s = s0 + (s1 - s0) * i / gap
        xr, pr = kf.predict(xr, pr, MODEL)
        xr, pr = kf.update(xr, pr, kf.xyxy_to_z(np.concatenate([c - s / 2, c + s / 2])[None]), MODEL)
    assert np.allclose(xo, xr[0]) and np.allclose(po, pr[0])
    assert abs(xo[0] - c1[0]) < 1.0                # ends at the new observation
    assert xo[4] < 1.5                             # the stop shows in the velocity (coasting keeps 3 px/frame)


@pytest.mark.parametrize("n", [0, 3])
def test_affine_identity_and_translation(n):
    rng = np.random.default_rng(1)
    x = rng.normal(size=(n, 7))
    p = np.broadcast_to(np.eye(7), (n, 7, 7)).copy()
    xi, pi = kf.affine_correct(x, p, np.eye(2), np.zeros(2))
    assert np.allclose(xi, x) and np.allclose(pi, p)
    xt, _ = kf.affine_correct(x, p, np.eye(2), np.array([5.0, -2.0]))
    assert np.allclose(xt[:, :2], x[:, :2] + [5.0, -2.0]) and np.allclose(xt[:, 2:], x[:, 2:])


def test_batched_reupdate_equals_one_by_one():
    rng = np.random.default_rng(5)
    n = 4
    b0 = np.column_stack([rng.uniform(0, 50, (n, 2)), np.zeros((n, 2))])
    b0[:, 2:] = b0[:, :2] + rng.uniform(10, 40, (n, 2))
    b1 = b0 + rng.normal(0, 5, (n, 4))
    b1[:, 2:] = np.maximum(b1[:, 2:], b1[:, :2] + 5)
    x, p = kf.initiate(kf.xyxy_to_z(b0), MODEL)
    gaps = np.array([2, 7, 1, 4])
    xb, pb = kf.reupdate(x, p, b0, b1, gaps, MODEL)
    for i in range(n):
        xi, pi = kf.reupdate(x[i:i + 1], p[i:i + 1], b0[i:i + 1], b1[i:i + 1], gaps[i:i + 1], MODEL)
        assert np.allclose(xb[i], xi[0]) and np.allclose(pb[i], pi[0])


def _fancy_predict(x, p):
    """kf.predict as it was written before the diagonal became a strided view (fancy-index add)."""
    x = x.copy()
    bad = x[:, 6] + x[:, 2] <= 0
    x[bad, 6] = 0.0
    x[:, 0:3] += x[:, 4:7]
    fpf = p.copy()
    fpf[:, 0:3, :] += p[:, 4:7, :]
    fpf[:, :, 0:3] += fpf[:, :, 4:7]
    fpf[:, np.arange(7), np.arange(7)] += MODEL.q
    return x, fpf


def _fancy_update(x, p, z):
    y = z - x[:, :4]
    hp = p[:, :4, :]
    s = hp[:, :, :4].copy()
    s[:, np.arange(4), np.arange(4)] += MODEL.r
    k = np.swapaxes(np.linalg.solve(s, hp), 1, 2)
    p_new = p - k @ hp
    return x + (k @ y[:, :, None])[:, :, 0], 0.5 * (p_new + np.swapaxes(p_new, 1, 2))


@pytest.mark.parametrize("n", [0, 1, 2, 3, 7])
def test_predict_update_diagonal_views_equal_fancy_index_bit_for_bit(n):
    rng = np.random.default_rng(10 + n)
    boxes = np.column_stack([rng.uniform(0, 1900, (n, 2)), np.zeros((n, 2))])
    boxes[:, 2:] = boxes[:, :2] + rng.uniform(5, 300, (n, 2))
    x, p = kf.initiate(kf.xyxy_to_z(boxes), MODEL)
    xr, pr = x.copy(), p.copy()
    for _ in range(4):
        zs = kf.xyxy_to_z(boxes + rng.normal(0, 3, boxes.shape))
        x, p = kf.update(*kf.predict(x, p, MODEL), zs, MODEL)
        xr, pr = _fancy_update(*_fancy_predict(xr, pr), zs)
        assert x.tobytes() == xr.tobytes() and p.tobytes() == pr.tobytes()
