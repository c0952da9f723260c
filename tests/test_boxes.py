"""Rotated 3D boxes: exact intersection against shapely, IoU / IoA identities, degenerate cases."""

from __future__ import annotations

import numpy as np
import pytest

from mtmc3d.core.types import Boxes3D
from mtmc3d.geometry import boxes as B

shapely = pytest.importorskip("shapely")
from shapely.geometry import Polygon  # noqa: E402


def _random_boxes(rng: np.random.Generator, n: int, spread: float = 1.5) -> tuple[np.ndarray, ...]:
    c = np.c_[rng.uniform(-spread, spread, (n, 2)), rng.uniform(0.2, 1.2, n)]
    s = rng.uniform(0.05, 2.0, (n, 3))
    y = rng.uniform(-np.pi * 2, np.pi * 2, n)
    return c, s, y


def _shapely_volume(ca, sa, ya, cb, sb, yb) -> np.ndarray:
    pa = B.corners_bev(ca[:, :2], sa[:, :2], ya)
    pb = B.corners_bev(cb[:, :2], sb[:, :2], yb)
    out = np.zeros((len(ca), len(cb)))
    for i in range(len(ca)):
        for j in range(len(cb)):
            area = Polygon(pa[i]).intersection(Polygon(pb[j])).area
            dz = min(ca[i, 2] + sa[i, 2] / 2, cb[j, 2] + sb[j, 2] / 2) - max(ca[i, 2] - sa[i, 2] / 2,
                                                                            cb[j, 2] - sb[j, 2] / 2)
            out[i, j] = area * max(dz, 0.0)
    return out


def test_corners_ccw_and_extent():
    corners = B.corners_bev([[1.0, 2.0]], [[2.0, 4.0]], [np.pi / 2])[0]
    # local X (w = 2) now points along world +y
    np.testing.assert_allclose(corners, [[3, 3], [-1, 3], [-1, 1], [3, 1]], atol=1e-12)
    x, y = corners[:, 0], corners[:, 1]
    assert 0.5 * np.sum(x * np.roll(y, -1) - y * np.roll(x, -1)) == pytest.approx(8.0)


@pytest.mark.parametrize("seed", range(4))
def test_intersection_volume_matches_shapely(seed):
    rng = np.random.default_rng(seed)
    ca, sa, ya = _random_boxes(rng, 30)
    cb, sb, yb = _random_boxes(rng, 25)
    # degenerate configurations: identical boxes, same yaw shifted along an axis, shared edges
    cb[:5], sb[:5], yb[:5] = ca[:5], sa[:5], ya[:5]
    cb[5:10], sb[5:10], yb[5:10] = ca[5:10] + np.array([0.3, 0, 0]), sa[5:10], ya[5:10]
    yb[10:15] = ya[10:15] + np.pi / 2
    got = B.intersection_volume_arrays(ca, sa, ya, cb, sb, yb)
    ref = _shapely_volume(ca, sa, ya, cb, sb, yb)
    np.testing.assert_allclose(got, ref, atol=1e-9, rtol=0)


def test_pairs_kernel_matches_shapely_many_pairs():
    rng = np.random.default_rng(7)
    p = 2000
    ca, sa, ya = _random_boxes(rng, p, spread=0.7)
    cb, sb, yb = _random_boxes(rng, p, spread=0.7)
    sb[:200], yb[:200] = sa[:200], ya[:200] + np.pi  # same rectangle, flipped heading
    cb[:100] = ca[:100]
    pa = B.corners_bev(ca[:, :2], sa[:, :2], ya)
    pb = B.corners_bev(cb[:, :2], sb[:, :2], yb)
    got = B.convex_intersection_area(pa, pb)
    ref = np.array([Polygon(pa[i]).intersection(Polygon(pb[i])).area for i in range(p)])
    np.testing.assert_allclose(got, ref, atol=1e-9, rtol=0)


def _boxes(c, s, y) -> Boxes3D:
    return Boxes3D(centre=c, size=s, yaw=y, class_id=np.zeros(len(c), dtype=np.int64))


