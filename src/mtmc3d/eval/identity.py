"""Identity metrics (IDF1, IDP, IDR; Ristani et al. 2016) exactly as TrackEval 1.3.0 computes them.

TrackEval counts, per (gt id, tracker id), the frames where their similarity is ``>= threshold`` (0.5; no
eps here, unlike CLEAR), then solves a (n_gt + n_tr) square assignment whose cost is IDFN + IDFP. That
optimum equals ``IDFN = sum n_gt - M``, ``IDFP = sum n_tr - M`` with M the maximum-weight matching of the
co-occurrence counts, which is what we solve, component by component, on the (gt id x tracker id) graph.
IDF1 = IDTP / max(1, IDTP + 0.5 IDFP + 0.5 IDFN). Empty prediction / empty GT: TrackEval's early returns.
"""

from __future__ import annotations

import numpy as np

from mtmc3d.eval.hota import id_tables
from mtmc3d.eval.matching import max_weight_matching
from mtmc3d.eval.sequence import Sequence

INT_FIELDS = ("IDTP", "IDFN", "IDFP")
FLOAT_FIELDS = ("IDF1", "IDR", "IDP")


def final_fields(r: dict[str, float]) -> dict[str, float]:
    """IDR, IDP, IDF1 from the counts."""
    tp, fn, fp = r["IDTP"], r["IDFN"], r["IDFP"]
    r["IDR"] = tp / max(1.0, tp + fn)
    r["IDP"] = tp / max(1.0, tp + fp)
    r["IDF1"] = tp / max(1.0, tp + 0.5 * fp + 0.5 * fn)
    return r


def identity_sequence(seq: Sequence, threshold: float = 0.5) -> dict[str, float]:
    """Identity metrics of one sequence (as TrackEval's ``Identity().eval_sequence``)."""
    r = {k: 0.0 for k in INT_FIELDS + FLOAT_FIELDS}
    if seq.num_tr == 0:
        r["IDFN"] = float(seq.num_gt)
        return r
    if seq.num_gt == 0:
        r["IDFP"] = float(seq.num_tr)
        return r
    gi, ti, n_gid, n_tid = id_tables(seq)
    ok = seq.pair_sim >= threshold
    key = gi[seq.pair_gt[ok]] * n_tid + ti[seq.pair_tr[ok]]
    ukey, counts = np.unique(key, return_counts=True)
    rows, cols = ukey // n_tid, ukey % n_tid
    weight = counts.astype(np.float64)
    matched = max_weight_matching(rows, cols, weight, n_gid, n_tid)
    m = float(weight[matched].sum())
    r["IDTP"] = m
    r["IDFN"] = float(seq.num_gt) - m
    r["IDFP"] = float(seq.num_tr) - m
    return final_fields(r)


def combine_sequences(results: list[dict[str, float]]) -> dict[str, float]:
    """Sum the counts over sequences and recompute the ratios, as TrackEval does."""
    r = {k: float(sum(x[k] for x in results)) for k in INT_FIELDS}
    return final_fields(r)
