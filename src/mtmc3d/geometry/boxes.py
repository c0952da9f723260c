"""Yaw-only rotated 3D boxes: bird's-eye corners, exact pairwise intersection, IoU / IoA, 2D box IoU.

Box convention (docs/formats.md, as the official AIC25 scorer): centre ``(x, y, z)`` in world metres,
size ``(w, l, h)`` with w along the box's local X = ``(cos yaw, sin yaw)``, l along local Y, h along world Z;
pitch = roll = 0. The intersection of two boxes is the exact area of the intersection of their two ground
rectangles times the overlap of their z intervals.

The rectangle intersection is Sutherland-Hodgman clipping of one convex quadrilateral by the four half-planes
of the other, batched over P pairs with fixed-capacity vertex arrays (no Python loop over pairs): each of the
four clip steps is a handful of numpy operations on ``(K, P)`` arrays, K <= 8. The clipped polygon is always
closed, so near-coincident or near-parallel edges cost at most (edge offset x edge length) of area, never
an ill-conditioned intersection point (this is why we clip instead of summing edge contributions).

Complexity: O(N M) for the pair screen (bounding circles and z intervals), O(P) numpy work for the P pairs
that survive it (speed: benchmarks/bench_eval.py, docs/benchmarks/eval.md).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from mtmc3d.core.types import Boxes3D, FloatArray

#: vertex capacity added per clip step: a convex K-gon cut by a half-plane has at most K + 1 vertices (only
#: strict sign changes create vertices, so a vertex lying exactly on a clip line is never duplicated).
_SLACK = 1


def corners_bev(centre_xy: npt.ArrayLike, wl: npt.ArrayLike, yaw: npt.ArrayLike) -> FloatArray:
    """Ground-plane corners of rotated rectangles, counter-clockwise.

    Args:
        centre_xy: (N, 2) centres in metres (world x, y).
        wl: (N, 2) ``(w, l)``: extent along local X and local Y in metres.
        yaw: (N,) rotation about world Z in radians.

    Returns:
        (N, 4, 2) corners in world metres, counter-clockwise (local ``(+w/2, -l/2)`` first).
    """
    c_xy = np.asarray(centre_xy, dtype=np.float64).reshape(-1, 2)
    size = np.asarray(wl, dtype=np.float64).reshape(-1, 2)
    theta = np.asarray(yaw, dtype=np.float64).reshape(-1)
    return _corners(c_xy[:, 0], c_xy[:, 1], size[:, 0] / 2, size[:, 1] / 2, np.cos(theta), np.sin(theta))


def corners_3d(centre: npt.ArrayLike, size: npt.ArrayLike, yaw: npt.ArrayLike) -> FloatArray:
    """(N, 8, 3) world corners of yaw-rotated boxes.

    Args:
        centre: (N, 3) box centres (world metres). size: (N, 3) ``(w, l, h)``, w along local X, l along local
            Y, h along world Z. yaw: (N,) radians about world Z.

    Returns:
        corners 0-3: bottom face counter-clockwise (as :func:`corners_bev`), 4-7 the
        same corners on the top face.
    """
    c = np.asarray(centre, dtype=np.float64).reshape(-1, 3)
    s = np.asarray(size, dtype=np.float64).reshape(-1, 3)
    bev = corners_bev(c[:, :2], s[:, :2], np.asarray(yaw, dtype=np.float64).reshape(-1))  # (N, 4, 2)
    z0 = (c[:, 2] - s[:, 2] / 2)[:, None, None] * np.ones((1, 4, 1))
    z1 = (c[:, 2] + s[:, 2] / 2)[:, None, None] * np.ones((1, 4, 1))
    return np.concatenate([np.concatenate([bev, z0], axis=2), np.concatenate([bev, z1], axis=2)], axis=1)


def _corners(cx: FloatArray, cy: FloatArray, hw: FloatArray, hl: FloatArray, c: FloatArray,
             s: FloatArray) -> FloatArray:
    lx = np.stack([hw, hw, -hw, -hw], axis=-1)
    ly = np.stack([-hl, hl, hl, -hl], axis=-1)
    x = cx[..., None] + c[..., None] * lx - s[..., None] * ly
    y = cy[..., None] + s[..., None] * lx + c[..., None] * ly
    return np.stack([x, y], axis=-1)


def _clip_step(vx: FloatArray, vy: FloatArray, count: npt.NDArray[np.int64], dist: FloatArray,
               cols: npt.NDArray[np.int64]) -> tuple[FloatArray, FloatArray, npt.NDArray[np.int64]]:
    """One Sutherland-Hodgman step for P polygons at once.

    ``vx, vy`` (K + 1, P): vertices in slots, closed (slots >= count repeat vertex 0); ``dist`` (K + 1, P):
    signed distance-like value of every slot to the clip line, >= 0 inside. Returns the clipped polygons in
    the same layout with capacity K + _SLACK (K + _SLACK + 1 slots) and their vertex counts.
    """
    k, p = vx.shape[0] - 1, vx.shape[1]
    d0, d1 = dist[:-1], dist[1:]
    valid = np.arange(k)[:, None] < count
    keep = valid & (d1 >= 0)
    # Strict sign changes only: a vertex exactly on the line is kept as itself, never duplicated.
    crosses = valid & (((d0 > 0) & (d1 < 0)) | ((d0 < 0) & (d1 > 0)))
    # Each edge emits [its crossing point if it crosses] [its end vertex if that is inside]. Dense arithmetic
    # and one integer scatter per coordinate (non-emitted values go to the spare last slot) beat boolean
    # gathers here; the running count over the few slot rows is a short loop of (P,) additions.
    n_emit = crosses.view(np.int8) + keep.view(np.int8)
    end = np.empty((k, p), dtype=np.int64)
    end[0] = n_emit[0]
    for i in range(1, k):
        end[i] = end[i - 1] + n_emit[i]
    cap = k + _SLACK
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(crosses, d0 / (d0 - d1), 0.0)
    idx_v = np.where(keep, np.minimum(end - 1, cap), cap) * p + cols
    idx_c = np.where(crosses, np.minimum(end - n_emit, cap), cap) * p + cols
    out = []
    for v in (vx, vy):
        n = np.zeros((cap + 1, p))
        flat = n.ravel()
        flat[idx_v] = v[1:]
        flat[idx_c] = v[:-1] + (v[1:] - v[:-1]) * frac
        out.append(n)
    count = np.minimum(end[-1], cap)
    pad = np.arange(cap + 1)[:, None] >= count
    return np.where(pad, out[0][0], out[0]), np.where(pad, out[1][0], out[1]), count


def _shoelace(vx: FloatArray, vy: FloatArray) -> FloatArray:
    terms = vx[:-1] * vy[1:] - vy[:-1] * vx[1:]
    return np.maximum(terms.sum(axis=0) * 0.5, 0.0)


def _slots(x: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(P, 4) vertex coordinates -> closed (5, P) slot layout."""
    vx = np.empty((5, x.shape[0]))
    vy = np.empty((5, x.shape[0]))
    vx[:4], vy[:4] = x.T, y.T
    vx[4], vy[4] = vx[0], vy[0]
    return vx, vy


