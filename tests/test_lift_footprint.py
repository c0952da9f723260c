"""footprint_yaw: orientation of a not-yet-moved object from its cloud, matched to the prior's (w, l)."""

from __future__ import annotations

import numpy as np
import pytest

from mtmc3d.lift.footprint import footprint_yaw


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
