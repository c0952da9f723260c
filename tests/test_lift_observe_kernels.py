"""The observe side's numba twins (mtmc3d.lift.observe_kernels) pinned bit for bit against the numpy paths they
replace: the grouped step quantiles of the single-view positions and the strided mask samples of a camera's
views, on random inputs with ties, empty groups and views, NaN depth and one view; and a Lifter's observe with
and without the kernels."""

from __future__ import annotations

import numpy as np
import pytest

from lift_cases import camera_case, ring_scene
from mtmc3d.geometry.camera import Camera
from mtmc3d.lift import observe_kernels
from mtmc3d.lift.boxfit import grouped_step_quantiles, view_positions
from mtmc3d.lift.kernels import HAVE_NUMBA
from mtmc3d.lift.pointcloud import PixelGeometry, camera_samples

pytestmark = pytest.mark.skipif(not HAVE_NUMBA, reason="numba not installed")


def _same(a: np.ndarray, b: np.ndarray) -> None:
    assert a.dtype == b.dtype and a.shape == b.shape
    assert a.tobytes() == b.tobytes()


@pytest.mark.parametrize("seed, m, n, sort_obj, ties, const_w", [
    (0, 0, 0, True, False, False), (1, 0, 3, True, False, True), (2, 1, 1, True, False, True),
    (3, 50, 1, True, True, False), (4, 2000, 40, True, False, False), (5, 2000, 40, False, False, False),
    (6, 3000, 60, False, True, False), (7, 500, 200, True, True, False), (8, 3000, 30, True, True, True),
    (9, 3000, 30, False, True, True), (10, 4000, 20, True, False, True), (11, 40, 40, True, True, True),
])
def test_step_quantiles_equal_numpy(seed, m, n, sort_obj, ties, const_w):
    """Same bits as the lexsort path: grouped or shuffled groups, empty groups, one value, tied values with
    different weights (the stable order decides the cumulative weights), zero weights, one weight per group
    (the quickselect path), +-0.0 ties (the stable order picks the sign)."""
    rng = np.random.default_rng(seed)
    obj = rng.integers(0, max(n, 1), size=m).astype(np.intp)
    if sort_obj:
        obj = np.sort(obj)
    values = rng.normal(0, 3, size=m)
    if ties:
        values = np.round(values, 0)
        values[rng.random(m) < 0.1] = -0.0
        values[rng.random(m) < 0.3] = 0.0
    weights = rng.choice([1.0, 2.25, 4.0, 0.0, 1e-3], size=m) if ties else rng.uniform(0.5, 9, size=m)
    if const_w:
        weights = rng.choice([1.0, 2.25, 0.7, 16.0], size=max(n, 1))[obj]
    q = np.array([0.0, 0.05, 0.5, 0.95, 1.0, 0.3, 0.55])
    ref = grouped_step_quantiles(values, weights, obj, n, q)
    got = observe_kernels.step_quantiles(values, weights, obj, n, q)
    assert got is not None
    _same(ref, got)
    _same(ref, grouped_step_quantiles(values, weights, obj, n, q, compiled=True))


