"""The vectorised lift paths pinned against the per-object reference implementations they replace:
all-objects DBSCAN (``select_clusters``) vs ``voxel_downsample`` + ``select_cluster`` per object (graph
backend; graph vs scikit-learn is pinned in test_lift_boxfit.py), ``box_extents_many`` vs ``box_extents``,
``stable_argsort`` / ``_median`` vs numpy, the per-camera back-projection vs ``masked_points``, the depth
segmenter vs its previous two-pass loop, and a whole Lifter frame: batched path vs per-object (sklearn)
path."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from lift_cases import camera_case, ring_scene
from lift_oracles import (
    box_extents,
    depth_mode,
    gate_size,
    masked_points,
    select_cluster,
    view_samples,
    voxel_downsample,
)
from mtmc3d.core.errors import ConfigError
from mtmc3d.core.types import Boxes3D, Detections, GlobalTracks
from mtmc3d.geometry.camera import Camera
from mtmc3d.lift import LiftConfig, Lifter
from mtmc3d.lift.boxfit import (
    ClusterStats,
    box_extents_many,
    box_quantiles_many,
    gate_sizes,
    select_clusters,
    stable_argsort,
)
from mtmc3d.lift.kernels import HAVE_NUMBA
from mtmc3d.lift.pointcloud import PixelGeometry, camera_samples, choose_stride
from mtmc3d.lift.segment import CameraView, DepthSegmenter, clip_rois, grid_shape, or_sampled
from mtmc3d.sim.cuboids import project_boxes, render, ring_cameras


def _objects(seed: int, n_obj: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per object: a surface-like blob, a smaller blob, sparse noise; integer and fractional weights."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n_obj):
        m = int(rng.integers(0, 600))
        c = rng.uniform(-10, 10, 3)
        a = c + rng.normal(0, [0.3, 0.2, 0.6], size=(m, 3))
        b = c + [1.5, 0, 0] + rng.normal(0, 0.1, size=(m // 3, 3))
        noise = c + rng.uniform(-3, 3, size=(m // 5, 3))
        p = np.concatenate([a, b, noise])
        w = rng.integers(1, 5, size=p.shape[0]).astype(float) * (2.25 if k % 2 else 1.0)
        out.append((p, w))
    return out


@pytest.mark.parametrize("seed, n_obj, voxel, min_samples, hp", [
    (0, 0, 0.1, 50, 100.0), (1, 1, 0.1, 50, 100.0), (2, 6, 0.1, 50, 100.0), (3, 5, 0.05, 20, 100.0),
    (4, 4, 0.1, 5000, 100.0), (5, 6, 0.1, 30, 90.0),
])
def test_select_clusters_equals_per_object_path(seed, n_obj, voxel, min_samples, hp):
    objs = _objects(seed, n_obj)
    eps = np.random.default_rng(seed).choice([0.15, 0.2, 0.25], size=n_obj)
    pts = np.concatenate([p for p, _ in objs]) if objs else np.zeros((0, 3))
    wts = np.concatenate([w for _, w in objs]) if objs else np.zeros(0)
    obj = np.repeat(np.arange(n_obj), [p.shape[0] for p, _ in objs]).astype(np.intp)
    got = select_clusters(pts, wts, obj, n_obj, voxel=voxel, eps=eps, min_samples=min_samples,
                          height_percentile=hp)
    assert len(got) == n_obj
    for k, (p, w) in enumerate(objs):
        pv, wv, inv = voxel_downsample(p, w, voxel)
        ref = select_cluster(pv, wv, eps=float(eps[k]), min_samples=min_samples, height_percentile=hp,
                             backend="graph", fine=(p, w, inv))
        if ref is None:
            assert got[k] is None
            continue
        st = got[k]
        assert st is not None
        np.testing.assert_array_equal(st.points, ref.points)
        np.testing.assert_array_equal(st.weights, ref.weights)
        np.testing.assert_allclose(st.centre_xy, ref.centre_xy, rtol=0, atol=1e-12)
        assert st.height == ref.height
    variants = []
    with ThreadPoolExecutor(1) as pool:  # the k-d tree queries (or the kernel) of half of the objects in a thread
        variants.append(select_clusters(pts, wts, obj, n_obj, voxel=voxel, eps=eps, min_samples=min_samples,
                                        height_percentile=hp, pool=pool))
        if HAVE_NUMBA:
            for p in (None, pool):
                variants.append(select_clusters(pts, wts, obj, n_obj, voxel=voxel, eps=eps,
                                                min_samples=min_samples, height_percentile=hp, pool=p,
                                                compiled=True))
    for other in variants:
        for a, b in zip(got, other, strict=True):
            assert (a is None) == (b is None)
            if a is not None and b is not None:
                for f in ("points", "weights", "centre_xy"):
                    np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
                assert a.height == b.height


def _stats(rng: np.random.Generator, m: int, ties: bool) -> ClusterStats:
    p = rng.normal(size=(m, 3)) * rng.uniform(0.1, 2, 3)
    if ties:
        p = np.round(p, 1)
    w = rng.integers(1, 20, m).astype(float)
    return ClusterStats(points=p, weights=w, centre_xy=(w @ p[:, :2]) / w.sum(), height=float(p[:, 2].max()))


@pytest.mark.parametrize("sizes, ties", [((), False), ((1,), False), ((1, 2, 300), False), ((50, 7, 400), True),
                                         ((2, 2), True)])
@pytest.mark.parametrize("centre", ["mean", "midrange"])
def test_box_extents_many_equals_box_extents(sizes, ties, centre):
    rng = np.random.default_rng(len(sizes) + 10 * ties)
    stats = [_stats(rng, m, ties) for m in sizes]
    yaw = rng.uniform(-3.1, 3.1, len(sizes))
    xy, wl = box_extents_many(stats, yaw, low=5.0, high=95.0, centre=centre)
    assert xy.shape == (len(sizes), 2) and wl.shape == (len(sizes), 2)
    for k, st in enumerate(stats):
        a, b = box_extents(st, float(yaw[k]), low=5.0, high=95.0, centre=centre)
        np.testing.assert_allclose(xy[k], a, rtol=0, atol=1e-12)
        np.testing.assert_allclose(wl[k], b, rtol=0, atol=1e-12)


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed")
@pytest.mark.parametrize("centre", ["mean", "midrange"])
def test_box_quantiles_kernel_equals_numpy_bit_for_bit(centre):
    """The compiled cluster quantiles (lift.kernels) give the numpy path's bits: single points, ties (rounded
    points, -0.0 / 0.0), NaN points, zero and fractional weights, large clusters."""
    rng = np.random.default_rng(7)
    stats = [_stats(rng, m, ties) for m in (1, 2, 3, 17, 300, 2500) for ties in (False, True)]
    p = np.zeros((40, 3))
    p[::2, 0] = -0.0  # equal values of either sign
    stats.append(ClusterStats(points=p, weights=np.ones(40), centre_xy=np.zeros(2), height=0.0))
    nan = _stats(rng, 50, False)
    nan.points[[3, 30], 1] = np.nan
    stats.append(nan)
    zero = _stats(rng, 60, True)
    zero.weights[:20] = 0.0
    stats.append(zero)
    stats.append(ClusterStats(points=rng.normal(size=(5, 3)), weights=np.zeros(5), centre_xy=np.zeros(2), height=0.0))
    frac = _stats(rng, 400, False)
    frac.weights[:] = rng.uniform(0.01, 3.0, 400)
    stats.append(frac)
    yaw = rng.uniform(-3.1, 3.1, len(stats))
    yaw[:3] = [0.0, np.pi / 2, -np.pi]
    for lo, hi in ((5.0, 95.0), (0.0, 100.0), (50.0, 50.0)):
        with np.errstate(invalid="ignore", divide="ignore"):
            ref = box_quantiles_many(stats, yaw, low=lo, high=hi, centre=centre)
            got = box_quantiles_many(stats, yaw, low=lo, high=hi, centre=centre, compiled=True)
        for a, b in zip(ref, got, strict=True):
            np.testing.assert_array_equal(a.view(np.int64), b.view(np.int64))
    for part in box_quantiles_many([], np.zeros(0), compiled=True):
        assert part.shape[0] == 0


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed")
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_box_quantiles_by_selection_equal_the_sorted_kernel(seed):
    """With integer weights the quantiles come by selection (kernels.box_quantiles_exact) with the bits of the
    sorted kernel: groups of one point, ties (rounded values, -0.0 / 0.0), zero weights, all-zero groups,
    quantiles at 0, 1 and out of order; fractional weights or NaN values are declined (the sorts run)."""
    from mtmc3d.lift.kernels import box_quantiles, box_quantiles_exact

    rng = np.random.default_rng(seed)
    for trial in range(150):
        n = int(rng.integers(1, 12))
        counts = rng.integers(1, 400 if trial % 10 == 0 else 60, n)
        counts[rng.integers(0, n)] = 1 if trial % 3 == 0 else counts[0]
        bounds = np.r_[0, np.cumsum(counts)].astype(np.int64)
        x = rng.normal(0, 1, (2, int(counts.sum())))
        if trial % 2:
            x = np.round(x * 4) / 4  # many equal values
        if trial % 7 == 0:
            z = rng.random(x.shape) < 0.3
            x[z] = rng.choice([0.0, -0.0], size=int(z.sum()))
        w = rng.integers(0 if trial % 5 == 0 else 1, 30, x.shape[1]).astype(np.float64)
        if trial % 13 == 0:
            w[bounds[0]:bounds[1]] = 0.0
        q = np.array([0.05, 0.95]) if trial % 4 else np.r_[rng.uniform(0, 1, 3), 0.0, 1.0]
        order = np.stack([np.concatenate([np.argsort(x[a, bounds[g]:bounds[g + 1]]) for g in range(n)])
                          for a in range(2)])
        with np.errstate(invalid="ignore", divide="ignore"):
            ref = box_quantiles(x, order, w, bounds, q)
            got = box_quantiles_exact(x, w, bounds, q)
        assert got is not None
        np.testing.assert_array_equal(got.view(np.int64), ref.view(np.int64))
    x, b, q = rng.normal(size=(2, 10)), np.array([0, 4, 10]), np.array([0.05, 0.95])
    assert box_quantiles_exact(x, np.full(10, 0.5), b, q) is None
    x[0, 3] = np.nan
    assert box_quantiles_exact(x, np.ones(10), b, q) is None
    assert box_quantiles_exact(np.zeros((2, 0)), np.zeros(0), np.array([0]), q).shape == (0, 2, 2)


def test_gate_sizes_equals_gate_size():
    rng = np.random.default_rng(3)
    size = rng.uniform(0.1, 3, size=(40, 3))
    size[0, 1] = np.nan
    cls_size = rng.uniform(0.3, 2, size=(40, 3))
    vol = np.prod(cls_size, axis=1)
    out, rep = gate_sizes(size, cls_size, vol, 0.7, 1.5)
    for k in range(40):
        ref, r = gate_size(size[k], cls_size[k], float(vol[k]), 0.7, 1.5)
        assert r == rep[k]
        np.testing.assert_array_equal(out[k], ref)


@pytest.mark.parametrize("n", [0, 1, 2, 5, 1000])
def test_stable_argsort(n):
    rng = np.random.default_rng(n)
    for v in (rng.normal(size=n), np.round(rng.normal(size=n), 1), np.where(rng.random(n) < 0.2, np.nan, 1.0)):
        np.testing.assert_array_equal(stable_argsort(v), np.argsort(v, kind="stable"))


def test_view_samples_back_projected_equal_masked_points_and_the_previous_version():
    cam = Camera.look_at("Camera", [5.0, -4.0, 3.5], [0.0, 0.0, 0.5], width=160, height=120, hfov_deg=60)
    g = PixelGeometry.build(cam)
    rng = np.random.default_rng(7)
    depth = rng.uniform(3, 6, size=(120, 160)).astype(np.float32)
    depth[rng.random((120, 160)) < 0.1] = np.nan
    roi = np.array([10, 20, 110, 100])
    for step, cap, spacing in [(1, 0, np.inf), (1, 300, np.inf), (2, 200, 0.05), (1, 200, 0.02)]:
        mask = rng.random(grid_shape(roi, step)) < 0.8
        r, c, z, wt = view_samples(g, depth, roi, mask, step=step, max_pixels=cap, max_spacing=spacing)
        pts, w = masked_points(g, depth, roi, mask, step=step, max_pixels=cap, max_spacing=spacing)
        np.testing.assert_array_equal(g.backproject(r, c, z), pts)
        assert np.all(w == wt)
        # independent version: stride from the mask count, the mean sampled depth for the spacing bound
        f = max(1, int(np.ceil(np.sqrt(np.count_nonzero(mask) / cap)))) if cap and np.count_nonzero(mask) > cap else 1
        rr, cc = np.nonzero(mask[::f, ::f])
        zz = depth[rr * step * f + 20, cc * step * f + 10].astype(np.float64)
        if f > 1 and np.isfinite(spacing):
            ok = np.isfinite(zz) & (zz > 0.1) & (zz < 80)
            f_max = max(1, int(spacing * cam.fx / (step * float(np.mean(zz[ok])))))
            f = min(f, f_max)
        assert wt == float((step * f) ** 2)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_camera_samples_equal_view_samples_per_view(seed):
    """All views of a camera sampled at once = view_samples of each view (same points, order and weights),
    with mask steps, pixel caps, spacing bounds (some views resampled finer), empty and all-invalid views."""
    g, depth, rois, masks, steps, rng = camera_case(seed, np.float32, corner=False)
    roi, step = np.array(rois, dtype=np.int64), np.array(steps, dtype=np.int64)
    views = [int(v) for v in rng.permutation(12)[:10]] + [3, 4]
    caps = [int(c) for c in rng.choice([0, 30, 120, 400], size=len(views))]
    spacing = [float(s) for s in rng.choice([np.inf, 0.01, 0.03, 0.2], size=len(views))]
    for stride in (1, 2):
        rr, cc, z, counts, wts = camera_samples(g, depth, roi, masks, step, views, caps, spacing, stride=stride,
                                                depth_min=0.1, depth_max=80.0)
        start = 0
        resampled = 0
        for a, r in enumerate(views):
            er, ec, ez, ew = view_samples(g, depth, roi[r], masks[r], step=steps[r], stride=stride, max_pixels=caps[a],
                                          max_spacing=spacing[a], depth_min=0.1, depth_max=80.0)
            m = int(counts[a])
            np.testing.assert_array_equal(rr[start:start + m], er)
            np.testing.assert_array_equal(cc[start:start + m], ec)
            np.testing.assert_array_equal(z[start:start + m], ez)
            if m:
                assert wts[a] == ew
                base = -(-stride // steps[r])
                resampled += ew < (steps[r] * choose_stride(int(masks[r].sum()), base, caps[a])) ** 2
            start += m
        assert start == rr.shape[0]
        assert counts[views.index(3)] == 0 and counts[views.index(4)] == 0
    assert resampled > 0  # the spacing bound lowered some strides


def _reference_depth_masks(seg: DepthSegmenter, geom: PixelGeometry, depth: np.ndarray, xyxy: np.ndarray,
                           class_id: np.ndarray, st: np.ndarray) -> list[np.ndarray]:
    """The depth segmenter's two passes as written before the vectorisation work (reference)."""
    roi = clip_rois(xyxy, geom.camera.width, geom.camera.height)
    n = len(roi)
    cls = np.clip(class_id, 0, seg.class_diag.shape[0] - 1)
    area = (roi[:, 2] - roi[:, 0]) * (roi[:, 3] - roi[:, 1])
    mstep = np.maximum(st, np.sqrt(area / seg.mode_samples).astype(np.int64))
    samples, mode0 = [], np.full(n, np.inf)
    for k, r in enumerate(roi.tolist()):
        s = int(mstep[k])
        ds = depth[r[1]:r[3]:s, r[0]:r[2]:s]
        with np.errstate(invalid="ignore"):
            ok = (ds > seg.depth_min) & (ds < seg.depth_max) & seg._floor_free(geom, ds, r[0], r[1], s)
        samples.append((ds, ok))
        mode0[k] = depth_mode(ds[ok], seg.depth_bin, seg.mode_fraction)
    bin0 = np.where(np.isfinite(mode0), np.floor(mode0 / seg.depth_bin), np.inf)
    order = np.lexsort((np.arange(n), -roi[:, 3], bin0))
    masks: list[np.ndarray] = [np.zeros((0, 0), bool)] * n
    for pos, k in enumerate(order.tolist()):
        x0, y0, x1, y1 = (int(v) for v in roi[k])
        s, mode, claimed = int(st[k]), mode0[k], None
        for j in order[:pos].tolist():
            bx0, by0, bx1, by1 = roi[j]
            if min(bx1, x1) > max(bx0, x0) and min(by1, y1) > max(by0, y0):
                if claimed is None:
                    claimed = np.zeros(grid_shape(roi[k], s), dtype=bool)
                or_sampled(claimed, (x0, y0), s, masks[j], roi[j], int(st[j]))
        if claimed is not None:
            ds, ok = samples[k]
            cm = np.zeros(ds.shape, dtype=bool)
            or_sampled(cm, (x0, y0), int(mstep[k]), claimed, roi[k], s)
            mode = depth_mode(ds[ok & ~cm], seg.depth_bin, seg.mode_fraction)
        d = depth[y0:y1:s, x0:x1:s]
        if not np.isfinite(mode):
            masks[k] = np.zeros(d.shape, dtype=bool)
            continue
        half = seg.window_factor * float(seg.class_diag[cls[k]]) + seg.depth_bin
        lo, hi = max(mode - half, seg.depth_min), min(mode + half, seg.depth_max)
        with np.errstate(invalid="ignore"):
            m = (d >= lo) & (d <= hi)
        m &= seg._floor_free(geom, d, x0, y0, s)
        if claimed is not None:
            m &= ~claimed
        masks[k] = m
    return masks


