"""HOTA (Luiten et al., IJCV 2021) exactly as TrackEval 1.3.0 computes it, vectorised over frames.

Definition followed (TrackEval ``metrics/hota.py``), on one sequence:

1. Global alignment: for every frame, ``sim_iou = S / (rowsum + colsum - S)`` (0 where the denominator is
   <= eps), accumulated per (gt id, tracker id) into ``potential``; ``A = potential / (n_gt(id) +
   n_tr(id) - potential)``.
2. Per frame, the Hungarian assignment maximising ``A * S``; for each alpha in ``0.05:0.05:0.95``
   (``np.arange(0.05, 0.99, 0.05)``) a matched pair counts as TP if ``S >= alpha - eps``.
3. DetA = TP / max(1, TP + FN + FP), DetRe, DetPr likewise; AssA = sum over TPs of the per-id-pair Jaccard
   ``c / max(1, n_gt + n_tr - c)`` divided by max(1, TP) (AssRe, AssPr with n_gt, n_tr); LocA =
   max(1e-10, sum S over TPs) / max(1e-10, TP); HOTA = sqrt(DetA * AssA), OWTA = sqrt(DetRe * AssA).
4. Quirk kept: an empty prediction (or empty GT) returns zeros everywhere except FN (FP) counts and
   LocA = 1, without computing the derived fields.

Implementation: the sequence is sparse (:mod:`mtmc3d.eval.sequence`); step 1 is ``bincount`` over pairs and
``np.unique`` over (gt id, tracker id) keys; step 2 is :func:`mtmc3d.eval.matching.max_weight_matching`
(single-pair components matched without a solver); step 3 is a (19, matches) boolean table. Complexity
O(P log P) for P positive pairs plus one small Hungarian per ambiguous component (speed: docs/benchmarks/eval.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from mtmc3d.core.types import FloatArray
from mtmc3d.eval.matching import max_weight_matching
from mtmc3d.eval.sequence import Sequence

EPS = float(np.finfo("float").eps)
#: TrackEval's localisation thresholds (19 values, 0.05 .. 0.95).
ALPHAS: FloatArray = np.arange(0.05, 0.99, 0.05)

ARRAY_FIELDS = ("HOTA", "DetA", "AssA", "DetRe", "DetPr", "AssRe", "AssPr", "LocA", "OWTA")
COUNT_FIELDS = ("HOTA_TP", "HOTA_FN", "HOTA_FP")


@dataclass
class HotaResult:
    """Per-alpha HOTA curves of one sequence (or a combination of sequences).

    Every attribute in :data:`ARRAY_FIELDS` / :data:`COUNT_FIELDS` is a (19,) array over :data:`ALPHAS`;
    :meth:`summary` gives the alpha-averaged values (the numbers leaderboards print, in [0, 1]).
    """

    curves: dict[str, FloatArray] = field(default_factory=dict)

    def __getitem__(self, name: str) -> FloatArray:
        return self.curves[name]

    def summary(self) -> dict[str, float]:
        """Alpha-averaged value of every curve, plus ``HOTA(0)``, ``LocA(0)``, ``HOTALocA(0)``."""
        out = {k: float(np.mean(self.curves[k])) for k in ARRAY_FIELDS}
        out["HOTA(0)"] = float(self.curves["HOTA"][0])
        out["LocA(0)"] = float(self.curves["LocA"][0])
        out["HOTALocA(0)"] = out["HOTA(0)"] * out["LocA(0)"]
        return out


def _zeros() -> dict[str, FloatArray]:
    return {k: np.zeros(ALPHAS.size) for k in ARRAY_FIELDS + COUNT_FIELDS}


def _final_fields(c: dict[str, FloatArray]) -> dict[str, FloatArray]:
    tp, fn, fp = c["HOTA_TP"], c["HOTA_FN"], c["HOTA_FP"]
    c["DetRe"] = tp / np.maximum(1, tp + fn)
    c["DetPr"] = tp / np.maximum(1, tp + fp)
    c["DetA"] = tp / np.maximum(1, tp + fn + fp)
    c["HOTA"] = np.sqrt(c["DetA"] * c["AssA"])
    c["OWTA"] = np.sqrt(c["DetRe"] * c["AssA"])
    return c


def id_tables(seq: Sequence) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64], int, int]:
    """Contiguous relabelling of the GT and tracker ids: ``(gt_idx (G,), tr_idx (T,), n_gt_ids, n_tr_ids)``."""
    _, gi = np.unique(seq.gt_id, return_inverse=True)
    _, ti = np.unique(seq.tr_id, return_inverse=True)
    n_g = int(gi.max(initial=-1)) + 1
    n_t = int(ti.max(initial=-1)) + 1
    return gi.astype(np.int64), ti.astype(np.int64), n_g, n_t


def hota_sequence(seq: Sequence) -> HotaResult:
    """HOTA curves of one sequence, equal to TrackEval's ``HOTA().eval_sequence`` (see module docstring)."""
    c = _zeros()
    n_gt, n_tr = seq.num_gt, seq.num_tr
    if n_tr == 0 or n_gt == 0:
        if n_tr == 0:
            c["HOTA_FN"][:] = n_gt
        else:
            c["HOTA_FP"][:] = n_tr
        c["LocA"][:] = 1.0
        return HotaResult(c)

    gi, ti, n_gid, n_tid = id_tables(seq)
    gt_count = np.bincount(gi, minlength=n_gid).astype(np.float64)
    tr_count = np.bincount(ti, minlength=n_tid).astype(np.float64)
    pg, pt, sim = seq.pair_gt, seq.pair_tr, seq.pair_sim

    # 1. global alignment score per (gt id, tracker id)
    rowsum = np.bincount(pg, weights=sim, minlength=n_gt)
    colsum = np.bincount(pt, weights=sim, minlength=n_tr)
    denom = rowsum[pg] + colsum[pt] - sim
    sim_iou = np.zeros_like(sim)
    ok = denom > 0 + EPS
    sim_iou[ok] = sim[ok] / denom[ok]
    key = gi[pg] * n_tid + ti[pt]
    ukey, kinv = np.unique(key, return_inverse=True)
    potential = np.bincount(kinv, weights=sim_iou, minlength=ukey.size)
    ug, ut = ukey // n_tid, ukey % n_tid
    align = potential / (gt_count[ug] + tr_count[ut] - potential)

    # 2. per-frame Hungarian on alignment-weighted similarity (rows are unique per frame -> global rows)
    score = align[kinv] * sim
    matched = max_weight_matching(pg, pt, score, n_gt, n_tr)
    msim = sim[matched]
    mkey = kinv[matched]

    # 3. per-alpha counts and association scores
    is_tp = msim[None, :] >= ALPHAS[:, None] - EPS  # (19, M)
    tp = is_tp.sum(axis=1).astype(np.float64)
    c["HOTA_TP"] = tp
    c["HOTA_FN"] = n_gt - tp
    c["HOTA_FP"] = n_tr - tp
    loc = (is_tp * msim[None, :]).sum(axis=1)
    gcu, tcu = gt_count[ug], tr_count[ut]
    for a in range(ALPHAS.size):
        mc = np.bincount(mkey[is_tp[a]], minlength=ukey.size).astype(np.float64)
        denom_tp = np.maximum(1, tp[a])
        c["AssA"][a] = np.sum(mc * (mc / np.maximum(1, gcu + tcu - mc))) / denom_tp
        c["AssRe"][a] = np.sum(mc * (mc / np.maximum(1, gcu))) / denom_tp
        c["AssPr"][a] = np.sum(mc * (mc / np.maximum(1, tcu))) / denom_tp
    c["LocA"] = np.maximum(1e-10, loc) / np.maximum(1e-10, tp)
    return HotaResult(_final_fields(c))


def combine_sequences(results: list[HotaResult]) -> HotaResult:
    """TrackEval's ``combine_sequences``: sum counts, TP-weighted AssA/AssRe/AssPr/LocA, recompute the rest."""
    c = _zeros()
    if not results:
        return HotaResult(_final_fields(c))
    for k in COUNT_FIELDS:
        c[k] = np.sum([r[k] for r in results], axis=0)
    tp = c["HOTA_TP"]
    for k in ("AssRe", "AssPr", "AssA"):
        c[k] = np.sum([r[k] * r["HOTA_TP"] for r in results], axis=0) / np.maximum(1.0, tp)
    loc = np.sum([r["LocA"] * r["HOTA_TP"] for r in results], axis=0)
    c["LocA"] = np.maximum(1e-10, loc) / np.maximum(1e-10, tp)
    return HotaResult(_final_fields(c))