def test_step_quantiles_leave_nan_and_negative_weights_to_numpy():
    """NaN values or negative weights: the kernel declines, the compiled call still equals the numpy path."""
    rng = np.random.default_rng(3)
    obj = np.sort(rng.integers(0, 5, size=100)).astype(np.intp)
    values, weights = rng.normal(size=100), rng.uniform(1, 2, size=100)
    q = np.array([0.05, 0.95])
    bad_v = values.copy()
    bad_v[7] = np.nan
    bad_w = weights.copy()
    bad_w[3] = -1.0
    inf_w, huge_w = weights.copy(), weights.copy()
    inf_w[5] = np.inf
    huge_w[:] = 1e299
    for v, w in ((bad_v, weights), (values, bad_w), (values, inf_w), (values, huge_w)):
        assert observe_kernels.step_quantiles(v, w, obj, 5, q) is None
        with np.errstate(invalid="ignore"):
            _same(grouped_step_quantiles(v, w, obj, 5, q), grouped_step_quantiles(v, w, obj, 5, q, compiled=True))
    assert observe_kernels.step_quantiles(values, weights, obj, 4, q) is None  # a group outside 0..n-1
    assert observe_kernels.step_quantiles(values, weights, obj, 5, np.array([0.5, np.nan])) is None


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_view_positions_compiled_equal_numpy(seed):
    """view_positions with the compiled quantiles = without, including objects without points or view."""
    rng = np.random.default_rng(seed)
    clouds, obj, xy = [], [], []
    for k in range(25):
        m = int(rng.integers(0, 400)) if k % 7 else 0
        c = rng.uniform(-10, 10, 2)
        p = np.column_stack([c + rng.normal(0, 0.5, size=(m, 2)), rng.uniform(0, 2, m)])
        clouds.append((p, np.full(m, float(rng.choice([1.0, 4.0, 2.25])))))
        if k % 5:
            obj.append(k)
            xy.append(rng.uniform(-20, 20, 2))

    class Views:
        pass

    views = Views()
    views.obj = np.array(obj, dtype=np.intp)
    views.xy = np.array(xy).reshape(-1, 2)
    views.far = rng.random(len(obj)) < 0.2
    wl = rng.uniform(0.4, 2.0, size=(25, 2))
    cut = np.zeros((25, 2))
    cut[::3] = [0.0, 1.0]
    for kw in ({}, {"cut": cut}, {"max_points": 50}):
        _same(view_positions(clouds, views, wl, **kw), view_positions(clouds, views, wl, compiled=True, **kw))




@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_camera_samples_compiled_equal_numpy(seed, dtype):
    """camera_samples by the kernel = the numpy path (same samples, order, counts, weights; dtypes too), with
    caps, spacing bounds resampling some views, mask steps, empty, corner and all-NaN views, one view."""
    g, depth, rois, masks, steps, rng = camera_case(seed, dtype)
    roi, step = np.array(rois, dtype=np.int64), np.array(steps, dtype=np.int64)
    perm = [int(v) for v in rng.permutation(12)]
    for views in (perm[:10] + [3, 4], [4], [3], [5], perm):
        caps = [int(c) for c in rng.choice([0, 30, 120, 400], size=len(views))]
        spacing = [float(s) for s in rng.choice([np.inf, 0.01, 0.03, 0.2], size=len(views))]
        for stride in (1, 2, 3):
            kw = {"stride": stride, "depth_min": 0.1, "depth_max": 80.0}
            ref = camera_samples(g, depth, roi, masks, step, views, caps, spacing, **kw)
            got = observe_kernels.camera_samples(depth, rois, masks, steps, views, caps, spacing, g.camera.fx,
                                                 stride, 0.1, 80.0)
            assert got is not None
            for a, b in zip(ref, got, strict=True):
                _same(a, b)
            for a, b in zip(ref, camera_samples(g, depth, roi, masks, step, views, caps, spacing, compiled=True,
                                                **kw), strict=True):
                _same(a, b)
            # the masks laid end to end (as the compiled segmenter leaves them): the same samples
            flat, offsets = _flat(masks)
            got = observe_kernels.flat_camera_samples(depth, roi, flat, offsets, step, views, caps, spacing,
                                                      g.camera.fx, stride, 0.1, 80.0)
            assert got is not None
            for a, b in zip(ref, got, strict=True):
                _same(a, b)
            for a, b in zip(ref, camera_samples(g, depth, roi, masks, step, views, caps, spacing, compiled=True,
                                                flat=(flat, offsets), **kw), strict=True):
                _same(a, b)


def _flat(masks):
    """The masks laid end to end and their offsets (MaskSet.flat)."""
    offsets = np.zeros(len(masks) + 1, dtype=np.int64)
    np.cumsum([m.size for m in masks], out=offsets[1:])
    return np.concatenate([m.ravel() for m in masks]), offsets


