"""Yaw of a box-shaped object from its 2D boxes in several cameras (the silhouette yaw).

A still object has no motion heading (:mod:`mtmc3d.lift.yaw`), and the footprint of its point cloud
(:mod:`mtmc3d.lift.footprint`) decides its orientation only when a camera sees two of its faces clearly. Its
2D boxes say more: a box of the class's size standing on the floor at the object's xy projects, in each
camera, to an image rectangle whose width and height depend on the yaw, and cameras that look from different
sides constrain it differently. For candidate yaws ``theta_k = k pi / steps`` (a box is symmetric under a
half turn) the 8 corners are projected into every camera that sees the object and their bounding rectangle
(clipped to the image) is compared with the detected box side by side, in units of the detected box's
height:

- a detected side *beyond* the projection costs its distance: no yaw of the object explains a box larger
  than the object;
- a projection beyond the detected side costs ``excess_weight`` times its distance: occlusion, truncation
  and a detector's tight boxes shrink visible boxes;

each term clipped at ``cap`` (a wrong detection or an occluder costs at most that). The yaw minimising the
sum over views wins, refined by a parabola through the cost of its neighbours. It is decided only with at
least ``min_views`` cameras (one view leaves a mirror ambiguity about its line of sight) and when the best
cost lies at least ``min_margin`` per view below the median over the candidates (otherwise the boxes do not
tell the orientation: a near-square object, a far one of a few pixels).

The box's centre matters as much as its yaw: a box fitted to a partial cloud (one face seen, an object cut by
the image border) moves with the yaw it is fitted at. The lift therefore scores each candidate at the centre
its cloud gives at that candidate (``centre_xy`` of shape (N, steps, 2), ``lift.silhouette_refit``): scoring
every candidate at the centre fitted at the frame's first yaw let a border-cut still forklift's yaw and centre
chase each other round a 7-frame cycle on a foreign scene, a fixed point of neither.

Objects that are not box-shaped (people, humanoid robots: their visible box is much narrower than the
projection of their GT box) get a wrong answer here; :func:`learn_box_yaw_error` measures the estimator per
class on a training scene's ground truth (GT centre, GT visible boxes), and the lift uses it only for
classes where it is accurate there (:attr:`mtmc3d.lift.priors.ClassPriors.box_yaw_error`).

Cost: O(V * steps) projections of 8 points for V views (a few (V, steps, 8) array passes).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from mtmc3d.core.types import FloatArray
from mtmc3d.geometry.boxes import corners_bev

if TYPE_CHECKING:
    from mtmc3d.core.types import Boxes3D
    from mtmc3d.geometry.camera import Camera


SILHOUETTE_STEPS = 36  # candidate yaws k pi / steps (5 degrees apart; a parabola refines the best)


def _prisms(centre_xy: FloatArray, size: FloatArray, theta: FloatArray) -> FloatArray:
    """(N, K, 8, 3) corners of boxes of ``size`` (N, 3) standing on the floor at ``centre_xy`` (N, 2, or
    (N, K, 2): a centre per candidate), for each of the K yaws ``theta``."""
    n, k = centre_xy.shape[0], theta.shape[0]
    at = centre_xy.reshape(n * k, 2) if centre_xy.ndim == 3 else np.repeat(centre_xy, k, axis=0)
    bev = corners_bev(at, np.repeat(size[:, :2], k, axis=0), np.tile(theta, n))
    bev = bev.reshape(n, k, 4, 2)
    out = np.empty((n, k, 8, 3))
    out[:, :, :4, :2] = bev
    out[:, :, 4:, :2] = bev
    out[:, :, :4, 2] = 0.0
    out[:, :, 4:, 2] = size[:, None, None, 2]
    return out


def silhouette_costs(centre_xy: npt.ArrayLike, size: npt.ArrayLike, view_obj: npt.ArrayLike,
                     projection: npt.ArrayLike, image_wh: npt.ArrayLike, xyxy: npt.ArrayLike, theta: npt.ArrayLike,
                     *, cap: float = 0.1, excess_weight: float = 0.3) -> FloatArray:
    """(N, K) summed side costs of every object's views for each candidate yaw (see the module docstring).

    Args:
        centre_xy: (N, 2) world xy of the objects (m), or (N, K, 2) the object's centre for each candidate
            yaw (a box fitted to a cloud at that yaw); size: (N, 3) ``(w, l, h)`` boxes (m).
        view_obj: (V,) object index of each view; projection: (V, 3, 4) the view's camera matrix;
        image_wh: (V, 2) the camera's image size; xyxy: (V, 4) the detected box (pixels).
        theta: (K,) candidate yaws (rad).
    """
    th = np.asarray(theta, dtype=np.float64).reshape(-1)
    c_xy = np.asarray(centre_xy, dtype=np.float64)
    c_xy = c_xy.reshape(-1, th.shape[0], 2) if c_xy.ndim == 3 else c_xy.reshape(-1, 2)
    sz = np.asarray(size, dtype=np.float64).reshape(-1, 3)
    obj = np.asarray(view_obj, dtype=np.intp).reshape(-1)
    P = np.asarray(projection, dtype=np.float64).reshape(-1, 3, 4)
    wh = np.asarray(image_wh, dtype=np.float64).reshape(-1, 2)
    det = np.asarray(xyxy, dtype=np.float64).reshape(-1, 4)
    n, k = c_xy.shape[0], th.shape[0]
    cost = np.zeros((n, k))
    if obj.size == 0:
        return cost
    corners = _prisms(c_xy, sz, th)[obj]  # (V, K, 8, 3)
    hom = np.einsum("vij,vkcj->vkci", P[:, :, :3], corners) + P[:, None, None, :, 3]
    front = hom[..., 2] > 1e-6
    uv = hom[..., :2] / np.where(front, hom[..., 2], 1.0)[..., None]
    lo, hi = uv.min(axis=2), uv.max(axis=2)  # (V, K, 2)
    lo = np.clip(lo, 0.0, wh[:, None, :])
    hi = np.clip(hi, 0.0, wh[:, None, :])
    # signed distances per side, > 0 where the projection reaches beyond the detected box
    beyond = np.concatenate([det[:, None, :2] - lo, hi - det[:, None, 2:]], axis=2)  # (V, K, 4)
    scale = np.maximum(det[:, 3] - det[:, 1], 4.0)[:, None, None]
    d = beyond / scale
    side = np.minimum(np.maximum(-d, 0.0), cap) + excess_weight * np.minimum(np.maximum(d, 0.0), cap)
    per_view = side.sum(axis=2)
    per_view[~np.all(front, axis=2)] = 4.0 * cap  # a candidate behind the camera explains nothing
    np.add.at(cost, obj, per_view)
    return cost


def silhouette_yaw(centre_xy: npt.ArrayLike, size: npt.ArrayLike, view_obj: npt.ArrayLike,
                   projection: npt.ArrayLike, image_wh: npt.ArrayLike, xyxy: npt.ArrayLike, view_cam: npt.ArrayLike,
                   *, steps: int = SILHOUETTE_STEPS, cap: float = 0.1, excess_weight: float = 0.3, min_views: int = 2,
                   min_margin: float = 0.01, previous: npt.ArrayLike | None = None, hysteresis: float = 0.0
                   ) -> FloatArray:
    """(N,) yaw (rad, in [0, pi)) of each object from its views' 2D boxes, NaN where undecided.

    ``view_cam`` (V,) names each view's camera (any hashable integer code): an object needs ``min_views``
    distinct cameras. ``centre_xy``: (N, 2), or (N, steps, 2) the centre of each of the candidate yaws
    ``k pi / steps``. ``previous`` (N,): the yaw decided for the object a moment ago (NaN: none); it stays
    unless the best candidate costs at least ``hysteresis`` per view less than the candidate nearest it (the
    boxes of a still object jitter; a turning one's previous yaw soon costs more). Other arguments as
    :func:`silhouette_costs`.
    """
    c_xy = np.asarray(centre_xy, dtype=np.float64)
    c_xy = c_xy.reshape(-1, int(steps), 2) if c_xy.ndim == 3 else c_xy.reshape(-1, 2)
    obj = np.asarray(view_obj, dtype=np.intp).reshape(-1)
    cams = np.asarray(view_cam, dtype=np.int64).reshape(-1)
    n = c_xy.shape[0]
    out = np.full(n, np.nan)
    if n == 0 or obj.size == 0:
        return out
    pairs = np.unique(np.column_stack([obj, cams]), axis=0)
    views = np.bincount(pairs[:, 0], minlength=n)
    use = views >= max(int(min_views), 1)
    if not use.any():
        return out
    theta = np.arange(steps) * (np.pi / steps)
    keep = use[obj]
    slot = np.cumsum(use) - 1
    cost = silhouette_costs(c_xy[use], np.asarray(size, dtype=np.float64).reshape(-1, 3)[use], slot[obj[keep]],
                            np.asarray(projection, dtype=np.float64).reshape(-1, 3, 4)[keep],
                            np.asarray(image_wh, dtype=np.float64).reshape(-1, 2)[keep],
                            np.asarray(xyxy, dtype=np.float64).reshape(-1, 4)[keep], theta,
                            cap=cap, excess_weight=excess_weight)
    best = np.argmin(cost, axis=1)
    rows = np.arange(cost.shape[0])
    c0 = cost[rows, best]
    margin = (np.median(cost, axis=1) - c0) / views[use]
    # parabola through the neighbours (the candidates wrap around at pi)
    cm, cp = cost[rows, (best - 1) % steps], cost[rows, (best + 1) % steps]
    curv = cm - 2.0 * c0 + cp
    shift = np.where(curv > 1e-12, 0.5 * (cm - cp) / np.where(curv > 1e-12, curv, 1.0), 0.0)
    yaw = np.mod((best + np.clip(shift, -0.5, 0.5)) * (np.pi / steps), np.pi)
    if previous is not None and hysteresis > 0:
        prev = np.asarray(previous, dtype=np.float64).reshape(-1)[use]
        has = np.isfinite(prev)
        prev = np.mod(np.where(has, prev, 0.0), np.pi)
        near = np.round(prev / (np.pi / steps)).astype(np.intp) % steps
        hold = has & (cost[rows, near] - c0 < hysteresis * views[use])
        yaw = np.where(hold, prev, yaw)
    out[np.flatnonzero(use)] = np.where(margin >= min_margin, yaw, np.nan)
    return out


class SilhouetteErrors:
    """Accumulates the silhouette yaw's error per class on ground-truth frames (GT centre, GT size, the GT
    visible 2D boxes as detections), over any number of scenes: :meth:`median` is
    :attr:`mtmc3d.lift.priors.ClassPriors.box_yaw_error`.

    Only objects seen by at least ``min_views`` cameras count (those the lift would use it for). Memory: one
    float per sampled object.
    """

    def __init__(self, num_classes: int, *, min_views: int = 2):
        self.min_views = int(min_views)
        self.errors: list[list[float]] = [[] for _ in range(num_classes)]

    def add(self, boxes: Boxes3D, visible: Mapping[str, tuple[np.ndarray, np.ndarray]],
            cameras: Mapping[str, Camera]) -> None:
        """One GT frame: ``boxes`` with ``track_id`` = object id, ``visible`` camera -> (object ids, (M, 4)
        xyxy) as in :class:`mtmc3d.io.ground_truth.GTFrame`, ``cameras`` its scene's calibration."""
        ids = np.asarray(boxes.track_id, dtype=np.int64)
        if ids.size == 0:
            return
        order = {int(t): k for k, t in enumerate(ids.tolist())}
        vo, vc, P, wh, xyxy = [], [], [], [], []
        for ci, cam_id in enumerate(sorted(visible)):
            cam = cameras.get(cam_id)
            if cam is None:
                continue
            oids, boxes2d = visible[cam_id]
            for oid, bb in zip(np.asarray(oids).tolist(), np.asarray(boxes2d).reshape(-1, 4), strict=True):
                k = order.get(int(oid))
                if k is None:
                    continue
                vo.append(k)
                vc.append(ci)
                P.append(cam.P)
                wh.append((cam.width, cam.height))
                xyxy.append(bb)
        if not vo:
            return
        yaw = silhouette_yaw(boxes.centre[:, :2], boxes.size, vo, np.array(P), np.array(wh, dtype=np.float64),
                             np.array(xyxy), vc, min_views=self.min_views, min_margin=0.0)
        for k in np.flatnonzero(np.isfinite(yaw)).tolist():
            c = int(boxes.class_id[k])
            if 0 <= c < len(self.errors):
                err = np.abs(np.angle(np.exp(2j * (yaw[k] - boxes.yaw[k])))) / 2
                self.errors[c].append(float(np.degrees(err)))

    def median(self) -> FloatArray:
        """(C,) median error in degrees (modulo 180); NaN for classes without samples."""
        return np.array([np.median(e) if e else np.nan for e in self.errors], dtype=np.float64)