def convex_intersection_area(poly_a: FloatArray, poly_b: FloatArray) -> FloatArray:
    """Area of the intersection of P pairs of convex counter-clockwise quadrilaterals.

    Args:
        poly_a: (P, 4, 2) vertices (counter-clockwise), e.g. from :func:`corners_bev`.
        poly_b: (P, 4, 2) vertices (counter-clockwise).

    Returns:
        (P,) intersection areas (same unit squared as the input), >= 0.
    """
    a = np.asarray(poly_a, dtype=np.float64)
    b = np.asarray(poly_b, dtype=np.float64)
    p = a.shape[0]
    if p == 0:
        return np.zeros(0)
    # Work relative to the first polygon's mean vertex (small shoelace terms). Layout (slot, pair) with the
    # polygon kept closed: slots >= count hold copies of vertex 0, so "next vertex" is a plain slice.
    origin = a.mean(axis=1)
    vx, vy = _slots(a[..., 0] - origin[:, None, 0], a[..., 1] - origin[:, None, 1])
    bx = (b[..., 0] - origin[:, None, 0]).T
    by = (b[..., 1] - origin[:, None, 1]).T
    count = np.full(p, 4, dtype=np.int64)
    cols = np.arange(p)
    for j in range(4):
        qx, qy = bx[j], by[j]
        ex, ey = bx[(j + 1) % 4] - qx, by[(j + 1) % 4] - qy
        dist = ex * (vy - qy) - ey * (vx - qx)  # >= 0 inside (left of the clip edge)
        vx, vy, count = _clip_step(vx, vy, count, dist, cols)
    return _shoelace(vx, vy)