def test_camera_samples_compiled_resamples_and_handles_no_views():
    """The spacing bound lowers some strides in these cases (the kernel's second branch runs); no views at
    all gives the numpy path's empty arrays."""
    g, depth, rois, masks, steps, _ = camera_case(1, np.float32)
    roi, step = np.array(rois, dtype=np.int64), np.array(steps, dtype=np.int64)
    views = list(range(12))
    caps, spacing = [30] * 12, [0.01] * 12
    got = observe_kernels.camera_samples(depth, rois, masks, steps, views, caps, spacing, g.camera.fx, 1, 0.1, 80.0)
    plain = observe_kernels.camera_samples(depth, rois, masks, steps, views, caps, [np.inf] * 12, g.camera.fx, 1,
                                           0.1, 80.0)
    assert got is not None and plain is not None
    assert np.any(got[4] < plain[4])  # finer strides somewhere
    for a, b in zip(camera_samples(g, depth, roi, masks, step, views, caps, spacing), got, strict=True):
        _same(a, b)
    for a, b in zip(camera_samples(g, depth, roi, masks, step, [], [], []),
                    camera_samples(g, depth, roi, masks, step, [], [], [], compiled=True), strict=True):
        _same(a, b)


def test_camera_samples_mismatched_mask_left_to_numpy():
    """A mask that does not match its crop: the kernel declines and the numpy path raises as before."""
    g, depth, rois, masks, steps, _ = camera_case(0, np.float32)
    masks[2] = np.ones((masks[2].shape[0] + 1, masks[2].shape[1]), dtype=bool)
    assert observe_kernels.camera_samples(depth, rois, masks, steps, [2], [0], [np.inf], g.camera.fx, 1, 0.1,
                                          80.0) is None
    flat, offsets = _flat(masks)  # the laid-out masks disagree with the crops' grids: declined too
    assert observe_kernels.flat_camera_samples(depth, np.array(rois), flat, offsets, np.array(steps), [2], [0],
                                               [np.inf], g.camera.fx, 1, 0.1, 80.0) is None
    roi, step = np.array(rois, dtype=np.int64), np.array(steps, dtype=np.int64)
    for compiled in (False, True):
        with pytest.raises(ValueError, match="does not match"):
            camera_samples(g, depth, roi, masks, step, [2], [0], [np.inf], compiled=compiled)