@pytest.mark.parametrize("mode_samples, steps", [(2000, None), (40, None), (2000, "mixed"), (60, "mixed")])
def test_depth_segmenter_equals_previous_loop(mode_samples, steps):
    cams = ring_cameras(3, radius=7.0, height=3.0, width=320, height_px=180, hfov_deg=70, target=(0, 0, 0.6))
    rng = np.random.default_rng(5)
    n = 7
    cls = rng.choice([0, 1, 2, 5], size=n)
    sizes = np.array([[0.6, 0.46, 1.8], [1.2, 2.0, 2.5], [0.7, 0.45, 0.45], [0.5, 0.8, 1.7]])[
        np.searchsorted([0, 1, 2, 5], cls)]
    xy = rng.uniform(-2.5, 2.5, size=(n, 2))
    gt = Boxes3D(centre=np.column_stack([xy, sizes[:, 2] / 2]), size=sizes, yaw=rng.uniform(-1, 1, n), class_id=cls,
                 track_id=np.arange(n))
    diag = np.hypot([0.6, 1.16, 0.71, 1.43, 0.6, 0.54], [0.46, 2.02, 0.45, 0.65, 0.5, 0.8])
    seg = DepthSegmenter(diag, mode_samples=mode_samples)
    for cam in cams.values():
        depth, inst = render(cam, gt)
        depth = depth.astype(np.float32)
        xyxy = project_boxes(cam, gt, inst)
        vis = np.all(np.isfinite(xyxy), axis=1)
        xyxy = xyxy[vis] + rng.normal(0, 3, size=(int(vis.sum()), 4))  # loose boxes overlap more
        st = np.ones(len(xyxy), np.int64) if steps is None else rng.integers(1, 4, len(xyxy))
        geom = PixelGeometry.build(cam)
        got = seg.segment(CameraView(geom, 0, depth), xyxy, cls[vis], st)
        ref = _reference_depth_masks(seg, geom, depth, xyxy, cls[vis], st)
        assert len(got.masks) == len(ref)
        for a, b in zip(got.masks, ref, strict=True):
            np.testing.assert_array_equal(a, b)
        if HAVE_NUMBA:  # the compiled kernel (used when the mask and histogram grids agree), both depth dtypes
            for dt in (np.float32, np.float64):
                kseg = DepthSegmenter(diag, mode_samples=mode_samples, kernels="numba")
                d = depth.astype(dt)
                kgot = kseg.segment(CameraView(geom, 0, d), xyxy, cls[vis], st)
                kref = _reference_depth_masks(kseg, geom, d, xyxy, cls[vis], st)
                for a, b in zip(kgot.masks, kref, strict=True):
                    np.testing.assert_array_equal(a, b)