def rect_intersection_area(ca: FloatArray, wla: FloatArray, ya: FloatArray, cb: FloatArray, wlb: FloatArray,
                           yb: FloatArray) -> FloatArray:
    """(P,) intersection areas of P aligned pairs of rotated rectangles (centre (P, 2), (w, l) (P, 2), yaw (P,)).

    Rectangle b is expressed in a's local frame, where a is the axis-aligned box ``|x| <= w/2, |y| <= l/2``,
    so the four clip lines are axis-aligned (cheaper and better conditioned than general clipping).
    """
    p = ca.shape[0]
    if p == 0:
        return np.zeros(0)
    c, s = np.cos(ya), np.sin(ya)
    dx, dy = cb[:, 0] - ca[:, 0], cb[:, 1] - ca[:, 1]
    local = _corners(c * dx + s * dy, -s * dx + c * dy, wlb[:, 0] / 2, wlb[:, 1] / 2, np.cos(yb - ya),
                     np.sin(yb - ya))
    vx, vy = _slots(local[..., 0], local[..., 1])
    hw, hl = wla[:, 0] / 2, wla[:, 1] / 2
    count = np.full(p, 4, dtype=np.int64)
    cols = np.arange(p)
    for along_x, sign in ((True, -1.0), (True, 1.0), (False, -1.0), (False, 1.0)):
        dist = (hw + sign * vx) if along_x else (hl + sign * vy)  # x <= w/2, x >= -w/2, y <= l/2, y >= -l/2
        vx, vy, count = _clip_step(vx, vy, count, dist, cols)
    return _shoelace(vx, vy)


def _screen(ca: FloatArray, sa: FloatArray, cb: FloatArray, sb: FloatArray) -> tuple[FloatArray, FloatArray]:
    """z overlap and a boolean mask of the pairs whose bounding circles and z intervals overlap, for centres
    and sizes whose leading axes broadcast against each other (last axis 3): row-aligned (P, 3) pairs, or
    (N, 1, 3) against (1, M, 3) for the (N, M) matrix."""
    za0, za1 = ca[..., 2] - sa[..., 2] / 2, ca[..., 2] + sa[..., 2] / 2
    zb0, zb1 = cb[..., 2] - sb[..., 2] / 2, cb[..., 2] + sb[..., 2] / 2
    dz = np.maximum(np.minimum(za1, zb1) - np.maximum(za0, zb0), 0.0)
    ra = 0.5 * np.hypot(sa[..., 0], sa[..., 1])
    rb = 0.5 * np.hypot(sb[..., 0], sb[..., 1])
    d2 = ((ca[..., :2] - cb[..., :2]) ** 2).sum(axis=-1)
    near = d2 <= (ra + rb) ** 2
    return dz, near & (dz > 0)