def test_observe_with_and_without_kernels():
    """A Lifter's observe of a rendered frame gives the same positions and kept points with lift.kernels numba
    and numpy."""
    from mtmc3d.core.types import Detections
    from mtmc3d.lift import LiftConfig, Lifter
    from mtmc3d.sim.cuboids import project_boxes, render

    cams, gt = ring_scene(random_yaw=True)
    depth, tracked = {}, {}
    for cid, cam in cams.items():
        depth[cid], inst = render(cam, gt)
        xyxy = project_boxes(cam, gt, inst)
        vis = np.flatnonzero(np.all(np.isfinite(xyxy), axis=1))
        tracked[cid] = Detections(xyxy=xyxy[vis], score=np.full(len(vis), 0.9), class_id=gt.class_id[vis],
                                  track_id=np.arange(len(vis), dtype=np.int64))
    outs = []
    for mode in ("numpy", "numba"):
        lifter = Lifter(LiftConfig(kernels=mode, yaw_refine=False), cams)
        pos = lifter.observe(0, tracked, depth.get)
        outs.append((pos, lifter._observed))
    (pa, oa), (pb, ob) = outs
    assert sorted(pa) == sorted(pb)
    assert sum(int(np.isfinite(pa[c][:, 0]).sum()) for c in pa) >= 6
    for c in pa:
        _same(pa[c], pb[c])
    assert oa.lut.keys() == ob.lut.keys()
    for c in oa.lut:
        np.testing.assert_array_equal(oa.lut[c], ob.lut[c])
    for a, b in ((oa.clouds.points, ob.clouds.points), (oa.clouds.weights, ob.clouds.weights),
                 (oa.clouds.bounds, ob.clouds.bounds), (oa.slot, ob.slot), (oa.caps, ob.caps)):
        _same(a, b)


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_segment_kernel_claims_equal_numpy(seed):
    """The compiled depth segmenter's claims (each box drops the samples nearer overlapping boxes kept, on its
    own and their sample grids) equal the numpy path's, for many overlapping boxes with mixed steps, boxes
    inside, across and at the edge of others, at the image border, and NaN depth."""
    from mtmc3d.lift.segment import CameraView, DepthSegmenter

    cam = Camera.look_at("Camera", [5.0, -4.0, 3.5], [0.0, 0.0, 0.5], width=240, height=160, hfov_deg=60)
    g = PixelGeometry.build(cam)
    rng = np.random.default_rng(seed)
    depth = rng.uniform(2, 6, size=(160, 240)).astype(np.float32)
    depth[rng.random((160, 240)) < 0.1] = np.nan
    n = 16
    x0, y0 = rng.uniform(-10, 200, n), rng.uniform(-10, 130, n)
    xyxy = np.column_stack([x0, y0, x0 + rng.uniform(3, 90, n), y0 + rng.uniform(3, 70, n)])
    xyxy[1] = xyxy[0] + [5, 5, -5, -5]  # inside another
    xyxy[2] = [xyxy[0, 2] - 1, xyxy[0, 1], xyxy[0, 2] + 30, xyxy[0, 3]]  # sharing a one-pixel column
    cls = rng.integers(0, 6, n)
    st = rng.integers(1, 5, n)
    diag = np.hypot([0.6, 1.16, 0.71, 1.43, 0.6, 0.54], [0.46, 2.02, 0.45, 0.65, 0.5, 0.8])
    masks = []
    for mode in ("numpy", "numba"):
        seg = DepthSegmenter(diag, mode_samples=10**6, depth_bin=0.5, kernels=mode)  # mask grid = histogram grid
        masks.append(seg.segment(CameraView(g, 0, depth), xyxy, cls, st).masks)
    assert len(masks[0]) == len(masks[1]) == n
    assert sum(int(m.sum()) for m in masks[0]) > 0
    for a, b in zip(*masks, strict=True):
        _same(a, b)
    # the compiled masks are views of one buffer, which the MaskSet carries for the sampling
    got = DepthSegmenter(diag, mode_samples=10**6, depth_bin=0.5, kernels="numba").segment(
        CameraView(g, 0, depth), xyxy, cls, st)
    assert got.flat is not None
    buf, offsets = got.flat
    for k, m in enumerate(got.masks):
        _same(buf[offsets[k]:offsets[k + 1]], m.ravel())
    assert DepthSegmenter(diag, mode_samples=10**6, depth_bin=0.5, kernels="numpy").segment(
        CameraView(g, 0, depth), xyxy, cls, st).flat is None



@pytest.mark.parametrize("seed", [0, 1, 2])
def test_group_sums_and_projections_equal_bincount_and_einsum(seed):
    """The per-point kernels of view_positions = np.bincount and np.einsum bit for bit, signed zeros included
    (einsum sums a row's products from zero: (0 + -0.0) + -0.0 is 0.0), with empty clouds."""
    rng = np.random.default_rng(seed)
    per = rng.integers(0, 300, size=30)
    per[[3, 7]] = 0
    m = int(per.sum())
    pts = rng.normal(0, 5, size=(m, 3))
    z = rng.random((m, 2)) < 0.1
    pts[:, :2][z] = rng.choice([0.0, -0.0], size=int(z.sum()))
    w = rng.choice([1.0, 2.25, 0.0, 1e-3, 7.5], size=m)
    u = rng.normal(size=(30, 2))
    u[::4, 0] = 0.0
    u[1::4, 1] = -0.0
    v = np.stack([-u[:, 1], u[:, 0]], axis=1)
    obj = np.repeat(np.arange(30), per)
    sums = observe_kernels.group_sums(pts, w, per)
    p = np.ascontiguousarray(pts[:, :2])
    _same(sums[0], np.bincount(obj, weights=w, minlength=30))
    _same(sums[1], np.bincount(obj, weights=w * p[:, 0], minlength=30))
    _same(sums[2], np.bincount(obj, weights=w * p[:, 1], minlength=30))
    a, b = observe_kernels.projections(pts, per, u, v)
    _same(a, np.einsum("ij,ij->i", p, np.repeat(u, per, axis=0)))
    _same(b, np.einsum("ij,ij->i", p, np.repeat(v, per, axis=0)))
