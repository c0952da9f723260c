"""Hand-computed HOTA / CLEAR / Identity on toy sequences (no TrackEval needed)."""

from __future__ import annotations

import numpy as np
import pytest

from mtmc3d.eval.clear import clear_sequence
from mtmc3d.eval.hota import ALPHAS, hota_sequence
from mtmc3d.eval.identity import identity_sequence
from mtmc3d.eval.sequence import Sequence


def seq(gt: list[list[int]], tr: list[list[int]], sims: list[list[list[float]]]) -> Sequence:
    return Sequence.from_dense(gt, tr, [np.asarray(s, dtype=float).reshape(len(g), len(t))
                                        for g, t, s in zip(gt, tr, sims, strict=True)])


def test_perfect():
    s = seq([[0, 1]] * 4, [[0, 1]] * 4, [[[1, 0], [0, 1]]] * 4)
    h = hota_sequence(s).summary()
    for k in ("HOTA", "DetA", "AssA", "LocA", "DetRe", "DetPr", "AssRe", "AssPr"):
        assert h[k] == pytest.approx(1.0)
    c = clear_sequence(s)
    assert (c["MOTA"], c["MOTP"], c["IDSW"], c["MT"]) == (1.0, 1.0, 0.0, 2.0)
    assert identity_sequence(s)["IDF1"] == 1.0


def test_one_id_switch():
    # one object over 4 frames; tracker id 0 for 2 frames then id 1 for 2 frames, all IoU 1
    s = seq([[0]] * 4, [[0], [0], [1], [1]], [[[1.0]]] * 4)
    h = hota_sequence(s)
    # TP = 4 at every alpha; per match the Jaccard of (gt 0, tr k) is 2 / (4 + 2 - 2) = 0.5
    np.testing.assert_allclose(h["DetA"], 1.0)
    np.testing.assert_allclose(h["AssA"], 0.5)
    np.testing.assert_allclose(h["HOTA"], np.sqrt(0.5))
    np.testing.assert_allclose(h["AssRe"], 0.5)
    np.testing.assert_allclose(h["AssPr"], 1.0)
    c = clear_sequence(s)
    assert c["IDSW"] == 1.0 and c["MOTA"] == pytest.approx(0.75)
    i = identity_sequence(s)
    assert (i["IDTP"], i["IDFN"], i["IDFP"]) == (2.0, 2.0, 2.0) and i["IDF1"] == pytest.approx(0.5)


def test_missed_object():
    # two objects for 5 frames, the second is never predicted
    s = seq([[0, 1]] * 5, [[0]] * 5, [[[1.0], [0.0]]] * 5)
    h = hota_sequence(s).summary()
    assert h["DetA"] == pytest.approx(0.5)  # TP 5 / (5 + FN 5)
    assert h["AssA"] == pytest.approx(1.0)
    assert h["HOTA"] == pytest.approx(np.sqrt(0.5))
    assert h["DetRe"] == pytest.approx(0.5) and h["DetPr"] == pytest.approx(1.0)
    c = clear_sequence(s)
    assert (c["CLR_FN"], c["MT"], c["ML"], c["MOTA"]) == (5.0, 1.0, 1.0, 0.5)


def test_shifted_box():
    # every match has similarity 0.6: TP for alphas <= 0.6, nothing above
    s = seq([[0]] * 3, [[0]] * 3, [[[0.6]]] * 3)
    h = hota_sequence(s)
    tp_alphas = ALPHAS <= 0.6 + 1e-12
    np.testing.assert_allclose(h["DetA"], np.where(tp_alphas, 1.0, 0.0))
    np.testing.assert_allclose(h["LocA"], np.where(tp_alphas, 0.6, 1.0))  # TrackEval's 1e-10/1e-10 quirk
    n = int(tp_alphas.sum())
    assert n == 12
    assert hota_sequence(s).summary()["HOTA"] == pytest.approx(n / 19)
    assert clear_sequence(s)["MOTP"] == pytest.approx(0.6)


@pytest.mark.parametrize("gt,tr,field,value", [
    ([[], []], [[], []], "HOTA_FN", 0.0),
    ([[0], [0]], [[], []], "HOTA_FN", 2.0),
    ([[], []], [[3], [3]], "HOTA_FP", 2.0),
])
def test_empty_sides(gt, tr, field, value):
    s = seq(gt, tr, [np.zeros((len(g), len(t))) for g, t in zip(gt, tr, strict=True)])
    h = hota_sequence(s)
    np.testing.assert_allclose(h[field], value)
    np.testing.assert_allclose(h["HOTA"], 0.0)
    np.testing.assert_allclose(h["LocA"], 1.0)


def test_duplicate_ids_are_reported():
    from mtmc3d.core.errors import SceneFormatError

    s = seq([[0, 0]], [[1]], [[[1.0], [0.5]]])
    with pytest.raises(SceneFormatError, match=r"row 0 \(frame 0, id 0\), row 1"):
        s.check_unique_ids("toy")