def _pair_screen(ca: FloatArray, sa: FloatArray, cb: FloatArray, sb: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(N, M) z overlap and a boolean mask of pairs whose bounding circles and z intervals overlap."""
    return _screen(ca[:, None, :], sa[:, None, :], cb[None, :, :], sb[None, :, :])


def _check(c: npt.ArrayLike, s: npt.ArrayLike, y: npt.ArrayLike, what: str) -> tuple[FloatArray, ...]:
    c = np.asarray(c, dtype=np.float64).reshape(-1, 3)
    s = np.asarray(s, dtype=np.float64).reshape(-1, 3)
    y = np.asarray(y, dtype=np.float64).reshape(-1)
    if not (c.shape[0] == s.shape[0] == y.shape[0]):
        raise ValueError(f"{what}: centre, size and yaw have {c.shape[0]}, {s.shape[0]}, {y.shape[0]} rows")
    if np.any(s < 0):
        raise ValueError(f"{what}: negative box size at row {int(np.argwhere(s < 0)[0, 0])}")
    return c, s, y


def intersection_volume_arrays(ca: npt.ArrayLike, sa: npt.ArrayLike, ya: npt.ArrayLike, cb: npt.ArrayLike,
                               sb: npt.ArrayLike, yb: npt.ArrayLike) -> FloatArray:
    """(N, M) exact intersection volumes (m^3) of yaw-only boxes given as raw arrays.

    ``ca`` (N, 3) centres, ``sa`` (N, 3) sizes (w, l, h), ``ya`` (N,) yaw; likewise ``cb``, ``sb``, ``yb``
    with M rows.
    """
    ca, sa, ya = _check(ca, sa, ya, "boxes a")
    cb, sb, yb = _check(cb, sb, yb, "boxes b")
    dz, cand = _pair_screen(ca, sa, cb, sb)
    out = np.zeros(dz.shape)
    ia, ib = np.nonzero(cand)
    if ia.size:
        out[ia, ib] = pair_intersection_volume(ca[ia], sa[ia], ya[ia], cb[ib], sb[ib], yb[ib])
    return out


def pair_intersection_volume(ca: FloatArray, sa: FloatArray, ya: FloatArray, cb: FloatArray, sb: FloatArray,
                             yb: FloatArray) -> FloatArray:
    """(P,) intersection volumes of P row-aligned pairs (box ``i`` of a with box ``i`` of b)."""
    za0, za1 = ca[:, 2] - sa[:, 2] / 2, ca[:, 2] + sa[:, 2] / 2
    zb0, zb1 = cb[:, 2] - sb[:, 2] / 2, cb[:, 2] + sb[:, 2] / 2
    dz = np.maximum(np.minimum(za1, zb1) - np.maximum(za0, zb0), 0.0)
    return rect_intersection_area(ca[:, :2], sa[:, :2], ya, cb[:, :2], sb[:, :2], yb) * dz


def _ratio(inter: FloatArray, denom: FloatArray) -> FloatArray:
    out = np.zeros_like(inter)
    ok = denom > np.finfo(np.float64).eps
    out[ok] = inter[ok] / denom[ok]
    return np.clip(out, 0.0, 1.0)


def iou_3d_arrays(ca: npt.ArrayLike, sa: npt.ArrayLike, ya: npt.ArrayLike, cb: npt.ArrayLike,
                  sb: npt.ArrayLike, yb: npt.ArrayLike) -> FloatArray:
    """(N, M) exact 3D IoU of yaw-only boxes given as raw arrays (see :func:`intersection_volume_arrays`).

    A pair whose union volume is 0 (two degenerate boxes) has IoU 0.
    """
    inter = intersection_volume_arrays(ca, sa, ya, cb, sb, yb)
    va = np.prod(np.asarray(sa, dtype=np.float64).reshape(-1, 3), axis=1)
    vb = np.prod(np.asarray(sb, dtype=np.float64).reshape(-1, 3), axis=1)
    return _ratio(inter, va[:, None] + vb[None, :] - inter)


def ioa_3d_arrays(ca: npt.ArrayLike, sa: npt.ArrayLike, ya: npt.ArrayLike, cb: npt.ArrayLike,
                  sb: npt.ArrayLike, yb: npt.ArrayLike) -> FloatArray:
    """(N, M) intersection / min(vol_a, vol_b) (the paper's fusion IoA); 0 where the smaller volume is 0."""
    inter = intersection_volume_arrays(ca, sa, ya, cb, sb, yb)
    va = np.prod(np.asarray(sa, dtype=np.float64).reshape(-1, 3), axis=1)
    vb = np.prod(np.asarray(sb, dtype=np.float64).reshape(-1, 3), axis=1)
    return _ratio(inter, np.minimum(va[:, None], vb[None, :]))


def pair_ioa_3d(a: Boxes3D, ia: npt.ArrayLike, ib: npt.ArrayLike) -> FloatArray:
    """(P,) :func:`ioa_3d` of the P pairs (``a[ia[k]]``, ``a[ib[k]]``) of one set of boxes, the same values as
    the matrix's entries, without computing the pairs nobody asks for (a fusion needs one triangle of one
    class, the diagonal never)."""
    c, s, y = _check(a.centre, a.size, a.yaw, "boxes")
    ia = np.asarray(ia, dtype=np.intp).reshape(-1)
    ib = np.asarray(ib, dtype=np.intp).reshape(-1)
    ca, sa, cb, sb = c[ia], s[ia], c[ib], s[ib]
    _, cand = _screen(ca, sa, cb, sb)  # the matrix's screen, pair by pair
    inter = np.zeros(ia.size)
    k = np.flatnonzero(cand)
    if k.size:
        inter[k] = pair_intersection_volume(ca[k], sa[k], y[ia[k]], cb[k], sb[k], y[ib[k]])
    v = np.prod(s, axis=1)
    return _ratio(inter, np.minimum(v[ia], v[ib]))


def intersection_volume(a: Boxes3D, b: Boxes3D) -> FloatArray:
    """(N, M) exact intersection volumes in m^3 of the rows of ``a`` with the rows of ``b``."""
    return intersection_volume_arrays(a.centre, a.size, a.yaw, b.centre, b.size, b.yaw)


def iou_3d(a: Boxes3D, b: Boxes3D) -> FloatArray:
    """(N, M) exact 3D IoU (yaw-only boxes); rows = ``a`` (e.g. tracks / GT), columns = ``b``."""
    return iou_3d_arrays(a.centre, a.size, a.yaw, b.centre, b.size, b.yaw)


def ioa_3d(a: Boxes3D, b: Boxes3D) -> FloatArray:
    """(N, M) intersection / min(vol_a, vol_b), the IoA of the paper's box fusion."""
    return ioa_3d_arrays(a.centre, a.size, a.yaw, b.centre, b.size, b.yaw)


def iou_bev(a: Boxes3D, b: Boxes3D) -> FloatArray:
    """(N, M) bird's-eye IoU of the ground rectangles (z ignored)."""
    ca, sa = a.centre.copy(), a.size.copy()
    cb, sb = b.centre.copy(), b.size.copy()
    ca[:, 2] = cb[:, 2] = 0.0
    sa[:, 2] = sb[:, 2] = 1.0
    return iou_3d_arrays(ca, sa, a.yaw, cb, sb, b.yaw)


def iou_2d_xyxy(a: npt.ArrayLike, b: npt.ArrayLike) -> FloatArray:
    """(N, M) IoU of axis-aligned boxes ``[x1, y1, x2, y2]`` (pixels), TrackEval's conventions.

    Boxes with non-positive area and pairs with non-positive union get IoU 0, as in TrackEval's
    ``_calculate_box_ious`` (with its ``np.finfo(float).eps`` comparisons).
    """
    a = np.asarray(a, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    eps = np.finfo(np.float64).eps
    iw = np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0])
    ih = np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1])
    inter = np.maximum(iw, 0.0) * np.maximum(ih, 0.0)
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    union = area_a[:, None] + area_b[None, :] - inter
    inter[area_a <= eps, :] = 0.0
    inter[:, area_b <= eps] = 0.0
    inter[union <= eps] = 0.0
    union[union <= eps] = 1.0
    return inter / union
