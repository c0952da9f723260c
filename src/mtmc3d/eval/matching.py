"""Maximum-weight bipartite matching of sparse pair lists, split into connected components.

Per-frame Hungarian matching (as TrackEval runs ``linear_sum_assignment`` on every frame's score matrix)
decomposes exactly over the connected components of the graph of positive-score pairs: a component that is a
single pair is matched without any solver (the common case in tracking: one prediction near one object),
and only the remaining components go through :func:`scipy.optimize.linear_sum_assignment`, each on its own
small dense matrix. Components never span frames because pairs only link rows of one frame.

Complexity: O(P) numpy work for P pairs, plus one small Hungarian per non-trivial component.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import numpy.typing as npt
from scipy.optimize import linear_sum_assignment
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from mtmc3d.core.types import BoolArray, IntArray


def split_trivial(rows: IntArray, cols: IntArray, n_rows: int, n_cols: int) -> tuple[BoolArray, IntArray]:
    """Classify pairs: ``trivial`` (the only pair of both its row and its column) and component labels.

    Returns ``(trivial (P,), label (P,))``; labels are only meaningful for non-trivial pairs (-1 for
    trivial ones) and number the connected components of the non-trivial pairs.
    """
    p = rows.shape[0]
    if p == 0:
        return np.zeros(0, dtype=bool), np.zeros(0, dtype=np.int64)
    rdeg = np.bincount(rows, minlength=n_rows)
    cdeg = np.bincount(cols, minlength=n_cols)
    trivial = (rdeg[rows] == 1) & (cdeg[cols] == 1)
    label = np.full(p, -1, dtype=np.int64)
    rest = np.nonzero(~trivial)[0]
    if rest.size:
        ur, ri = np.unique(rows[rest], return_inverse=True)
        uc, ci = np.unique(cols[rest], return_inverse=True)
        n = ur.size + uc.size
        graph = coo_matrix((np.ones(rest.size), (ri, ur.size + ci)), shape=(n, n))
        _, comp = connected_components(graph, directed=False)
        label[rest] = comp[ri]
    return trivial, label


def components(label: IntArray, order_key: IntArray | None = None) -> Iterator[IntArray]:
    """Yield the pair indices of each component (label >= 0), ordered by ``order_key`` of its first pair."""
    idx = np.nonzero(label >= 0)[0]
    if idx.size == 0:
        return
    srt = idx[np.argsort(label[idx], kind="stable")]
    _, starts = np.unique(label[srt], return_index=True)
    ends = np.append(starts[1:], srt.size)
    groups = [srt[s:e] for s, e in zip(starts, ends, strict=True)]
    if order_key is not None:
        firsts = np.array([order_key[g].min() for g in groups])
        groups = [groups[i] for i in np.argsort(firsts, kind="stable")]
    yield from groups


def solve_component(rows: IntArray, cols: IntArray, score: npt.NDArray[np.float64]) -> BoolArray:
    """Max-score assignment within one component; returns a mask over its pairs of the matched ones.

    Pairs matched with score <= 0 are not returned as matched.
    """
    ur, ri = np.unique(rows, return_inverse=True)
    uc, ci = np.unique(cols, return_inverse=True)
    mat = np.zeros((ur.size, uc.size))
    mat[ri, ci] = score
    mr, mc = linear_sum_assignment(-mat)
    hit = np.zeros((ur.size, uc.size), dtype=bool)
    hit[mr, mc] = True
    return hit[ri, ci] & (score > 0)


def max_weight_matching(rows: IntArray, cols: IntArray, score: npt.NDArray[np.float64], n_rows: int,
                        n_cols: int) -> BoolArray:
    """Mask of the pairs in a maximum-score one-to-one matching (pairs with score <= 0 are ignored)."""
    matched = np.zeros(rows.shape[0], dtype=bool)
    pos = np.nonzero(score > 0)[0]
    if pos.size == 0:
        return matched
    trivial, label = split_trivial(rows[pos], cols[pos], n_rows, n_cols)
    matched[pos[trivial]] = True
    for comp in components(label):
        sel = pos[comp]
        matched[sel] = solve_component(rows[sel], cols[sel], score[sel])
    return matched
