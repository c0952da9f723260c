"""3D box fusion (paper section "3D Bounding Boxes Fusion", the 6-step algorithm).

Erroneous 2D spatial association can give one object several global ids, hence several nearby boxes.
The paper's steps, implemented literally:

1. sort the boxes by volume, descending;
2. groups ``G`` and fused boxes ``F`` empty, ``U[i] = False`` for every box;
3. walk the sorted list; skip boxes with ``U[i]``; otherwise start a group with box ``i`` (and set ``U[i]``);
4. for every later box ``j > i`` with ``U[j] = False``: if ``IoA(i, j) = |i n j| / min(V_i, V_j) > thr``
   (rotated 3D boxes), add ``j`` to the group and set ``U[j]``;
5. fused centre and size = volume-weighted means over the group; the fused id is the minimum id of the
   group, and its class, score (and yaw, which the paper leaves open) come from the box with that id;
6. repeat until every ``U`` is True.

Ties in volume are broken by track id (stable order), so the output is deterministic. The output keeps
the sorted order of the group seeds (largest volume first).

Cost: the IoA (``mtmc3d.geometry.boxes.pair_ioa_3d``) of the pairs step 4 asks about (a box and a later one;
of one class with ``same_class``; not known apart) and an O(H^2) scan over booleans; H is the number of tracked
objects (tens).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from mtmc3d.core.types import Boxes3D

IoAFunction = Callable[[Boxes3D, Boxes3D], npt.NDArray[np.float64]]


def fuse_boxes(boxes: Boxes3D, thr: float = 0.1, ioa: IoAFunction | None = None, *,
               same_class: bool = False, apart: npt.ArrayLike | None = None) -> Boxes3D:
    """Fuse overlapping boxes (see module docstring). Never mutates ``boxes``.

    Args:
        boxes: H boxes of one frame (``track_id`` = global ids, distinct).
        thr: IoA threshold (paper: 0.1); a pair is fused when IoA > thr.
        ioa: ``(a, b) -> (len(a), len(b))`` IoA matrix; default ``mtmc3d.geometry.boxes.ioa_3d``.
        same_class: fuse only boxes of one class (a person beside a forklift overlaps its box but is another
            object); False = any classes (paper).
        apart: (H, H) bool in the order of ``boxes``, True for pairs known to be different objects (both
            tracks hold a detection of one camera this frame); such pairs never fuse. None = no such pairs
            (paper).

    Returns:
        The fused boxes (at most H rows).
    """
    n = len(boxes)
    if n <= 1:
        return boxes
    vol = boxes.volume
    order = np.lexsort((boxes.track_id, -vol))  # step 1: volume descending, ties by id
    b = boxes[order]
    idx = np.arange(n)
    asked = idx[:, None] < idx[None, :]  # step 4 compares a box with the later ones only
    if same_class:
        asked &= b.class_id[:, None] == b.class_id[None, :]
    if apart is not None:
        asked &= ~np.asarray(apart, dtype=bool)[np.ix_(order, order)]
    if ioa is None:  # the default IoA on the asked pairs alone (the same values as the matrix's)
        from mtmc3d.geometry.boxes import pair_ioa_3d

        over = np.zeros((n, n), dtype=bool)
        ia, ib = np.nonzero(asked)
        if ia.size:
            over[ia, ib] = pair_ioa_3d(b, ia, ib) > thr
    else:
        over = (np.asarray(ioa(b, b), dtype=np.float64) > thr) & asked
    if not np.any(over):  # no box overlaps a later one: every group a single box
        return b
    used = np.zeros(n, dtype=bool)  # step 2
    groups: list[npt.NDArray[np.intp]] = []
    for i in range(n):  # step 3
        if used[i]:
            continue
        used[i] = True
        later = np.arange(i + 1, n)
        take = later[~used[i + 1:] & over[i, i + 1:]]  # step 4 (against the group's seed box i)
        used[take] = True
        groups.append(np.concatenate([[i], take]).astype(np.intp))
    if len(groups) == n:
        return b
    vb = b.volume
    centre = np.empty((len(groups), 3))
    size = np.empty((len(groups), 3))
    rep = np.empty(len(groups), dtype=np.intp)
    for k, g in enumerate(groups):  # step 5
        w = np.maximum(vb[g], 1e-12)
        centre[k] = w @ b.centre[g] / w.sum()
        size[k] = w @ b.size[g] / w.sum()
        rep[k] = g[int(np.argmin(b.track_id[g]))]
    return Boxes3D(centre=centre, size=size, yaw=b.yaw[rep], class_id=b.class_id[rep], score=b.score[rep],
                   track_id=b.track_id[rep])
