"""Point clouds and box fitting: back-projection, voxels, DBSCAN backends, percentiles, the size gate, and a
synthetic cuboid seen by 3 cameras recovered within 5 cm."""

from __future__ import annotations

import numpy as np
import pytest

from lift_oracles import (
    box_extents,
    dbscan_labels,
    gate_size,
    largest_cluster,
    masked_points,
    select_cluster,
    voxel_downsample,
)
from mtmc3d.core.types import Boxes3D, Detections, GlobalTracks
from mtmc3d.geometry.camera import Camera
from mtmc3d.lift import LiftConfig, Lifter
from mtmc3d.lift.boxfit import weighted_quantile
from mtmc3d.lift.pointcloud import PixelGeometry, choose_stride
from mtmc3d.sim.cuboids import project_boxes, render, ring_cameras


def _cam() -> Camera:
    return Camera.look_at("Camera", [5.0, -4.0, 3.5], [0.0, 0.0, 0.5], width=160, height=120, hfov_deg=60)


# ---------------------------------------------------------------------------------------------- point clouds
def test_backprojection_matches_camera_and_round_trips():
    cam = _cam()
    g = PixelGeometry.build(cam, 0.5)
    rows = np.array([0, 10, 119, 60])
    cols = np.array([0, 150, 5, 80])
    z = np.array([2.0, 5.5, 9.0, 3.3])
    world = g.backproject(rows, cols, z)
    ref = cam.backproject(np.stack([cols + 0.5, rows + 0.5], axis=1), z)
    np.testing.assert_allclose(world, ref, atol=1e-9)
    uv, depth = cam.project(world)
    np.testing.assert_allclose(uv, np.stack([cols + 0.5, rows + 0.5], axis=1), atol=1e-6)
    np.testing.assert_allclose(depth, z, atol=1e-9)
    # separable world-height factors agree with the full back-projection
    d = np.full((120, 160), np.nan)
    d[rows, cols] = z
    zw = g.world_height(d, (0, 0, 160, 120))
    np.testing.assert_allclose(zw[rows, cols], world[:, 2], atol=1e-9)


@pytest.mark.parametrize("n_mask, stride, cap, expected", [
    (0, 1, 100, 1), (50, 1, 100, 1), (400, 1, 100, 2), (401, 1, 100, 3), (400, 3, 100, 3), (10**6, 1, 0, 1),
])
def test_choose_stride(n_mask, stride, cap, expected):
    assert choose_stride(n_mask, stride, cap) == expected


def test_masked_points_drops_invalid_depth_and_weights_by_stride():
    cam = _cam()
    g = PixelGeometry.build(cam)
    depth = np.full((120, 160), 4.0, dtype=np.float32)
    depth[20:30, 20:25] = np.nan
    depth[20:30, 25:30] = 0.0
    depth[20:30, 30:35] = 500.0
    roi = np.array([20, 20, 40, 30])
    mask = np.ones((10, 20), dtype=bool)
    pts, w = masked_points(g, depth, roi, mask, depth_min=0.1, depth_max=80)
    assert pts.shape == (50, 3) and np.all(w == 1)
    pts2, w2 = masked_points(g, depth, roi, mask, stride=2)
    assert pts2.shape[0] == 10 and np.all(w2 == 4)  # valid columns 35..39 -> 36, 38; rows 20, 22, .., 28
    empty, we = masked_points(g, depth, np.array([0, 0, 0, 0]), np.zeros((0, 0), bool))
    assert empty.shape == (0, 3) and we.shape == (0,)


def test_voxel_downsample_keeps_weight_and_mean():
    rng = np.random.default_rng(0)
    p = rng.uniform(0, 1, size=(500, 3))
    w = rng.uniform(1, 4, size=500)
    pv, wv, inv = voxel_downsample(p, w, 0.25)
    assert pv.shape[0] <= 64 and wv.sum() == pytest.approx(w.sum())
    np.testing.assert_allclose(wv @ pv, w @ p, rtol=1e-9)
    # every point lies in its voxel, and the voxel weights are the sums of their points' weights
    np.testing.assert_array_equal(np.floor(p / 0.25), np.floor(pv[inv] / 0.25))
    np.testing.assert_allclose(np.bincount(inv, weights=w), wv)
    same, ws, ident = voxel_downsample(p, w, 0.0)
    assert same is p and ws is w and np.array_equal(ident, np.arange(500))
    e, ew, _ = voxel_downsample(np.zeros((0, 3)), np.zeros(0), 0.1)
    assert e.shape == (0, 3) and ew.shape == (0,)