def test_lifter_batched_path_equals_per_object_path():
    """The Lifter's clusters of a rendered frame (its one batched path) equal the per-object oracles, DBSCAN by
    k-d tree pairs and by scikit-learn, on the same clouds."""
    from mtmc3d.lift.lifter import _Members

    cams, gt = ring_scene(random_yaw=False)
    n, cls, xy = len(gt), gt.class_id, gt.centre[:, :2]
    depth, tracked, members = {}, {}, {k: [] for k in range(n)}
    for cid, cam in cams.items():
        depth[cid], inst = render(cam, gt)
        xyxy = project_boxes(cam, gt, inst)
        vis = np.flatnonzero(np.all(np.isfinite(xyxy), axis=1))
        tracked[cid] = Detections(xyxy=xyxy[vis], score=np.full(len(vis), 0.9), class_id=cls[vis])
        for row, k in enumerate(vis.tolist()):
            members[k].append((cid, row))
    tracks = GlobalTracks.from_members(track_id=np.arange(n), class_id=cls, xy=xy.copy(), score=np.full(n, 0.8),
                                       members=[members[k] for k in range(n)])
    cfg = LiftConfig(yaw_refine=False)
    lifter = Lifter(cfg, cams)
    a = lifter.update(0, tracks, tracked, depth.get, None)
    assert lifter.stats["fitted"] == n
    clouds, _ = Lifter(cfg, cams)._collect_points(0, _Members.of(tracks), cls, tracked, depth.get, None)
    eps = np.asarray(cfg.eps)[cls]
    obj = np.repeat(np.arange(n), [p.shape[0] for p, _ in clouds])
    got = select_clusters(np.concatenate([p for p, _ in clouds]), np.concatenate([w for _, w in clouds]), obj, n,
                          voxel=cfg.voxel_size, eps=eps, min_samples=cfg.min_samples)
    for backend in ("graph", "sklearn"):
        for k, (p, w) in enumerate(clouds):
            pv, wv, inv = voxel_downsample(p, w, cfg.voxel_size)
            ref = select_cluster(pv, wv, eps=float(eps[k]), min_samples=cfg.min_samples, backend=backend,
                                 fine=(p, w, inv))
            assert ref is not None and got[k] is not None
            np.testing.assert_array_equal(got[k].points, ref.points)
            np.testing.assert_allclose(got[k].centre_xy, ref.centre_xy, rtol=0, atol=1e-9)
            assert got[k].height == ref.height
    # lift.kernels = 'auto' with a numba that fails to import or compile: the numpy path, with a warning;
    # an explicit 'numba' is a configuration error
    import mtmc3d.lift.kernels as kernels

    def broken() -> None:
        raise ImportError("Numba needs NumPy 2.2 or less")

    mp = pytest.MonkeyPatch()
    mp.setattr(kernels, "ensure_compiled", broken)
    mp.setattr(kernels, "HAVE_NUMBA", True)
    kernels._probe.cache_clear()  # the probe's answer is kept per process
    try:
        fallback = Lifter(LiftConfig(kernels="auto", yaw_refine=False), cams).update(0, tracks, tracked, depth.get)
        np.testing.assert_allclose(fallback.centre, a.centre, rtol=0, atol=1e-9)
        with pytest.raises(ConfigError, match="lift.kernels"):
            Lifter(LiftConfig(kernels="numba", yaw_refine=False), cams).update(0, tracks, tracked, depth.get)
    finally:
        mp.undo()
        kernels._probe.cache_clear()


