"""footprint_yaw: orientation of a not-yet-moved object from its cloud, matched to the prior's (w, l)."""

from __future__ import annotations

import numpy as np
import pytest

from mtmc3d.lift.footprint import AxisCalibration, Steadiness, footprint_yaw, principal_axes


def _faces(w: float, l: float, yaw: float, faces: str, n: int = 200, seed: int = 0) -> np.ndarray:
    """xy points on the visible side faces of a w x l box (w along local X) rotated by yaw: 'all' four
    sides, 'L' the +X and +Y sides, 'px' the +X side only (length l, a line), 'py' the +Y side (length w)."""
    rng = np.random.default_rng(seed)
    t = rng.uniform(-0.5, 0.5, n)
    sides = {"px": np.c_[np.full(n, w / 2), t * l], "py": np.c_[t * w, np.full(n, l / 2)],
             "mx": np.c_[np.full(n, -w / 2), t * l], "my": np.c_[t * w, np.full(n, -l / 2)]}
    pick = {"all": ["px", "py", "mx", "my"], "L": ["px", "py"], "px": ["px"], "py": ["py"]}[faces]
    local = np.concatenate([sides[k] for k in pick]) + rng.normal(0, 0.01, (n * len(pick), 2))
    c, s = np.cos(yaw), np.sin(yaw)
    return local @ np.array([[c, s], [-s, c]]) + [4.0, -2.0]


def _mod_pi(a: float) -> float:
    return abs((a + np.pi / 2) % np.pi - np.pi / 2)


@pytest.mark.parametrize("yaw", [0.0, 0.3, 1.2, -0.7, 2.5])
@pytest.mark.parametrize("faces", ["all", "L"])
@pytest.mark.parametrize("wl", [(1.16, 2.02), (2.02, 1.16)])  # both GT conventions of one forklift
def test_recovers_the_yaw_modulo_pi_in_the_priors_convention(yaw, faces, wl):
    got = footprint_yaw(_faces(wl[0], wl[1], yaw, faces), wl)
    assert got is not None
    assert _mod_pi(got - yaw) < np.radians(6)


def test_undecided_cases_return_none():
    assert footprint_yaw(np.zeros((0, 2)), (1.0, 2.0)) is None  # empty
    assert footprint_yaw(_faces(1.0, 2.0, 0.3, "all", n=3), (1.0, 2.0)) is None  # too few points
    assert footprint_yaw(_faces(0.6, 0.58, 0.3, "all"), (0.6, 0.58)) is None  # square prior
    # only the short face (1.16 m) seen: it fits along either side of the prior
    assert footprint_yaw(_faces(1.16, 2.02, 0.3, "py"), (1.16, 2.02)) is None
    # only the long face (2.02 m): longer than the short side, so it is the long one
    assert _mod_pi(footprint_yaw(_faces(1.16, 2.02, 0.3, "px"), (1.16, 2.02)) - 0.3) < np.radians(6)
    blob = np.random.default_rng(1).normal(0, 0.3, (400, 2))
    assert footprint_yaw(blob, (1.0, 2.0)) is None  # no orientation in the data
    assert footprint_yaw(_faces(1.0, 2.0, 0.3, "all"), (0.0, 2.0)) is None  # bad prior


def test_deterministic_and_ignores_non_finite_points():
    p = _faces(0.65, 1.43, 0.9, "L", n=2000)
    a = footprint_yaw(p, (1.43, 0.65))
    q = np.vstack([p, [[np.nan, 0.0]]])
    assert a == footprint_yaw(p, (1.43, 0.65)) == footprint_yaw(q, (1.43, 0.65))
    assert _mod_pi(a - (0.9 + np.pi / 2)) < np.radians(6)  # long side (1.43) along local X


def test_row_percentiles_equal_numpy_bit_for_bit():
    from mtmc3d.lift.footprint import percentiles_rows

    rng = np.random.default_rng(1)
    for n in (3, 4, 20, 21, 599, 600):
        for lo, hi in ((5, 95), (0, 100), (10, 90), (2.5, 97.5)):
            x = rng.normal(size=(7, n)) * rng.uniform(0.1, 100)
            np.testing.assert_array_equal(percentiles_rows(x, lo, hi), np.percentile(x, [lo, hi], axis=1))


