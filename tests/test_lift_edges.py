"""Box-edge centres (mtmc3d.lift.edges): the foot and top points of 2D boxes, the offsets learned from GT."""

from __future__ import annotations

import numpy as np

from mtmc3d.core.types import Boxes3D
from mtmc3d.lift.edges import EdgeOffsets, edge_centres, edge_points
from mtmc3d.sim.cuboids import project_boxes, ring_cameras

CAMS = ring_cameras(4, width=320, height_px=240, radius=8.0, height=4.5)


def _scene() -> Boxes3D:
    rng = np.random.default_rng(3)
    n = 12
    xy = rng.uniform(-2.5, 2.5, (n, 2))
    size = np.tile([1.16, 2.02, 2.56], (n, 1))  # forklift-sized boxes
    return Boxes3D(centre=np.column_stack([xy, size[:, 2] / 2]), size=size, yaw=rng.uniform(-np.pi, np.pi, n),
                   class_id=np.ones(n, dtype=np.int64), track_id=np.arange(n, dtype=np.int64))


def test_edges_cut_by_the_image_border_have_no_point():
    cam = next(iter(CAMS.values()))
    foot, top = edge_points(cam, [[10, 0, 40, 60], [10, 30, 40, cam.height]], [2.56, 2.56])
    assert np.isnan(top[0]).all() and np.isfinite(foot[0]).all()
    assert np.isnan(foot[1]).all() and np.isfinite(top[1]).all()
    high = edge_points(cam, [[10, 30, 40, 60]], [cam.centre[2] + 1.0])[1]  # the camera below the top
    assert np.isnan(high).all()


def test_learned_offsets_bring_the_edges_onto_the_centres_and_ignore_occluded_edges():
    """On boxes seen whole, the learned foot offset is positive and the top offset negative (a box's near
    bottom edge lies in front of its centre, its far top edge behind); applied, they put both estimates within
    a fraction of a side of the centres. Boxes whose bottom an occluder cut (raised) do not count."""
    gt = _scene()
    visible = {}
    for cid, cam in CAMS.items():
        xyxy = project_boxes(cam, gt)
        ok = np.all(np.isfinite(xyxy), axis=1)
        visible[cid] = (gt.track_id[ok], xyxy[ok])
    learned = EdgeOffsets(6)
    learned.add(gt, visible, CAMS)
    off = learned.median()
    assert off[1, 0] > 0.3 and off[1, 1] < -0.3
    assert np.isnan(off[0]).all()  # no person: unknown
    cut = {c: (i, b + np.array([0, 0, 0, -0.3]) * (b[:, 3:4] - b[:, 1:2])) for c, (i, b) in visible.items()}
    occluded = EdgeOffsets(6)
    occluded.add(gt, cut, CAMS)
    got = occluded.median()
    assert np.isnan(got[1, 0]) and abs(got[1, 1] - off[1, 1]) < 1e-9  # the tops still count
    for cid, (ids, xyxy) in visible.items():
        est = edge_centres(CAMS[cid], xyxy, gt.size[ids], np.tile(off[1], (len(ids), 1)))
        for e in est:
            err = np.hypot(*(e - gt.centre[ids, :2]).T)
            assert np.median(err) < 0.5 and np.all(err < 1.2), cid


def test_edge_points_equal_one_ground_point_call_per_height():
    """The top points (one camera-to-world product per height, the plane intersections at once) have the bits of
    one ground_point call per height, with groups of one, two and many boxes, heights above the camera and
    boxes cut at the top."""
    cam = next(iter(CAMS.values()))
    rng = np.random.default_rng(7)
    n = 40
    x0, y0 = rng.uniform(0, 280, n), rng.uniform(0, 200, n)
    xyxy = np.column_stack([x0, y0, x0 + rng.uniform(5, 40, n), y0 + rng.uniform(5, 40, n)])
    xyxy[::7, 1] = 0.0  # cut at the top: no top point
    h = rng.choice([0.43, 1.7, 1.9, 2.56, cam.centre[2] + 0.5], size=n)
    h[:3] = [0.21, 1.64, 1.64]  # a group of one and one of two
    _, top = edge_points(cam, xyxy, h)
    ref = np.full((n, 2), np.nan)
    mid = 0.5 * (xyxy[:, 0] + xyxy[:, 2])
    for z in np.unique(h).tolist():
        k = (h == z) & (xyxy[:, 1] > 1)
        if k.any() and cam.centre[2] > z:
            ref[k] = cam.ground_point(np.column_stack([mid[k], xyxy[k, 1]]), z=z)
    assert ref.tobytes() == top.tobytes()
    assert np.isfinite(top).any() and np.isnan(top).any()
    got = cam.ray_plane(cam.rays(np.column_stack([mid, xyxy[:, 3]])) @ cam.R, np.zeros(n))
    assert got.tobytes() == cam.ground_point(np.column_stack([mid, xyxy[:, 3]])).tobytes()


def test_edge_centres_many_equal_edge_centres_per_camera():
    """The centres of several cameras' boxes in one pass have the bits of edge_centres per camera: boxes cut at
    the top and bottom, heights above a camera, learned and unlearned offsets, a camera without boxes."""
    from mtmc3d.lift.edges import edge_centres_many

    rng = np.random.default_rng(5)
    cams = list(CAMS.values())
    counts = [9, 0, 1, 23]
    xyxy, size, off = [], [], []
    for cam, n in zip(cams, counts, strict=True):
        x0, y0 = rng.uniform(0, 280, n), rng.uniform(0, 200, n)
        b = np.column_stack([x0, y0, x0 + rng.uniform(5, 40, n), y0 + rng.uniform(5, 40, n)])
        b[::5, 1] = 0.0
        b[1::6, 3] = cam.height
        xyxy.append(b)
        sz = rng.choice([0.5, 0.6, 1.2], size=(n, 3))
        sz[:, 2] = rng.choice([0.43, 1.7, 1.9, cam.centre[2] + 0.5], size=n)
        size.append(sz)
        o = rng.normal(0, 0.3, (n, 2))
        o[::3] = np.nan
        off.append(o)
    bounds = np.r_[0, np.cumsum(counts)].tolist()
    foot, top = edge_centres_many(cams, bounds, np.concatenate(xyxy), np.concatenate(size), np.concatenate(off))
    for k, cam in enumerate(cams):
        rf, rt = edge_centres(cam, xyxy[k], size[k], off[k])
        assert rf.tobytes() == foot[bounds[k]:bounds[k + 1]].tobytes()
        assert rt.tobytes() == top[bounds[k]:bounds[k + 1]].tobytes()
    assert np.isfinite(top).any() and np.isnan(top).any() and np.isnan(foot).any()