# ---------------------------------------------------------------------------------------------- DBSCAN
def _blobs(seed: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    a = rng.normal([0, 0, 1], 0.15, size=(n, 3))
    b = rng.normal([2, 0, 1], 0.1, size=(n // 2, 3))
    noise = rng.uniform(-3, 5, size=(n // 5, 3))
    return np.concatenate([a, b, noise]), rng.integers(1, 4, size=n + n // 2 + n // 5).astype(float)


def _partition(labels: np.ndarray, core: np.ndarray) -> set[frozenset[int]]:
    return {frozenset(np.flatnonzero((labels == k) & core).tolist()) for k in np.unique(labels[labels >= 0])}


@pytest.mark.slow
@pytest.mark.parametrize("seed, n, eps, min_samples", [(0, 0, 0.2, 5), (1, 200, 0.2, 20), (2, 400, 0.15, 50),
                                                       (3, 100, 0.3, 1000)])
def test_graph_dbscan_matches_sklearn(seed, n, eps, min_samples):
    from sklearn.cluster import DBSCAN

    p, w = _blobs(seed, n)
    ours = dbscan_labels(p, w, eps, min_samples, "graph")
    theirs = dbscan_labels(p, w, eps, min_samples, "sklearn") if len(p) else np.zeros(0, np.int64)
    assert ours.shape == theirs.shape
    np.testing.assert_array_equal(ours < 0, theirs < 0)  # same noise set
    if len(p):
        core = np.zeros(len(p), bool)
        core[DBSCAN(eps=eps, min_samples=min_samples).fit(p, sample_weight=w).core_sample_indices_] = True
        assert _partition(ours, core) == _partition(theirs, core)


def test_largest_cluster_uses_weights():
    labels = np.array([0, 0, 0, 1, 1, -1])
    np.testing.assert_array_equal(largest_cluster(labels, None), [1, 1, 1, 0, 0, 0])
    np.testing.assert_array_equal(largest_cluster(labels, np.array([1, 1, 1, 5, 5, 9.0])), [0, 0, 0, 1, 1, 0])
    assert not largest_cluster(np.array([-1, -1]), None).any()
    assert largest_cluster(np.zeros(0, np.int64), None).shape == (0,)


@pytest.mark.parametrize("q", [0.0, 0.05, 0.5, 0.95, 1.0])
def test_weighted_quantile_equals_percentile_for_equal_weights_and_repeats(q):
    rng = np.random.default_rng(4)
    v = rng.normal(size=37)
    assert weighted_quantile(v, np.ones(37), q) == pytest.approx(np.percentile(v, 100 * q))
    # integer weights behave like repeated values (up to interpolation between the copies)
    w = rng.integers(1, 4, size=37).astype(float)
    rep = np.repeat(v, w.astype(int))
    assert abs(weighted_quantile(v, w, q) - np.percentile(rep, 100 * q)) < 0.35


def test_noise_far_from_object_is_rejected():
    rng = np.random.default_rng(5)
    # a dense 0.8 x 0.5 x 1.6 box surface + sparse noise everywhere + a small dense blob (smaller cluster)
    obj = rng.uniform([-0.4, -0.25, 0], [0.4, 0.25, 1.6], size=(3000, 3))
    noise = rng.uniform([-5, -5, 0], [5, 5, 3], size=(300, 3))
    blob = rng.normal([3.0, 3.0, 0.5], 0.05, size=(200, 3))
    p = np.concatenate([obj, noise, blob])
    st = select_cluster(p, np.ones(len(p)), eps=0.2, min_samples=50)
    assert st is not None
    assert np.abs(st.centre_xy).max() < 0.03
    assert 1.55 < st.height <= 1.6 + 1e-9
    _, wl = box_extents(st, 0.0)
    np.testing.assert_allclose(wl, [0.72, 0.45], atol=0.04)  # p95 - p5 of a uniform fill = 0.9 x extent
    assert select_cluster(noise, np.ones(len(noise)), eps=0.2, min_samples=50) is None


@pytest.mark.parametrize("size, replaced", [((0.6, 0.5, 1.8), False), ((0.3, 0.3, 1.0), True),
                                            ((1.5, 1.0, 2.0), True), ((np.nan, 1, 1), True)])
def test_gate_size(size, replaced):
    cls_size = np.array([0.6, 0.46, 1.9])
    out, rep = gate_size(np.array(size, float), cls_size, float(np.prod(cls_size)), 0.7, 1.5)
    assert rep == replaced
    if replaced:
        np.testing.assert_array_equal(out, cls_size)


# ---------------------------------------------------------------------------------------------- end to end
@pytest.mark.parametrize("segmenter", ["oracle", "depth"])
@pytest.mark.parametrize("cls, centre, size, yaw", [
    (0, (0.3, -0.2), (0.55, 0.42, 1.75), 0.4),
    (1, (-0.5, 0.4), (1.2, 2.1, 2.4), -1.1),
    (2, (0.1, 0.2), (0.7, 0.48, 0.45), 2.5),
])
def test_cuboid_seen_by_three_cameras_gives_true_box(segmenter, cls, centre, size, yaw):
    cams = ring_cameras(3, width=480, height_px=320, radius=7.0)
    gt = Boxes3D(centre=[[centre[0], centre[1], size[2] / 2]], size=[size], yaw=[yaw], class_id=[cls],
                 track_id=[3])
    depth, inst, tracked = {}, {}, {}
    for cid, cam in cams.items():
        depth[cid], inst[cid] = render(cam, gt)
        tracked[cid] = Detections(xyxy=project_boxes(cam, gt, inst[cid]), score=[0.9], class_id=[cls])
    tracks = GlobalTracks.from_members(track_id=np.array([3]), class_id=np.array([cls]), xy=np.array([centre]),
                        score=np.array([0.8]), members=[[(c, 0) for c in cams]])
    cfg = LiftConfig(segmenter=segmenter, yaw_refine=False, default_yaw=yaw)
    lifter = Lifter(cfg, cams)
    out = lifter.update(0, tracks, tracked, depth.get, inst.get)
    assert len(out) == 1 and lifter.stats["fitted"] == 1 and lifter.stats["size_gate"] == 0
    assert not lifter.warnings
    np.testing.assert_allclose(out.centre[0], gt.centre[0], atol=0.05)
    np.testing.assert_allclose(out.size[0], gt.size[0], atol=0.05)
    assert out.yaw[0] == pytest.approx(yaw)
    assert out.track_id[0] == 3 and out.class_id[0] == cls and out.score[0] == pytest.approx(0.8)


@pytest.mark.parametrize("n, edges", [(0, []), (1, []), (4, []), (5, [(0, 1), (3, 4)]), (6, [(5, 0), (4, 5), (1, 2)]),
                                      (7, [(6, 5), (5, 4), (4, 3), (3, 2), (2, 1), (1, 0)])])
def test_connected_labels(n, edges):
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from mtmc3d.lift.boxfit import connected_labels

    e = np.array(edges, dtype=np.intp).reshape(-1, 2)
    lab = connected_labels(n, e[:, 0], e[:, 1])
    if n:
        _, ref = connected_components(coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)),
                                      directed=False)
        for a in range(n):  # same partition, labelled by the lowest member
            assert lab[a] == np.flatnonzero(ref == ref[a]).min()
    # a long random chain
    rng = np.random.default_rng(n)
    perm = rng.permutation(300)
    chain = connected_labels(300, perm[:-1], perm[1:])
    assert np.all(chain == 0)


def test_masked_points_with_mask_step_and_spacing_bound():
    cam = _cam()
    g = PixelGeometry.build(cam)
    depth = np.full((120, 160), 4.0, dtype=np.float32)
    roi = np.array([10, 10, 70, 50])
    full = np.ones((40, 60), dtype=bool)
    p1, w1 = masked_points(g, depth, roi, full)
    p2, w2 = masked_points(g, depth, roi, full[::2, ::2], step=2)
    assert p2.shape[0] == 600 and np.all(w2 == 4) and w2.sum() == w1.sum()
    np.testing.assert_allclose(p2, p1.reshape(40, 60, 3)[::2, ::2].reshape(-1, 3))
    # a cap of 100 pixels would need stride 5 (0.11 m apart at 4 m, f = 139 px): the spacing bound keeps 3
    _, w3 = masked_points(g, depth, roi, full, max_pixels=100)
    assert np.all(w3 == 25)
    _, w4 = masked_points(g, depth, roi, full, max_pixels=100, max_spacing=0.1)
    f_max = int(0.1 * cam.fx / 4.0)
    assert np.all(w4 == f_max ** 2) and f_max < 5


def test_midrange_centre_and_height_percentile():
    rng = np.random.default_rng(7)
    # faces of a 1.0 x 0.6 x 1.5 box at (2, 3): the +x face is sampled 5x denser (seen by more cameras)
    px = np.column_stack([np.full(2500, 2.5), rng.uniform(2.7, 3.3, 2500), rng.uniform(0, 1.5, 2500)])
    nx = np.column_stack([np.full(500, 1.5), rng.uniform(2.7, 3.3, 500), rng.uniform(0, 1.5, 500)])
    py = np.column_stack([rng.uniform(1.5, 2.5, 800), np.full(800, 3.3), rng.uniform(0, 1.5, 800)])
    ny = np.column_stack([rng.uniform(1.5, 2.5, 800), np.full(800, 2.7), rng.uniform(0, 1.5, 800)])
    p = np.concatenate([px, nx, py, ny])
    st = select_cluster(p, np.ones(len(p)), eps=0.2, min_samples=20)
    assert st.centre_xy[0] > 2.15  # the mean is pulled towards the dense face
    xy, wl = box_extents(st, 0.0, centre="midrange")
    np.testing.assert_allclose(xy, [2.0, 3.0], atol=0.01)
    np.testing.assert_allclose(wl, [1.0, 0.6], atol=0.01)
    # the same with the box turned by 90 degrees: w and l swap
    _, wl90 = box_extents(st, np.pi / 2, centre="midrange")
    np.testing.assert_allclose(wl90, [0.6, 1.0], atol=0.01)
    h90 = select_cluster(p, np.ones(len(p)), eps=0.2, min_samples=20, height_percentile=90.0)
    assert h90.height == pytest.approx(0.9 * 1.5, abs=0.03) and st.height == pytest.approx(1.5, abs=1e-3)


# ---------------------------------------------------------------------------------------------- surface centre
def test_surface_centres_by_hand():
    from mtmc3d.lift.boxfit import surface_centres

    # cloud from x = -0.1 .. 0.1 (one face seen), side 2 m; mean at the origin, yaw 0
    q = np.array([[[-0.1, 0.1], [-0.5, 0.5]]] * 4)
    size = np.array([[2.0, 1.0]] * 4)
    mean = np.zeros((4, 2))
    # object 0: camera straight down -x; 1: down +x; 2: across (along +y, the y extent is complete);
    # 3: no view at all
    vxy = np.array([[-10.0, 0.0], [10.0, 0.0], [0.0, 10.0]])
    out = surface_centres(mean, np.zeros(4), q, size, vxy, np.ones(3), np.array([0, 1, 2]))
    np.testing.assert_allclose(out[0], [-0.1 + 1.0, 0.0])  # the near face is at x = -0.1: centre 1 m beyond
    np.testing.assert_allclose(out[1], [0.1 - 1.0, 0.0])
    np.testing.assert_allclose(out[2], [0.0, 0.0])  # looking across x: the midrange
    np.testing.assert_allclose(out[3], [0.0, 0.0])
    # rotated by 90 degrees the same object in world coordinates
    rot = surface_centres(mean[:1], np.array([np.pi / 2]), q[:1], size[:1], np.array([[0.0, -10.0]]), np.ones(1),
                          np.array([0]))
    np.testing.assert_allclose(rot[0], [0.0, 0.9], atol=1e-12)
    empty = surface_centres(np.zeros((0, 2)), np.zeros(0), np.zeros((0, 2, 2)), np.zeros((0, 2)), np.zeros((0, 2)),
                            np.zeros(0), np.zeros(0, dtype=np.intp))
    assert empty.shape == (0, 2)


@pytest.mark.parametrize("centre_mode, tol", [("mean", None), ("surface", 0.08)])
def test_single_camera_forklift_centre(centre_mode, tol):
    """One camera sees a forklift's near faces: the cluster mean sits on them (biased towards the camera), the
    surface centre with the rigid prior size puts the box where it is."""
    from mtmc3d.lift.priors import ClassPriors

    cam = Camera.look_at("Camera", [8.0, -1.0, 4.0], [0.0, 0.0, 0.5], width=480, height=320, hfov_deg=60)
    size = (1.16, 2.02, 2.56)
    gt = Boxes3D(centre=[[0.2, 0.1, size[2] / 2]], size=[size], yaw=[0.3], class_id=[1], track_id=[1])
    depth, inst = render(cam, gt)
    tracked = {"Camera": Detections(xyxy=project_boxes(cam, gt, inst), score=[0.9], class_id=[1])}
    d = ClassPriors.default()
    sz = d.size.copy()
    sz[1] = size
    priors = ClassPriors(size=sz, volume=np.prod(sz, axis=1), yaw_offset=d.yaw_offset, heading_axis=d.heading_axis,
                         samples=np.full(6, 100), heading_samples=d.heading_samples, size_std=np.zeros((6, 3)))
    tracks = GlobalTracks.from_members(track_id=np.array([1]), class_id=np.array([1]), xy=np.array([[0.2, 0.1]]),
                        score=np.array([0.9]), members=[[("Camera", 0)]])
    cfg = LiftConfig(segmenter="oracle", yaw_refine=False, default_yaw=0.3, xy_centre=centre_mode,
                     rigid_size_cv=0.05)
    out = Lifter(cfg, {"Camera": cam}, priors).update(0, tracks, tracked, {"Camera": depth}.get, {"Camera": inst}.get)
    err = float(np.hypot(*(out.centre[0, :2] - gt.centre[0, :2])))
    np.testing.assert_allclose(out.size[0], size)  # rigid class: the prior size
    if tol is None:
        assert err > 0.3  # the bias the surface centre removes
    else:
        assert err < tol


def test_the_cluster_near_the_track_wins_over_a_larger_one_elsewhere():
    """Two separate blobs: without an anchor the heavier one (an occluder) is the object's cluster; with the
    track's position beside the lighter one, that one is; an anchor that no cluster is near keeps the
    heavier; a NaN radius means no preference."""
    from mtmc3d.lift.boxfit import select_clusters

    rng = np.random.default_rng(0)
    small = rng.normal([0.0, 0.0, 0.9], 0.08, (300, 3))
    big = rng.normal([3.0, 0.0, 0.9], 0.08, (600, 3))
    pts = np.concatenate([small, big])
    w = np.ones(len(pts))
    obj = np.zeros(len(pts), dtype=np.intp)
    kw = dict(voxel=0.05, eps=np.array([0.2]), min_samples=5.0)

    def centre(**extra):
        st = select_clusters(pts, w, obj, 1, **kw, **extra)[0]
        return st.centre_xy

    assert centre()[0] == pytest.approx(3.0, abs=0.05)
    assert centre(anchor=np.array([[0.1, 0.0]]), radius=np.array([0.7]))[0] == pytest.approx(0.0, abs=0.05)
    assert centre(anchor=np.array([[1.5, 5.0]]), radius=np.array([0.7]))[0] == pytest.approx(3.0, abs=0.05)
    assert centre(anchor=np.array([[0.1, 0.0]]), radius=np.array([np.nan]))[0] == pytest.approx(3.0, abs=0.05)