def _numpy_voxels(points, weights, obj, voxel):
    from mtmc3d.lift.pointcloud import group_rows

    keys = [obj.astype(np.int64)]
    for k in range(3):
        key = np.floor(points[:, k] / voxel).astype(np.int64)
        keys.append(key - key.min())
    inv, vobj = group_rows(keys)
    m = vobj.shape[0]
    wv = np.bincount(inv, weights=weights, minlength=m)
    pv = np.stack([np.bincount(inv, weights=weights * points[:, k], minlength=m) / wv for k in range(3)], axis=1)
    return inv, vobj, wv, pv


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed")
@pytest.mark.parametrize("seed, n_obj, voxel", [(0, 1, 0.1), (1, 6, 0.1), (2, 5, 0.05), (3, 8, 0.3)])
def test_voxel_and_gather_kernels_equal_numpy_bit_for_bit(seed, n_obj, voxel):
    """select_clusters' compiled voxels (lexicographic (object, key) order, sums in point order) and the gather
    of the selected voxels' points equal the numpy path's bits; objects without points, a single point,
    negative coordinates; non-finite or huge coordinates make the kernel decline."""
    from mtmc3d.lift.kernels import gather_clusters, voxelize

    objs = _objects(seed, n_obj)
    objs[n_obj // 2] = (np.zeros((0, 3)), np.zeros(0))  # an object without points
    objs.append((np.array([[-3.05, 2.0, -0.01]]), np.array([0.75])))  # one point
    pts = np.concatenate([p for p, _ in objs])
    wts = np.concatenate([w for _, w in objs])
    obj = np.repeat(np.arange(len(objs)), [p.shape[0] for p, _ in objs]).astype(np.intp)
    ob = np.searchsorted(obj, np.arange(len(objs) + 1))
    got = voxelize(pts, wts, ob, voxel)
    assert got is not None
    for a, b in zip(got, _numpy_voxels(pts, wts, obj, voxel), strict=True):
        np.testing.assert_array_equal(a, b)
        assert a.dtype.kind == b.dtype.kind
    inv = got[0]
    sel_v = np.random.default_rng(seed).random(got[1].shape[0]) < 0.4
    p, w, fb, sums = gather_clusters(pts, wts, obj, inv, sel_v, len(objs))
    keep = sel_v[inv]
    fobj = obj[keep]
    np.testing.assert_array_equal(p, pts[keep])
    np.testing.assert_array_equal(w, wts[keep])
    np.testing.assert_array_equal(fb, np.searchsorted(fobj, np.arange(len(objs) + 1)))
    np.testing.assert_array_equal(sums, [np.bincount(fobj, weights=x, minlength=len(objs))
                                         for x in (wts[keep], wts[keep] * pts[keep, 0], wts[keep] * pts[keep, 1])])
    for bad in (np.nan, np.inf, 1e30):
        q = pts.copy()
        q[min(3, q.shape[0] - 1), 1] = bad
        assert voxelize(q, wts, ob, voxel) is None
    # the whole selection: compiled voxels and gather, numpy labels (no density rounding question)
    eps = np.full(len(objs), 0.2)
    ref = select_clusters(pts, wts, obj, len(objs), voxel=voxel, eps=eps, min_samples=30)
    import mtmc3d.lift.boxfit as boxfit

    mp = pytest.MonkeyPatch()
    mp.setattr(boxfit, "_voxel_labels_compiled", boxfit._voxel_labels)
    try:
        both = select_clusters(pts, wts, obj, len(objs), voxel=voxel, eps=eps, min_samples=30, compiled=True)
    finally:
        mp.undo()
    for a, b in zip(ref, both, strict=True):
        assert (a is None) == (b is None)
        if a is not None:
            for f in ("points", "weights", "centre_xy"):
                np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
            assert a.height == b.height


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed")
def test_kernel_selection_equals_sorted_order_statistic():
    """The DBSCAN kernel's grid bounds by selection: the values np.sort gives at those ranks (ties included)."""
    from mtmc3d.lift import kernels

    kernels.ensure_compiled()
    rng = np.random.default_rng(9)
    for n in (1, 2, 3, 7, 100, 101, 999, 5000):
        for x in (rng.normal(size=n), np.round(rng.normal(size=n), 1), np.zeros(n), np.arange(n, 0, -1.0)):
            s = np.sort(x)
            for k in sorted({0, n // 100, n // 2, n - 1 - n // 100, n - 1}):
                assert kernels._kth_nb(x.copy(), k) == s[k]


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed")
def test_kernel_grid_with_tiny_eps_and_far_outliers():
    """The kernel's cell grid: a tiny eps over a large extent (cell counts that overflowed int64) and far
    outliers (clamped into the border cells) give the numpy path's clusters."""
    rng = np.random.default_rng(4)
    cases = [(np.array([[0.0, 0, 0], [5e-4, 0, 0], [2e4, 2e4, 2e4]]), 1e-3, 1.5),
             (np.array([[0.0, 0, 0], [1e-6, 0, 0], [4.2e6, 4.2e6, 4.2e6]]), 2e-6, 1.5)]
    blob = rng.normal(0, 0.4, size=(3000, 3))
    cases.append((np.concatenate([blob, [[2000.0, 0, 0], [-1500.0, 300, 0]]]), 0.2, 30.0))
    for pts, eps, ms in cases:
        w = np.ones(len(pts))
        obj = np.zeros(len(pts), dtype=np.intp)
        ref = select_clusters(pts, w, obj, 1, voxel=eps / 2, eps=np.array([eps]), min_samples=ms)
        got = select_clusters(pts, w, obj, 1, voxel=eps / 2, eps=np.array([eps]), min_samples=ms, compiled=True)
        assert (ref[0] is None) == (got[0] is None)
        if ref[0] is not None:
            np.testing.assert_array_equal(ref[0].points, got[0].points)


@pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed")
def test_kernel_probe_compiles_and_segmenter_params_as_numpy_scalars():
    """The probe compiles both kernels (a numba that imports but cannot compile falls back for 'auto' and is a
    ConfigError for 'numba'); numpy float scalars as segmenter settings give the same masks on both paths."""
    import mtmc3d.lift.kernels as kernels

    def broken(*args):  # a kernel this numba cannot type
        return {1: "a"}[object()]

    mp = pytest.MonkeyPatch()
    mp.setattr(kernels, "_segment_boxes", broken)
    kernels._compiled.cache_clear()
    kernels._probe.cache_clear()
    try:
        assert kernels.usable("auto") is False
        with pytest.raises(ConfigError, match="lift.kernels"):
            kernels.usable("numba")
    finally:
        mp.undo()
        kernels._compiled.cache_clear()
        kernels._probe.cache_clear()
    assert kernels.usable("auto") is True

    cam = Camera.look_at("Camera", [5.0, -4.0, 3.5], [0.0, 0.0, 0.5], width=80, height=60, hfov_deg=60)
    geom = PixelGeometry.build(cam)
    depth = np.full((60, 80), 2.7, dtype=np.float32)
    diag = np.ones(6)
    masks = {}
    for k in ("numpy", "numba"):
        seg = DepthSegmenter(diag, depth_min=np.float64(2.7), depth_bin=np.float64(0.2), kernels=k,
                             mode_samples=10**9)
        masks[k] = seg.segment(CameraView(geom, 0, depth), np.array([[10.0, 10.0, 50.0, 50.0]]), np.array([0]))
    np.testing.assert_array_equal(masks["numpy"].masks[0], masks["numba"].masks[0])