def test_iou_ioa_identities():
    rng = np.random.default_rng(3)
    a = _boxes(*_random_boxes(rng, 12))
    iou = B.iou_3d(a, a)
    np.testing.assert_allclose(np.diag(iou), 1.0, atol=1e-12)
    np.testing.assert_allclose(iou, iou.T, atol=1e-12)
    ioa = B.ioa_3d(a, a)
    assert np.all(ioa >= iou - 1e-12)
    inter = B.intersection_volume(a, a)
    va = a.volume
    np.testing.assert_allclose(iou, inter / (va[:, None] + va[None, :] - inter), atol=1e-12)
    np.testing.assert_allclose(ioa, inter / np.minimum(va[:, None], va[None, :]), atol=1e-12)


def test_hand_values():
    a = _boxes([[0, 0, 1]], [[2, 2, 2]], [0.0])
    # shifted by half a width along x: intersection 1 x 2 x 2 = 4, union 12
    b = _boxes([[1, 0, 1]], [[2, 2, 2]], [0.0])
    assert B.iou_3d(a, b)[0, 0] == pytest.approx(4 / 12)
    assert B.ioa_3d(a, b)[0, 0] == pytest.approx(0.5)
    # a small box inside a big one: IoA 1
    c = _boxes([[0, 0, 1]], [[0.5, 0.5, 0.5]], [0.3])
    assert B.ioa_3d(a, c)[0, 0] == pytest.approx(1.0)
    assert B.iou_3d(a, c)[0, 0] == pytest.approx(0.125 / 8)
    # rotated by 45 deg: square of side 2 against its rotated copy -> octagon area 8 (sqrt2 - 1)
    d = _boxes([[0, 0, 1]], [[2, 2, 2]], [np.pi / 4])
    assert B.intersection_volume(a, d)[0, 0] == pytest.approx(8 * (np.sqrt(2) - 1) * 2)
    # stacked vertically, touching: no overlap
    e = _boxes([[0, 0, 3]], [[2, 2, 2]], [0.0])
    assert B.iou_3d(a, e)[0, 0] == 0.0
    # BEV IoU ignores z
    assert B.iou_bev(a, e)[0, 0] == pytest.approx(1.0)


@pytest.mark.parametrize("n,m", [(0, 0), (0, 3), (4, 0), (1, 1)])
def test_shapes_including_empty(n, m):
    rng = np.random.default_rng(0)
    a = _boxes(*_random_boxes(rng, n))
    b = _boxes(*_random_boxes(rng, m))
    for fn in (B.iou_3d, B.ioa_3d, B.intersection_volume, B.iou_bev):
        assert fn(a, b).shape == (n, m)
    assert B.iou_2d_xyxy(np.zeros((n, 4)), np.zeros((m, 4))).shape == (n, m)


def test_degenerate_and_bad_sizes():
    z = _boxes([[0, 0, 1]], [[0, 2, 2]], [0.0])
    assert B.iou_3d(z, z)[0, 0] == 0.0
    with pytest.raises(ValueError, match="negative"):
        B.iou_3d_arrays([[0, 0, 0]], [[-1, 1, 1]], [0], [[0, 0, 0]], [[1, 1, 1]], [0])


def test_iou_2d_xyxy_trackeval_conventions():
    a = np.array([[0, 0, 10, 10], [0, 0, 0, 5]], dtype=float)
    b = np.array([[5, 0, 15, 10], [0, 0, 10, 10]], dtype=float)
    iou = B.iou_2d_xyxy(a, b)
    np.testing.assert_allclose(iou[0], [50 / 150, 1.0])
    np.testing.assert_allclose(iou[1], [0.0, 0.0])  # zero-area box


def test_grid_aligned_degenerate_configurations_match_shapely():
    """Centres on a 0.25 m grid, sizes in 0.25 m steps, yaw in 45 deg steps: many shared edges and corners."""
    rng = np.random.default_rng(11)
    p = 3000
    ca = rng.integers(-4, 5, (p, 2)) * 0.25
    cb = rng.integers(-4, 5, (p, 2)) * 0.25
    sa = rng.integers(1, 8, (p, 2)) * 0.25
    sb = rng.integers(1, 8, (p, 2)) * 0.25
    ya = rng.integers(-8, 8, p) * np.pi / 4
    yb = rng.integers(-8, 8, p) * np.pi / 4
    pa, pb = B.corners_bev(ca, sa, ya), B.corners_bev(cb, sb, yb)
    got = B.convex_intersection_area(pa, pb)
    ref = np.array([Polygon(pa[i]).intersection(Polygon(pb[i])).area for i in range(p)])
    np.testing.assert_allclose(got, ref, atol=1e-9, rtol=0)