def _clouds(seed: int, count: int) -> tuple[list[np.ndarray], np.ndarray]:
    """Faces of boxes, blobs, rounded (tied) coordinates, NaN rows, bad and square priors, 0..3000 points."""
    rng = np.random.default_rng(seed)
    clouds, wls = [], []
    for t in range(count):
        kind = t % 7
        wl = rng.uniform(0.3, 2.5, 2)
        n = int(rng.integers(0, 3000))
        p = _faces(wl[0], wl[1], rng.uniform(-3, 3), ["all", "L", "px", "py"][t % 4], n=max(n // 4, 1), seed=t)
        if kind == 0:
            wl[1] = wl[0] * 1.05
        elif kind == 1:
            p = rng.normal(0, 0.3, (n, 2))
        elif kind == 2 and p.shape[0]:
            p[rng.integers(0, p.shape[0], 5), t % 2] = np.nan
        elif kind == 3:
            p = np.round(p, 1)  # ties in every projection
        elif kind == 4:
            wl[t % 2] = 0.0 if t % 3 else np.nan
        elif kind == 5:
            p = p[: int(rng.integers(0, 30))]  # around min_points
        clouds.append(p)
        wls.append(wl)
    clouds += [np.zeros((0, 2)), np.array([[1.0, 2.0]]), np.full((50, 2), 3.0),
               np.tile([[0.0, 0.0], [1.0, 0.0]], (40, 1))]
    wls += [[1.0, 2.0]] * 4
    return clouds, np.array(wls)


def _bits(a: np.ndarray) -> np.ndarray:
    return np.where(np.isnan(a), np.nan, a).view(np.int64)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_footprint_yaws_equals_footprint_yaw_bit_for_bit(seed):
    from mtmc3d.lift.footprint import footprint_yaws
    from mtmc3d.lift.kernels import HAVE_NUMBA

    clouds, wls = _clouds(seed, 120)
    ref = np.array([np.nan if (g := footprint_yaw(p, w)) is None else g for p, w in zip(clouds, wls, strict=True)])
    assert np.isfinite(ref).sum() > 20 and np.isnan(ref).sum() > 20  # both outcomes are exercised
    np.testing.assert_array_equal(_bits(footprint_yaws(clouds, wls)), _bits(ref))
    assert footprint_yaws([], np.zeros((0, 2))).shape == (0,)
    if not HAVE_NUMBA:
        pytest.skip("numba not installed")
    np.testing.assert_array_equal(_bits(footprint_yaws(clouds, wls, compiled=True)), _bits(ref))
    assert footprint_yaws([], np.zeros((0, 2)), compiled=True).shape == (0,)


@pytest.mark.skipif(not __import__("mtmc3d.lift.kernels", fromlist=["HAVE_NUMBA"]).HAVE_NUMBA,
                    reason="numba not installed")
def test_kernel_helpers_equal_numpy():
    """The footprint kernel's parts: numpy's pairwise summation order, and the order statistics as
    ``np.partition`` gives them (heaps kept from one array to the next, ties)."""
    from mtmc3d.lift import kernels

    kernels.ensure_compiled()
    rng = np.random.default_rng(5)
    for n in (0, 1, 7, 8, 9, 127, 128, 129, 255, 256, 600, 1031, 5000):
        x = rng.normal(size=n) * 10.0 ** rng.uniform(-3, 3, n)
        assert kernels._pairwise_nb(x, 0, n) == np.add.reduce(x)
        assert kernels._pairwise_nb(np.r_[1.0, x], 1, n) == np.add.reduce(x)
    for n in (1, 2, 3, 4, 20, 21, 600):
        for lo, hi in ((5, 95), (0, 100), (50, 50), (10, 90)):
            virtual = (n - 1) * np.array([lo, hi]) / 100.0
            prev = np.floor(virtual).astype(np.int64)
            nxt = np.minimum(prev + 1, n - 1)
            k, m = nxt[0] + 1, n - prev[1]
            li, hi_ = np.arange(k), np.arange(m)
            inl, inh = np.arange(n) < k, np.arange(n) < m
            out = np.empty(4)
            for trial in range(5):  # the heaps carry over from one array to the next
                x = rng.normal(size=n) if trial % 2 else np.round(rng.normal(size=n), 0)
                kernels._order_stats_nb(x, n, prev, nxt, np.empty(k), li, np.empty(m), hi_, inl, inh, out)
                s = np.sort(x)
                np.testing.assert_array_equal(out, [s[prev[0]], s[nxt[0]], s[prev[1]], s[nxt[1]]])
                assert inl.sum() == k and inh.sum() == m


# ---------------------------------------------------------------------------------------- principal axes of blobs


def _blob(a: float, b: float, yaw: float, n: int = 400, seed: int = 0, z: float = 1.2) -> np.ndarray:
    """(n, 3) points filling an ellipse with semi-axes a (along yaw) and b, at height z: a body no rectangle
    fits."""
    rng = np.random.default_rng(seed)
    r, t = np.sqrt(rng.uniform(0, 1, n)), rng.uniform(0, 2 * np.pi, n)
    local = np.c_[a * r * np.cos(t), b * r * np.sin(t)]
    c, s = np.cos(yaw), np.sin(yaw)
    xy = local @ np.array([[c, s], [-s, c]]) + [3.0, 1.0]
    return np.c_[xy, np.full(n, z)]


@pytest.mark.parametrize("yaw", [0.0, 0.4, -1.1, 1.5])
def test_principal_axis_of_an_elongated_blob(yaw):
    got = principal_axes([_blob(0.3, 0.15, yaw)])[0]
    assert -np.pi / 2 <= got < np.pi / 2
    assert _mod_pi(got - yaw) < np.radians(3)


def test_principal_axis_is_nan_for_boxes_round_blobs_and_small_clouds():
    box = np.c_[_faces(1.0, 2.0, 0.3, "L"), np.ones(400)]  # a rectangle fits: footprint_yaw's case
    got = principal_axes([box, _blob(0.2, 0.19, 0.5), _blob(0.3, 0.1, 0.5, n=10)])
    assert np.isnan(got).all()


def test_principal_axis_ignores_points_below_min_z():
    torso = _blob(0.3, 0.15, 0.2, z=1.2)
    legs = _blob(0.6, 0.1, 1.4, n=1200, seed=1, z=0.3)  # a stride along another direction, below the hips
    cloud = np.concatenate([torso, legs])
    assert _mod_pi(principal_axes([cloud])[0] - 1.4) < np.radians(5)
    assert _mod_pi(principal_axes([cloud], min_z=[0.8])[0] - 0.2) < np.radians(3)


def test_axis_calibration_learns_the_side_of_the_box():
    cal = AxisCalibration(3, min_samples=5, min_agreement=0.4)
    assert np.array_equal(cal.offset([0, 1, 2]), [0.0, 0.0, 0.0])  # before evidence: the long side
    rng = np.random.default_rng(0)
    long_side = rng.uniform(-np.pi, np.pi, 8)
    tilt = rng.normal(0, np.radians(15), 8)  # tilted by view and gait, as moving walkers are
    cal.add(np.zeros(8, int), long_side + tilt, long_side)  # class 0: along its long side
    cal.add(np.ones(8, int), long_side + np.pi / 2 + tilt, long_side)  # class 1: across
    cal.add(np.full(8, 2), np.r_[long_side[:4], long_side[4:] + np.pi / 2], long_side)  # class 2: either
    cal.add([0], [np.nan], [0.0])  # no axis: not a sample
    got = cal.offset([0, 1, 2])
    assert got[0] == 0.0 and got[1] == np.pi / 2 and np.isnan(got[2])
    assert cal.count[0] == 8


def test_axis_calibration_without_the_long_side_assumption_waits_for_its_samples():
    cal = AxisCalibration(2, min_samples=3)
    assert cal.offset([0])[0] == 0.0 and np.isnan(cal.offset([0], assume_long_side=False)[0])
    cal.add([0, 0, 0], [0.5 + np.pi / 2] * 3, [0.5] * 3)  # all across the long side
    assert cal.offset([0], assume_long_side=False)[0] == pytest.approx(np.pi / 2)


def test_steadiness_prefers_the_estimate_that_changes_less_over_the_lag():
    """Track 1 turns slowly (both estimates see it); the first estimate swings +-15 deg on top, the second
    +-2 deg; changes are counted only `lag` to `3 lag` frames apart, per class, and decide from min_samples."""
    rng = np.random.default_rng(0)
    st = Steadiness(3, lag=4, min_samples=5)
    for f in range(0, 40):
        true = 0.01 * f
        st.add(f, [1, 2], [1, 2], [true + np.radians(15) * rng.choice([-1, 1]), true],
               [true + np.radians(2) * rng.standard_normal(), true + np.radians(15) * rng.choice([-1, 1])])
        if f == 12:
            assert not st.second_steadier([1]).any()  # 3 changes (frames 4, 8, 12): too few yet
    assert st.count[1] == 9 and st.count[0] == 0
    assert st.second_steadier([1, 2, 0]).tolist() == [True, False, False]
    st.add(100, [1], [1], [np.nan], [0.0])  # non-finite pairs are skipped
    assert st.count[1] == 9
