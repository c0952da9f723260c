"""CLEAR MOT metrics (MOTA, MOTP, IDSW, MT/PT/ML, Frag, ...) exactly as TrackEval 1.3.0 computes them.

TrackEval's definition, on one sequence with similarity threshold ``thr`` (0.5 by default):

- per frame with GT and predictions, a Hungarian assignment maximising ``1000 * continues + S`` where
  ``continues`` marks the tracker id matched to that GT id in the *previous evaluated frame* and scores with
  ``S < thr - eps`` are 0; assigned pairs with score > eps are matches. (Quirk kept: frames without GT or
  without predictions do not reset the "previous frame" memory.)
- IDSW: a match whose tracker id differs from the last tracker id ever matched to that GT id;
- Frag: per GT id, the number of match runs over evaluated frames minus one;
- MT / PT / ML: GT ids tracked in > 80 %, >= 20 %, < 20 % of their frames;
- MOTA = (TP - FP - IDSW) / max(1, TP + FN), MOTP = sum S over matches / max(1, TP), and the derived ratios.
- Empty prediction or empty GT: TrackEval's early returns (e.g. ML = number of GT ids, MLR = 1).

Vectorised: the continuation term only matters where a GT row or a prediction has two candidate pairs, so
single-pair components are matched up front and only ambiguous components are solved, in frame order.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from mtmc3d.eval.hota import EPS, id_tables
from mtmc3d.eval.matching import components, solve_component, split_trivial
from mtmc3d.eval.sequence import Sequence

INT_FIELDS = ("CLR_TP", "CLR_FN", "CLR_FP", "IDSW", "MT", "PT", "ML", "Frag", "CLR_Frames")
FLOAT_FIELDS = ("MOTA", "MOTP", "MODA", "CLR_Re", "CLR_Pr", "MTR", "PTR", "MLR", "sMOTA", "CLR_F1",
                "FP_per_frame", "MOTAL", "MOTP_sum")


def final_fields(r: dict[str, float]) -> dict[str, float]:
    """Derived CLEAR ratios from the counts (TrackEval's ``_compute_final_fields``)."""
    tp, fn, fp, idsw = r["CLR_TP"], r["CLR_FN"], r["CLR_FP"], r["IDSW"]
    n_ids = r["MT"] + r["ML"] + r["PT"]
    r["MTR"] = r["MT"] / max(1.0, n_ids)
    r["MLR"] = r["ML"] / max(1.0, n_ids)
    r["PTR"] = r["PT"] / max(1.0, n_ids)
    r["CLR_Re"] = tp / max(1.0, tp + fn)
    r["CLR_Pr"] = tp / max(1.0, tp + fp)
    r["MODA"] = (tp - fp) / max(1.0, tp + fn)
    r["MOTA"] = (tp - fp - idsw) / max(1.0, tp + fn)
    r["MOTP"] = r["MOTP_sum"] / max(1.0, tp)
    r["sMOTA"] = (r["MOTP_sum"] - fp - idsw) / max(1.0, tp + fn)
    r["CLR_F1"] = tp / max(1.0, tp + 0.5 * fn + 0.5 * fp)
    r["FP_per_frame"] = fp / max(1.0, r["CLR_Frames"])
    safe_log = float(np.log10(idsw)) if idsw > 0 else float(idsw)
    r["MOTAL"] = (tp - fp - safe_log) / max(1.0, tp + fn)
    return r


def _empty() -> dict[str, float]:
    return {k: 0.0 for k in INT_FIELDS + FLOAT_FIELDS}


def clear_matches(seq: Sequence, threshold: float = 0.5) -> npt.NDArray[np.bool_]:
    """CLEAR's per-frame matching: a mask over ``seq``'s pairs (``pair_gt``, ``pair_tr``) of the matched ones.

    Per frame, the Hungarian assignment maximising ``1000 * continues + S`` over pairs with
    ``S >= threshold - eps`` (see module docstring); each GT row and each prediction is in at most one match.
    """
    out = np.zeros(seq.pair_sim.shape[0], dtype=bool)
    if seq.num_tr == 0 or seq.num_gt == 0:
        return out
    gi, ti, n_gid, _ = id_tables(seq)
    cand = np.nonzero(seq.pair_sim >= threshold - EPS)[0]
    pg, pt, sim = seq.pair_gt[cand], seq.pair_tr[cand], seq.pair_sim[cand]
    time = seq.gt_time[pg]
    # evaluated ("active") frames: frames with both GT and predictions, numbered consecutively
    active = np.intersect1d(np.unique(seq.gt_time), np.unique(seq.tr_time))
    act_of = np.searchsorted(active, time)

    trivial, label = split_trivial(pg, pt, seq.num_gt, seq.num_tr)
    matched = trivial.copy()
    # key (active frame, gt id) -> tracker id of matches found so far, for the continuation bonus
    known_key = act_of[trivial] * n_gid + gi[pg[trivial]]
    order = np.argsort(known_key)
    known_key, known_tid = known_key[order], ti[pt[trivial]][order]
    solved: dict[int, int] = {}
    for comp in components(label, order_key=time):
        a = int(act_of[comp[0]])
        g_ids = gi[pg[comp]]
        prev = np.full(comp.size, -1, dtype=np.int64)
        if a > 0:
            k = (a - 1) * n_gid + g_ids
            if known_key.size:
                pos = np.minimum(np.searchsorted(known_key, k), known_key.size - 1)
                found = known_key[pos] == k
                prev[found] = known_tid[pos[found]]
            for i, kk in enumerate(k):
                if int(kk) in solved:
                    prev[i] = solved[int(kk)]
        score = 1000.0 * (ti[pt[comp]] == prev) + sim[comp]
        m = solve_component(pg[comp], pt[comp], score)
        matched[comp[m]] = True
        for kk, tid in zip(a * n_gid + g_ids[m], ti[pt[comp[m]]], strict=True):
            solved[int(kk)] = int(tid)

    out[cand[matched]] = True
    return out


def clear_sequence(seq: Sequence, threshold: float = 0.5) -> dict[str, float]:
    """CLEAR metrics of one sequence (values as TrackEval's ``CLEAR().eval_sequence``; ratios in [0, 1])."""
    r = _empty()
    gi, ti, n_gid, _ = id_tables(seq)
    if seq.num_tr == 0:
        r["CLR_FN"] = float(seq.num_gt)
        r["ML"] = float(n_gid)
        r["MLR"] = 1.0
        return r
    if seq.num_gt == 0:
        r["CLR_FP"] = float(seq.num_tr)
        r["MLR"] = 1.0
        return r

    hit = np.flatnonzero(clear_matches(seq, threshold))
    pg, pt = seq.pair_gt[hit], seq.pair_tr[hit]
    active = np.intersect1d(np.unique(seq.gt_time), np.unique(seq.tr_time))
    mg, mt, ms, ma = gi[pg], ti[pt], seq.pair_sim[hit], np.searchsorted(active, seq.gt_time[pg])
    n_match = mg.size
    r["CLR_TP"] = float(n_match)
    r["CLR_FN"] = float(seq.num_gt - n_match)
    r["CLR_FP"] = float(seq.num_tr - n_match)
    r["MOTP_sum"] = float(np.sum(ms))
    # IDSW and Frag from the matches of each GT id in time order
    o = np.lexsort((ma, mg))
    mg, mt, ma = mg[o], mt[o], ma[o]
    same_g = np.zeros(n_match, dtype=bool)
    same_g[1:] = mg[1:] == mg[:-1]
    r["IDSW"] = float(np.sum(same_g[1:] & (mt[1:] != mt[:-1]))) if n_match > 1 else 0.0
    run_start = ~same_g.copy()
    run_start[1:] |= same_g[1:] & (ma[1:] != ma[:-1] + 1)
    frag_count = np.bincount(mg[run_start], minlength=n_gid)
    r["Frag"] = float(np.sum(frag_count[frag_count > 0] - 1))
    # MT / PT / ML
    gt_count = np.bincount(gi, minlength=n_gid)
    matched_count = np.bincount(mg, minlength=n_gid)
    ratio = matched_count[gt_count > 0] / gt_count[gt_count > 0]
    r["MT"] = float(np.sum(ratio > 0.8))
    r["PT"] = float(np.sum(ratio >= 0.2) - r["MT"])
    r["ML"] = float(n_gid - r["MT"] - r["PT"])
    r["CLR_Frames"] = float(seq.num_timesteps)
    return final_fields(r)


def combine_sequences(results: list[dict[str, float]]) -> dict[str, float]:
    """Sum the counts (and MOTP_sum) over sequences and recompute the ratios, as TrackEval does."""
    r = _empty()
    for k in (*INT_FIELDS, "MOTP_sum"):
        r[k] = float(sum(x[k] for x in results))
    return final_fields(r)

