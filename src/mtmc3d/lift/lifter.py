"""The online late 3D aggregation stage: tracked 2D boxes of all cameras -> one 3D box per global track.

Per frame (:meth:`Lifter.update`), for ``mode = "late"``:

1. **mask**: per camera, segment every tracked box (:mod:`mtmc3d.lift.segment`), then erode the union;
2. **back-projection**: for each member ``(camera, row)`` of each global track, its masked pixels with valid
   depth -> world points (:mod:`mtmc3d.lift.pointcloud`); all cameras' points of a track are pooled and
   voxel-downsampled with counts as weights;
3. **DBSCAN**: per track, the largest cluster of its voxels (:mod:`mtmc3d.lift.boxfit`); with
   ``cluster_anchor`` the largest of those near the track's multi-camera position, and with
   ``far_cluster_fallback`` none where no cluster is near it (unless another track of the class is);
4. **fit**: xy centre, height; yaw from the motion (:mod:`mtmc3d.lift.yaw`), for still objects from the cloud's
   footprint (:mod:`mtmc3d.lift.footprint`) or, for box-shaped classes seen by two cameras, from their 2D boxes
   (:mod:`mtmc3d.lift.boxyaw`, each candidate yaw scored at the box its cluster gives at that yaw, then the
   extents again at the chosen one); moving vehicles of elongated classes take
   their footprint's yaw where it lies near the motion heading (``moving_footprint_tol``: a line over the last
   second's centres swings with each view's centre shift, a rectangle fitted to the cloud does not), or, where
   the fit is undecided (a low box seen from above), the cloud's principal axis where their class's axis is
   steadier than its heading (``moving_axis_lag``);
   extents in the box's frame; class-mean size
   when the volume is implausible, the prior for rigid classes, the measured height times the learned shape
   ratios for classes whose footprint scales with their height, the measured height (footprint as fitted or
   the prior's) for the other classes whose heights vary (``height_measured``);
5. **fusion**: the paper's IoA fusion of overlapping boxes (:mod:`mtmc3d.lift.fusion`).

Before association, :meth:`Lifter.observe` places every tracked row on the floor from its own points, and
drops the positions its 2D box contradicts (the box's height; the centres its bottom and top edges give,
:mod:`mtmc3d.lift.edges`).

``mode = "baseline"`` places the class-mean box on the track's ground point instead (paper Table 2 rows
1-2). Any object whose point cloud is unusable in a frame (depth missing or of the wrong shape, box outside
the image, empty mask, all-invalid depth, no DBSCAN cluster, a non-finite fit) gets the baseline box for
that frame and the reason is counted in :attr:`Lifter.warnings`; the output never holds NaN.

Time per step goes to :attr:`Lifter.timer` (a :class:`~mtmc3d.core.timing.StageTimer`; the pipeline's own, so that
the steps are sub-stages of ``observe`` and ``lift``). Cost O(objects x views x sampled pixels), plus
O(steps x SILHOUETTE_POINTS) per still box-shaped object whose yaw comes from its 2D boxes.
Steps 2-4 run vectorised over all views of a camera (one back-projection) and all objects of the frame
(one DBSCAN / extents pass, :func:`mtmc3d.lift.boxfit.select_clusters`), with the numba kernels as the
compiled twin of the numpy path; the per-object reference implementations are the test oracles
(tests/lift_oracles.py).

Speed: benchmarks/bench_lift.py (docs/benchmarks/lift.md) and the tracker core of benchmarks/bench_scale.py
(docs/benchmarks/scale.md).
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from mtmc3d.core.angles import wrap_angle, wrap_half_turn
from mtmc3d.core.errors import ConfigError, DepthFileError
from mtmc3d.core.timing import StageTimer
from mtmc3d.core.types import NUM_CLASSES, Boxes3D, Detections, GlobalTracks, is_pedestrian
from mtmc3d.geometry.camera import Camera
from mtmc3d.lift.baseline import baseline_boxes
from mtmc3d.lift.boxfit import (
    ClusterStats,
    box_quantiles_many,
    gate_sizes,
    select_clusters,
    surface_centres,
    view_positions,
)
from mtmc3d.lift.boxyaw import SILHOUETTE_STEPS, silhouette_yaw
from mtmc3d.lift.config import LiftConfig
from mtmc3d.lift.edges import edge_centres_many, floor_rays
from mtmc3d.lift.footprint import MIN_ASPECT, AxisCalibration, Steadiness, footprint_yaws, principal_axes
from mtmc3d.lift.fusion import fuse_boxes
from mtmc3d.lift.pointcloud import Clouds, PixelGeometry, camera_samples, segment_index
from mtmc3d.lift.priors import ClassPriors
from mtmc3d.lift.segment import (
    BoxSegmenter,
    CameraView,
    DepthSegmenter,
    OracleSegmenter,
    PerceptionSegmenter,
    Segmenter,
    clip_rois,
    erode_union,
)
from mtmc3d.lift.surface import SurfaceDepth
from mtmc3d.lift.yaw import YawRefiner

log = logging.getLogger(__name__)

DepthSource = Callable[[str], "npt.NDArray[np.floating] | None"]
MaskSource = Callable[[str], Any]
STAGES = ("mask", "backproject", "dbscan", "fit", "fusion")
_FMAX = float(np.finfo(np.float64).max)


@dataclass(frozen=True, eq=False)
class _Members:
    """The member views of the objects being lifted, grouped by object (each object's views in their order):
    (M,) object index, (M,) index into ``cameras``, (M,) row in that camera's tracked detections."""

    obj: npt.NDArray[np.intp]
    cam: npt.NDArray[np.int64]
    row: npt.NDArray[np.int64]
    cameras: tuple[str, ...]

    @classmethod
    def of(cls, tracks: GlobalTracks) -> _Members:
        order = np.argsort(tracks.member_track, kind="stable")
        return cls(obj=tracks.member_track[order].astype(np.intp), cam=tracks.member_camera[order],
                   row=tracks.member_row[order], cameras=tracks.camera_ids)

    def counts(self, n: int) -> npt.NDArray[np.int64]:
        """(n,) views per object."""
        return np.bincount(self.obj, minlength=n)


SILHOUETTE_POINTS = 512  # cluster points behind each candidate centre of the silhouette yaw (_centres_per_yaw)
SILHOUETTE_HOLD_FRAMES = 5  # a still yaw decided this recently is the silhouette's previous one (hysteresis)


@dataclass(frozen=True, eq=False)
class _Views:
    """The views behind one frame's clouds: (V,) object index, (V, 2) camera centre xy, (V,) weight, and (with
    ``lift.fit_bottom_cut``) whether each shows the far part only and (with ``lift.fit_truncated`` or
    ``lift.observe_truncated``) the floor direction of the side image border its box is cut at."""

    obj: npt.NDArray[np.intp]
    xy: npt.NDArray[np.float64]
    weight: npt.NDArray[np.float64]
    far: npt.NDArray[np.bool_] | None = None  # (V,) the view shows the far part only (rigid, cut at the bottom)
    cut: npt.NDArray[np.float64] | None = None  # (V, 2) floor direction of the side the view's box is cut at


@dataclass(frozen=True, eq=False)
class _Boxes2D:
    """The 2D boxes behind one frame's objects: (V,) object index, (V,) camera index, (V, 3, 4) camera matrix,
    (V, 2) image size, (V, 4) xyxy."""

    obj: npt.NDArray[np.intp]
    cam: npt.NDArray[np.int64]
    P: npt.NDArray[np.float64]
    wh: npt.NDArray[np.float64]
    xyxy: npt.NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class _Observed:
    """What :meth:`Lifter.observe` keeps of a frame for :meth:`Lifter.update`: per camera the (N_cam,) index
    of each tracked row among the observed rows (-1 = not observed), the rows' clouds, the (R,) index of
    each row's view in ``views`` (-1 = none: no points) and the (R,) per-view pixel cap each was sampled
    with."""

    frame: int
    lut: dict[str, npt.NDArray[np.intp]]
    clouds: Clouds
    slot: npt.NDArray[np.intp]
    views: _Views
    caps: npt.NDArray[np.int64]


def _repeat_sums(w: npt.NDArray[np.float64], counts: npt.NDArray[np.int64]) -> npt.NDArray[np.float64]:
    """(V,) the sum of ``counts[a]`` copies of ``w[a]``, the bits of ``np.repeat(w, counts)``'s per-view slices
    summed by numpy: the product where every partial sum is exact (integer weights, totals below 2**53: any
    summation order gives it), else the slice's own sum."""
    out = w * counts
    with np.errstate(invalid="ignore"):
        exact = (w == np.floor(w)) & (np.abs(out) < 2.0**53)
    for a in np.flatnonzero(~exact & (counts > 0)).tolist():
        out[a] = np.full(int(counts[a]), w[a]).sum()
    return out


def _kept_rows(member_cam: npt.NDArray[np.int64], member_row: npt.NDArray[np.int64], cameras: Sequence[str],
               luts: Mapping[str, npt.NDArray[np.intp]]) -> npt.NDArray[np.intp]:
    """(m,) each member's row among the kept ones: ``luts[camera][row]`` of its camera (``cameras[member_cam]``),
    -1 where the camera has no table or the row lies outside it (or the table says -1)."""
    k = np.full(member_cam.shape[0], -1, dtype=np.intp)
    for ci in np.unique(member_cam).tolist():
        lut = luts.get(cameras[int(ci)])
        if lut is None:
            continue
        at = np.flatnonzero(member_cam == ci)
        r = member_row[at]
        inr = (r >= 0) & (r < lut.shape[0])
        k[at[inr]] = lut[r[inr]]
    return k


def make_segmenter(config: LiftConfig, priors: ClassPriors, *, mask_paths: Mapping[str, str | Path] | None = None,
                   sam: Any = None) -> Segmenter:
    """The segmenter named by ``config.segmenter``. ``mask_paths`` (camera -> masks/<cam>.h5) feeds the oracle;
    ``sam`` is a full-image perception segmenter (required for ``"sam"``)."""
    name = config.segmenter
    if name == "depth":
        diag = np.hypot(priors.size[:, 0], priors.size[:, 1])
        return DepthSegmenter(diag, floor_height=config.floor_height, depth_bin=config.depth_bin,
                              mode_fraction=config.mode_fraction, window_factor=config.depth_window_factor,
                              depth_min=config.depth_min, depth_max=config.depth_max,
                              mode_samples=config.mode_samples, kernels=config.kernels)
    if name == "oracle":
        return OracleSegmenter(mask_paths)
    if name == "box":
        return BoxSegmenter()
    if sam is None:
        raise ConfigError("config lift.segmenter: 'sam' needs a segmentation model (pass sam=... from "
                          "mtmc3d.perception); use 'depth' to run without a model")
    return PerceptionSegmenter(sam)


class Lifter:
    """Online 3D box estimation for the global tracks of each frame (see module docstring).

    Args:
        config: lift settings.
        cameras: camera id -> calibrated camera.
        priors: class priors (default: ``config.priors_path`` or the built-in ones).
        segmenter: overrides the segmenter built from ``config.segmenter``.
        mask_paths: camera id -> ``masks/<cam>.h5`` for the oracle segmenter.
        timer: where the steps' times go (:attr:`timer`, as sub-stages of the stage being timed; a fresh
            :class:`~mtmc3d.core.timing.StageTimer` by default, benchmarks pass one with ``time.process_time``).
    """

    def __init__(self, config: LiftConfig, cameras: Mapping[str, Camera], priors: ClassPriors | None = None, *,
                 segmenter: Segmenter | None = None, mask_paths: Mapping[str, str | Path] | None = None,
                 timer: StageTimer | None = None, on_bad_depth: str = "stop"):
        self.config = config
        self.on_bad_depth = on_bad_depth  # run.on_bad_depth: "stop" re-raises DepthFileError, "skip" counts it
        self.timer = timer if timer is not None else StageTimer()
        self.cameras = dict(cameras)
        if priors is None:
            priors = ClassPriors.load(config.priors_path) if config.priors_path else ClassPriors.default()
        self.priors = priors
        self.segmenter = segmenter if segmenter is not None else make_segmenter(config, priors,
                                                                                mask_paths=mask_paths)
        self.geometry = {cid: PixelGeometry.build(cam, config.pixel_centre) for cid, cam in self.cameras.items()}
        ordered = sorted(self.cameras)  # camera index, matrix and image size of the 2D-box yaw's views
        self._cam_index = {cid: k for k, cid in enumerate(ordered)}
        self._cam_P = np.array([self.cameras[c].P for c in ordered], dtype=np.float64).reshape(-1, 3, 4)
        self._cam_wh = np.array([(self.cameras[c].width, self.cameras[c].height) for c in ordered],
                                dtype=np.float64).reshape(-1, 2)
        ref_w, ref_h = config.reference_resolution
        # weight of one pixel in reference-resolution pixels (min_samples is a reference-pixel count)
        self.pixel_weight = {cid: (ref_w * ref_h) / float(cam.width * cam.height) if ref_w else 1.0
                             for cid, cam in self.cameras.items()}
        self.yaw = YawRefiner(priors, interval=config.yaw_interval, min_displacement=config.yaw_min_displacement,
                              default_yaw=config.default_yaw, forget_frames=config.yaw_forget_frames,
                              window=config.yaw_window, min_z=config.yaw_min_z, refit=config.yaw_refit,
                              curvature=config.yaw_curvature, curvature_z=config.yaw_curvature_z)
        self.rigid = priors.rigid(config.rigid_size_cv)  # (C,) classes boxed at the prior size
        # (C,) classes sized from their measured height (not rigid, footprint scaling with height)
        sz = priors.size
        self._low = self.rigid & (sz[:, 2] <= np.maximum(sz[:, 0], sz[:, 1]))  # rigid, no taller than long
        self.height_scaled = (priors.height_scaled() & ~self.rigid if config.size_from_height
                              else np.zeros_like(self.rigid))
        self._observed: _Observed | None = None  # observe() of the current frame
        self.surface = SurfaceDepth(  # learned on the scene (lift.surface_depth)
            NUM_CLASSES, group=is_pedestrian(np.arange(NUM_CLASSES)) if config.surface_depth_pooled else None)
        self._raw_pos: dict[str, npt.NDArray[np.intp]] = {}  # per camera: each row's row of _raw_xy / _raw_u or -1
        self._raw_xy, self._raw_u = np.zeros((0, 2)), np.zeros((0, 2))  # their depth positions and unit rays
        self._pairs: dict[int, tuple[Any, Any]] = {}  # views per track -> the (i, j) index pairs (i < j)
        self.fitted_ids = np.zeros(0, dtype=np.int64)  # global ids fitted to a cloud in the last update()
        if priors.samples.any():  # learned priors written before the fields these settings read: say so once
            missing = [f for f, on, arr in (("edge_offset", config.observe_box_edges, priors.edge_offset),
                                            ("shape_ratio", config.size_from_height, priors.shape_ratio))
                       if on and not np.isfinite(arr).any()]
            if missing:
                log.warning("lift: the priors have no %s (written by an older mtmc3d priors, or learned without "
                            "a calibration.json beside the GT): re-run `mtmc3d priors` to learn them",
                            " / ".join(missing))
        self._footprints: dict[int, tuple[int, float | None]] = {}  # global id -> (frame, footprint yaw)
        self._axes = AxisCalibration(NUM_CLASSES, config.principal_min_samples, config.principal_min_agreement)
        self._decided: dict[int, tuple[int, float]] = {}  # global id -> (frame, last decided still yaw)
        # moving vehicles' principal axes: the box side they lie along, and whether they are steadier than the heading
        self._vehicle_axes = AxisCalibration(NUM_CLASSES, config.principal_min_samples, config.principal_min_agreement)
        self._steadiness = Steadiness(NUM_CLASSES, config.moving_axis_lag, config.moving_axis_min_samples)
        self.warnings: Counter[str] = Counter()
        self.stats: Counter[str] = Counter()
        self._pool: ThreadPoolExecutor | None = None  # the DBSCAN helper thread (lift.threads = 2), made on first use
        if config.kernels == "numba":  # asked for explicitly: fail now, naming the setting, when it cannot run
            self._use_kernels()
            self._use_observe_kernels()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None
        close = getattr(self.segmenter, "close", None)
        if close is not None:
            close()

    def _use_kernels(self) -> bool:
        """Whether the numba kernel labels the voxels (:func:`mtmc3d.lift.kernels.usable`, decided on first use)."""
        from mtmc3d.lift.kernels import usable

        return usable(self.config.kernels)

    def _use_observe_kernels(self) -> bool:
        """Whether the numba twins sample the masks and take the single-view quantiles
        (:func:`mtmc3d.lift.observe_kernels.usable`)."""
        from mtmc3d.lift.observe_kernels import usable

        return usable(self.config.kernels)

    def _helper(self) -> ThreadPoolExecutor | None:
        if self.config.threads > 1 and self._pool is None:
            self._pool = ThreadPoolExecutor(1, thread_name_prefix="mtmc3d-lift")
        return self._pool

    # ------------------------------------------------------------------------------------------- public
    def observe(self, frame: int, tracked: Mapping[str, Detections], depth_source: DepthSource | None = None,
                mask_source: MaskSource | None = None, views: Mapping[tuple[str, int], int] | None = None
                ) -> dict[str, npt.NDArray[np.float64]]:
        """World floor position of every tracked row from its own depth points, before association.

        Runs steps 1-2 (masks, back-projection) for every row with a local id, as if each were an object
        seen by one camera, keeps the points for :meth:`update` of the same frame (which then pools them per
        global track instead of sampling again), and places each row's object with
        :func:`mtmc3d.lift.boxfit.view_positions`: the midrange across the camera's line of sight, the near
        surface plus half the class's mean footprint side along it (the far surface minus that for a low rigid
        object cut at the image bottom, ``fit_bottom_cut``; from the visible end across it for a box cut at a
        side border, ``observe_truncated``). With ``surface_depth`` the accepted positions of uncut rows are
        kept for the pairwise estimate in :meth:`update`.

        ``views`` maps ``(camera, local id)`` to the number of cameras its object was seen by in the previous
        frame: each row is sampled with that object's per-view pixel cap (one view where unknown), so that
        the points equal those :meth:`update` would sample when the object keeps its cameras.

        Returns:
            camera id -> (N_cam, 2) world xy (m) of each row of ``tracked[camera]``; NaN where the row has no
            local id or no usable points (the caller falls back to the foot point).
        """
        cameras = tuple(sorted(tracked))
        seen = views or {}
        cam_k, row_k, cls_k, nv_k = [], [], [], []  # the rows with a local id, camera by camera
        for ci, cam in enumerate(cameras):
            d = tracked[cam]
            if d.track_id is None:
                continue
            r = np.flatnonzero(d.track_id >= 0)
            cam_k.append(np.full(r.size, ci, dtype=np.int64))
            row_k.append(r.astype(np.int64))
            cls_k.append(d.class_id[r])
            nv_k.append([seen.get((cam, i), 1) for i in d.track_id[r].tolist()])
        cam_r = np.concatenate(cam_k) if cam_k else np.zeros(0, dtype=np.int64)
        row_r = np.concatenate(row_k) if row_k else np.zeros(0, dtype=np.int64)
        cls = np.concatenate(cls_k).astype(np.int64) if cls_k else np.zeros(0, dtype=np.int64)
        nrows = int(row_r.size)
        caps = self._view_caps(np.array([v for part in nv_k for v in part], dtype=np.int64))
        members = _Members(obj=np.arange(nrows, dtype=np.intp), cam=cam_r, row=row_r,  # one object per row
                           cameras=cameras)
        clouds, vw = self._collect_points(frame, members, cls, tracked, depth_source, mask_source, caps=caps)
        out = {cam: np.full((len(d), 2), np.nan) for cam, d in tracked.items()}
        slot = np.full(nrows, -1, dtype=np.intp)
        slot[vw.obj] = np.arange(vw.obj.size)  # one view per row that had points
        has = slot >= 0
        span = np.searchsorted(cam_r, np.arange(len(cameras) + 1))  # the rows of camera ci: span[ci]:span[ci + 1]
        if nrows:
            cut = None
            if self.config.observe_truncated:  # rows without a view have no position to move
                cut = np.zeros((nrows, 2))
                cut[has] = vw.cut[slot[has]]
            pos = view_positions(clouds, vw, self.priors.size[cls, :2], low=self.config.percentile_low,
                                 high=self.config.percentile_high, cut=cut, compiled=self._use_observe_kernels())
            for ci, cam in enumerate(cameras):
                a, b = int(span[ci]), int(span[ci + 1])
                if b > a:
                    out[cam][row_r[a:b]] = pos[a:b]
            alt: dict[str, npt.NDArray[np.float64]] = {}
            for cam, bad in self._implausible_many(tracked, out, alt).items():
                out[cam][bad] = alt[cam][bad]
        self._raw_pos = {}
        if nrows and self.config.surface_depth:
            far = np.zeros(nrows, dtype=bool)
            far[has] = vw.far[slot[has]]
            self._keep_view_rays(cameras, span, row_r, out, tracked, far)
        lut = {}
        for ci, cam in enumerate(cameras):
            a, b = int(span[ci]), int(span[ci + 1])
            lut[cam] = np.full(len(tracked[cam]), -1, dtype=np.intp)
            lut[cam][row_r[a:b]] = np.arange(a, b)
        self._observed = _Observed(int(frame), lut, clouds, slot, vw, caps)
        return out

    def _keep_view_rays(self, cameras: tuple[str, ...], span: npt.NDArray[np.intp], rows: npt.NDArray[np.int64],
                        out: Mapping[str, npt.NDArray[np.float64]], tracked: Mapping[str, Detections],
                        far: npt.NDArray[np.bool_]) -> None:
        """Keep this frame's accepted depth positions of the single-view rows (``rows[span[c]:span[c + 1]]`` of
        camera ``cameras[c]``; ``out``, after the plausibility checks) with their unit floor rays from their
        cameras, for :meth:`_learn_surface`; rows whose boxes touch a side image border or that show the far
        part (``far``, per row) are left out: their positions do not lie along their rays beyond the object's
        centre."""
        n = rows.size
        pos, u = np.full((n, 2), np.nan), np.full((n, 2), np.nan)
        for ci, cam in enumerate(cameras):
            a, b = int(span[ci]), int(span[ci + 1])
            if b == a:
                continue
            r = rows[a:b]
            left, right = self._side_borders(cam, tracked[cam].xyxy[r])
            p = np.where((left | right | far[a:b])[:, None], np.nan, out[cam][r])
            pos[a:b], u[a:b] = p, floor_rays(self.cameras[cam], p)
        good = np.all(np.isfinite(pos), axis=1) & np.all(np.isfinite(u), axis=1)
        keep = np.flatnonzero(good)
        j = np.full(n, -1, dtype=np.intp)
        j[keep] = np.arange(keep.size)
        self._raw_pos = {}
        for ci, cam in enumerate(cameras):
            a, b = int(span[ci]), int(span[ci + 1])
            self._raw_pos[cam] = np.full(len(tracked[cam]), -1, dtype=np.intp)
            self._raw_pos[cam][rows[a:b]] = j[a:b]
        self._raw_xy, self._raw_u = pos[keep], u[keep]

    def _learn_surface(self, tracks: GlobalTracks) -> None:
        """Count this frame's pairs of views of one track into the surface depth (:class:`SurfaceDepth`): views
        i, j of one object at ``c`` put it at ``p = c + b u`` (``u`` the unit ray from the camera, ``b`` how far
        its depth position lies beyond the centre), so ``b = (p_i - p_j) . (u_i - u_j) / |u_i - u_j|^2``
        whatever ``c`` is; pairs whose rays differ by less than ``surface_min_angle`` are too weak."""
        if not self._raw_xy.shape[0] or len(tracks.member_track) < 2:
            return
        lim2 = (2.0 * np.sin(0.5 * np.radians(self.config.surface_min_angle))) ** 2  # |u_i - u_j|^2 there
        cams = tracks.camera_ids
        mc, mr = tracks.member_camera, tracks.member_row
        k = _kept_rows(mc, mr, cams, self._raw_pos)  # each member's kept view, -1 = none
        ok = k >= 0
        mt, k = tracks.member_track[ok], k[ok]
        order = np.argsort(mt, kind="stable")
        mt, k = mt[order], k[order]
        starts = np.flatnonzero(np.r_[True, mt[1:] != mt[:-1]]) if mt.size else np.zeros(0, dtype=np.intp)
        sizes = np.diff(np.r_[starts, mt.size])
        ia, ib, gc = [], [], []  # the pairs (i < j) of each track's views, tracks of one size at a time
        for size in np.unique(sizes[sizes >= 2]).tolist():
            pairs = self._pairs.get(size)
            if pairs is None:  # np.triu_indices costs ~0.1 ms a call: one table per track size
                pairs = self._pairs.setdefault(size, np.triu_indices(size, 1))
            st = starts[sizes == size]
            ia.append(k[(st[:, None] + pairs[0][None, :]).ravel()])
            ib.append(k[(st[:, None] + pairs[1][None, :]).ravel()])
            gc.append(np.repeat(tracks.class_id[mt[st]], pairs[0].size))
        if not ia:
            return
        a, b, pc = np.concatenate(ia), np.concatenate(ib), np.concatenate(gc).astype(np.int64)
        xy, u = self._raw_xy, self._raw_u
        du = u[a] - u[b]
        nn = np.einsum("ij,ij->i", du, du)
        use = nn >= lim2
        if use.any():  # (the estimates are counted into histograms: their order does not matter)
            est = np.einsum("ij,ij->i", xy[a[use]] - xy[b[use]], du[use]) / nn[use]
            self.surface.add(pc[use], est)

    def _side_borders(self, cam: str, xyxy: npt.NDArray[np.float64]) -> tuple[npt.NDArray[np.bool_],
                                                                               npt.NDArray[np.bool_]]:
        """(k,) each, whether boxes ``xyxy`` (k, 4) of camera ``cam`` touch its left and its right image border."""
        return xyxy[:, 0] <= 1, xyxy[:, 2] >= self.cameras[cam].width - 1

    def _cut_dirs(self, cam: str, xyxy: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """(k, 2) per box of camera ``cam``, the floor direction of the image side it is cut at (the box touches
        the left or right image border: the object goes on beyond it), zero where it is not cut."""
        c = self.cameras[cam]
        out = np.zeros((xyxy.shape[0], 2))
        left, right = self._side_borders(cam, xyxy)
        one = np.flatnonzero(right ^ left)
        if not one.size:
            return out
        b, side = xyxy[one], np.where(right[one], 1.0, -1.0)
        g = c.ground_point(np.concatenate([b[:, [0, 3]], b[:, [2, 3]]]))
        d = g[one.size:] - g[:one.size]
        norm = np.hypot(d[:, 0], d[:, 1])
        ok = np.isfinite(norm) & (norm > 0)
        out[one[ok]] = side[ok, None] * d[ok] / norm[ok, None]
        return out

    def _near_top_hidden(self, cam: str, xyxy: npt.NDArray[np.float64], cls: int, pts: npt.NDArray[np.float64]
                         ) -> bool:
        """Whether a view cut at the image bottom hides the object's near top edge: its nearest points (5th
        percentile of the floor distance from the camera) lie within ``bottom_cut_tolerance`` of where the
        image's bottom row meets the class's top height below the box (else the near face shows above the
        cut, and the points mark it as in any view)."""
        c = self.cameras[cam]
        bottom_mid = np.array([[0.5 * (xyxy[0] + xyxy[2]), c.height - 1.0]])
        clip = c.ground_point(bottom_mid, z=float(self.priors.size[cls, 2]))
        cam_xy = c.centre[:2]
        reach = float(np.hypot(*(clip[0] - cam_xy)))
        near = float(np.percentile(np.hypot(pts[:, 0] - cam_xy[0], pts[:, 1] - cam_xy[1]), 5.0))
        return bool(np.isfinite(reach) and near - reach <= self.config.bottom_cut_tolerance)

    def _implausible(self, cam: str, dets: Detections, xy: npt.NDArray[np.float64]) -> npt.NDArray[np.bool_]:
        """(N,) rows whose depth position ``xy`` (N, 2) the 2D box contradicts: the class's prior box placed
        there projects smaller than the detected box by more than ``observe_range_factor`` (occlusion only
        shrinks boxes: the mask found the background), or it lies farther from the foot point than
        ``observe_foot_factor`` times the class's footprint diagonal (the mask found an occluder); with
        ``observe_box_edges`` from both of the centres the box's edges give (:func:`mtmc3d.lift.edges.edge_centres`;
        a row with neither edge, both cut by the image border, is not checked)."""
        return self._implausible_many({cam: dets}, {cam: xy})[cam]

    def _implausible_many(self, tracked: Mapping[str, Detections], xy: Mapping[str, npt.NDArray[np.float64]],
                          fallback: dict[str, npt.NDArray[np.float64]] | None = None
                          ) -> dict[str, npt.NDArray[np.bool_]]:
        """:meth:`_implausible` of the rows of every camera of ``tracked`` (depth positions ``xy[camera]``) in one
        vectorised pass (each row with its camera's parameters; the matrix products per camera, on the rows the
        per-camera check gives them): camera -> (N_cam,) bool.

        ``fallback``, when given, is filled with camera -> (N_cam, 2) the position to use instead of a rejected
        depth position, NaN where the foot point stands: with ``observe_edge_fallback`` (and
        ``observe_box_edges``), a rejected row whose box edges disagree (their two centres farther apart than the
        check's room: one edge is hidden, by an occluder or the image border) and whose top edge's centre is the
        nearer one to the depth position takes the top's centre; the bottom edge is the one an occluder in front
        hides, and the depth, though off, tells which edge holds."""
        names = [c for c in tracked if len(tracked[c])]
        out = {c: np.zeros(len(tracked[c]), dtype=bool) for c in tracked}
        if fallback is not None:
            fallback.update({c: np.full((len(tracked[c]), 2), np.nan) for c in tracked})
        if not names:
            return out
        alt: npt.NDArray[np.float64] | None = None  # the fallback positions of all rows, when computed
        cams = [self.cameras[c] for c in names]
        counts = np.array([len(tracked[c]) for c in names], dtype=np.int64)
        bounds = np.zeros(len(names) + 1, dtype=np.int64)
        np.cumsum(counts, out=bounds[1:])
        cls = np.concatenate([tracked[c].class_id for c in names])
        xyxy = np.concatenate([tracked[c].xyxy for c in names])
        p = np.concatenate([xy[c] for c in names])
        n = p.shape[0]
        size = self.priors.size[cls]
        tab = np.array([[*c.centre, c.fy, c.cy] for c in cams], dtype=np.float64)
        row = np.repeat(tab, counts, axis=0)  # each row's camera
        with np.errstate(divide="ignore", invalid="ignore"):
            # the prior box's vertical extent in the image, from its near and far edge along the line of sight
            # (the footprint's half-diagonal either side of the position), at floor and top height
            xy0 = np.where(np.isnan(p), 0.0, p)  # np.nan_to_num's values (inf -> the largest finite float)
            np.minimum(np.maximum(xy0, -_FMAX, out=xy0), _FMAX, out=xy0)
            d = xy0 - row[:, :2]
            u = d / np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9)[:, None]
            r = 0.5 * np.hypot(size[:, 0], size[:, 1])
            ru = r[:, None] * u
            pts = np.empty((n, 4, 3))
            pts[:, :2, :2] = (xy0 - ru)[:, None, :]  # near edge (xy - r u), at floor and top height
            pts[:, 2:, :2] = (xy0 + ru)[:, None, :]  # far edge
            pts[:, 0::2, 2] = 0.0  # floor height
            pts[:, 1::2, 2] = size[:, 2:3]  # top height
            Xc = np.empty((4 * n, 3))
            flat = pts.reshape(-1, 3)
            for k, c in enumerate(cams):  # Camera.project's camera frame, per camera on its 4 N_cam rows
                a, e = 4 * int(bounds[k]), 4 * int(bounds[k + 1])
                Xc[a:e] = flat[a:e] @ c.R.T + c.t
            zc = Xc[:, 2].reshape(n, 4)
            v = (np.repeat(row[:, 3], 4) * Xc[:, 1] / Xc[:, 2] + np.repeat(row[:, 4], 4)).reshape(n, 4)
            expected = np.where(np.logical_and.reduce(zc > 0, axis=1),
                                np.maximum.reduce(v, axis=1) - np.minimum.reduce(v, axis=1), np.inf)
            px = xyxy[:, 3] - xyxy[:, 1]
            bad = expected * self.config.observe_range_factor < px
            room = self.config.observe_foot_factor * np.hypot(size[:, 0], size[:, 1])
            if self.config.observe_box_edges:
                foot, top = edge_centres_many(cams, bounds.tolist(), xyxy, size, self.priors.edge_offset[cls])
                d0 = np.hypot(p[:, 0] - foot[:, 0], p[:, 1] - foot[:, 1])
                d1 = np.hypot(p[:, 0] - top[:, 0], p[:, 1] - top[:, 1])
                k0, k1 = np.isfinite(d0), np.isfinite(d1)  # no edge to check against (both cut): the depth stands
                bad |= (k0 | k1) & ~((k0 & (d0 <= room)) | (k1 & (d1 <= room)))
                if fallback is not None and self.config.observe_edge_fallback:
                    apart = np.hypot(foot[:, 0] - top[:, 0], foot[:, 1] - top[:, 1]) > room  # NaN -> False
                    use_top = bad & k0 & k1 & apart & (d1 < d0)
                    alt = np.where(use_top[:, None], top, np.nan)
            else:
                for k, (name, c) in enumerate(zip(names, cams, strict=True)):
                    a, e = int(bounds[k]), int(bounds[k + 1])
                    g = c.ground_point(tracked[name].bottom_centre)
                    bad[a:e] |= np.hypot(*(p[a:e] - g).T) > room[a:e]
        self.stats["observe_implausible"] += int(np.count_nonzero(bad & np.isfinite(p[:, 0]) & np.isfinite(p[:, 1])))
        for k, name in enumerate(names):
            out[name] = bad[int(bounds[k]):int(bounds[k + 1])]
            if alt is not None and fallback is not None:
                fallback[name] = alt[int(bounds[k]):int(bounds[k + 1])]
        return out

    def update(self, frame: int, tracks: GlobalTracks, tracked: Mapping[str, Detections],
               depth_source: DepthSource | None = None, mask_source: MaskSource | None = None) -> Boxes3D:
        """3D boxes of the output tracks of one frame.

        Args:
            frame: AIC frame number (frames must come in increasing order).
            tracks: the output tracks with their member views (an :class:`~mtmc3d.mtmc.MTMCFrame`).
            tracked: camera id -> tracked 2D boxes of this frame (the rows the members point to).
            depth_source: ``camera_id -> (H, W) float32 depth in metres (NaN invalid) or None``.
            mask_source: ``camera_id -> auxiliary segmenter input`` (instance map / image) or None.

        Returns:
            One box per output track (fewer after fusion), ``track_id`` = global id, world frame.
        """
        self.fitted_ids = np.zeros(0, dtype=np.int64)
        cls, gxy = tracks.class_id, tracks.xy
        good = np.all(np.isfinite(gxy), axis=1) & (cls >= 0) & (cls < self.priors.size.shape[0])
        if not np.all(good):
            self._warn("bad_track", int((~good).sum()), frame)
            tracks = tracks.select(np.flatnonzero(good))
        if len(tracks) == 0:
            return Boxes3D.empty()
        ids, cls, gxy, score = tracks.track_id, tracks.class_id, tracks.xy, tracks.score
        members = _Members.of(tracks)
        if self.config.surface_depth and self._observed is not None and self._observed.frame == frame:
            self._learn_surface(tracks)
        self._raw_pos = {}
        if self.config.mode == "baseline":
            yaw = self._yaw(frame, ids, cls, gxy)
            return baseline_boxes(ids, cls, gxy, score, self.priors, yaw)
        if self._observed is not None and self._observed.frame == frame:
            clouds, views = self._pooled(members, len(tracks), self._observed)
        else:
            clouds, views = self._collect_points(frame, members, cls, tracked, depth_source, mask_source)
        self._observed = None
        boxes = self._fit(frame, ids, cls, gxy, score, clouds, views, members, tracked)
        if self.config.fusion and len(boxes) > 1:
            t0 = self.timer.clock()
            n0 = len(boxes)
            apart = _share_a_camera(members, len(boxes)) if self.config.fusion_apart else None
            boxes = fuse_boxes(boxes, self.config.fusion_ioa, same_class=self.config.fusion_classes == "same",
                               apart=apart)
            self.stats["fused"] += n0 - len(boxes)
            self._time("fusion", self.timer.clock() - t0)
        return boxes

    # ------------------------------------------------------------------------------------------- steps
    def _time(self, step: str, seconds: float) -> None:
        """``seconds`` of ``step`` (:data:`STAGES`), a sub-stage of the timer's stage being timed."""
        self.timer.add(self.timer.child(step), seconds)

    def _warn(self, reason: str, n: int, frame: int, camera: str | None = None) -> None:
        if n <= 0:
            return
        if self.warnings[reason] == 0:  # an expected fallback: counted, reported with the end-of-run counters
            where = f"camera {camera}: " if camera else ""
            log.info("lift: %sframe %d: %s (objects left without usable points get the baseline box; "
                     "further cases are counted: lift_%s in the run's counters)", where, frame,
                     reason.replace("_", " "), reason)
        self.warnings[reason] += n

    def _yaw(self, frame: int, ids: npt.NDArray[np.int64], cls: npt.NDArray[np.int64],
             xy: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        if not self.config.yaw_refine:
            return np.full(ids.shape[0], self.config.default_yaw)
        return self.yaw.update(frame, ids, cls, xy)

    def _camera_depth(self, frame: int, cam: str, depth_source: DepthSource | None, views: int = 1) -> Any:
        geom = self.geometry[cam]
        try:
            depth = None if depth_source is None else depth_source(cam)
        except DepthFileError as exc:
            if self.on_bad_depth != "skip":
                raise  # an unreadable or wrong-kind depth file stops the run, naming it
            key = f"depth_lost_views.{cam}.{exc.reason}"  # the camera's views of this frame go without depth
            if self.warnings[key] == 0:  # `track` warns with the count at the end of the run
                log.info("lift: run.on_bad_depth=skip: going on without depth where it fails: %s", exc)
            self.warnings[key] += views
            self.warnings["depth_lost_views"] += views
            return None
        except (OSError, KeyError, ValueError) as exc:
            log.debug("lift: camera %s: frame %d: depth source failed: %s", cam, frame, exc)
            depth = None
        if depth is None:
            self._warn("depth_missing", 1, frame, cam)
            return None
        depth = np.asarray(depth)
        if depth.shape != geom.shape or not np.issubdtype(depth.dtype, np.number):
            self._warn("depth_shape", 1, frame, cam)
            return None
        return depth

    def _view_caps(self, n_views: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
        """(n,) pixel cap of one view of objects seen by ``n_views`` (n,) cameras each (0 = none)."""
        per_view, total = self.config.max_pixels_per_view, self.config.max_pixels_per_object
        n_views = np.asarray(n_views, dtype=np.int64)
        if total <= 0:
            return np.full(n_views.shape[0], per_view, dtype=np.int64)
        share = np.maximum(1, total // np.maximum(n_views, 1))
        return share if per_view <= 0 else np.minimum(per_view, share)

    def _mask_steps(self, cam: str, xyxy: np.ndarray) -> np.ndarray:
        """(N,) per-box mask sampling steps from the clipped box areas (``mask_max_pixels``)."""
        geom = self.geometry[cam]
        roi = clip_rois(xyxy, geom.camera.width, geom.camera.height)
        area = (roi[:, 2] - roi[:, 0]) * (roi[:, 3] - roi[:, 1])
        cap = self.config.mask_max_pixels
        if cap <= 0:
            return np.ones(len(roi), dtype=np.int64)
        return np.maximum(1, np.ceil(np.sqrt(area / cap))).astype(np.int64)

    def _collect_points(self, frame: int, members: _Members, cls: np.ndarray,
                        tracked: Mapping[str, Detections],
                        depth_source: DepthSource | None,
                        mask_source: MaskSource | None, caps: npt.NDArray[np.int64] | None = None
                        ) -> tuple[Clouds, _Views]:
        """The point clouds of the objects (``cls``: (n,) their classes) from their member views: per
        camera (in name order) the views' masks, their samples and one back-projection; each object's cloud
        is its views' points in camera order (``caps``: (n,) per-view pixel caps, default from the views per
        object). The views come in camera order."""
        cfg = self.config
        n = cls.shape[0]
        caps = self._view_caps(members.counts(n)) if caps is None else np.asarray(caps, dtype=np.int64)
        eps = np.asarray(cfg.eps)
        spacing = cfg.max_spacing_factor * eps[np.clip(cls, 0, eps.shape[0] - 1)]
        seg_obj, seg_n, seg_p, seg_w = [], [], [], []  # per camera: the views with points, their points
        v_obj, v_xy, v_w, v_far, v_cut = [], [], [], [], []
        for ci in sorted(np.unique(members.cam).tolist(), key=lambda k: members.cameras[k]):
            cam = members.cameras[ci]
            sel = members.cam == ci
            obj_c, row_c = members.obj[sel], members.row[sel]
            dets = tracked.get(cam)
            if cam not in self.geometry or dets is None:
                self._warn("unknown_camera", int(obj_c.size), frame, cam)
                continue
            ok = (row_c >= 0) & (row_c < len(dets))
            n_ok = int(np.count_nonzero(ok))
            self._warn("bad_member_row", int(obj_c.size - n_ok), frame, cam)
            if not n_ok:
                continue
            obj_c, row_c = obj_c[ok], row_c[ok]
            depth = self._camera_depth(frame, cam, depth_source, n_ok)
            if depth is None:
                continue
            t0 = self.timer.clock()
            aux = mask_source(cam) if mask_source is not None else None
            view = CameraView(self.geometry[cam], frame, depth, aux)
            steps = self._mask_steps(cam, dets.xyxy)
            masks = erode_union(self.segmenter.segment(view, dets.xyxy, dets.class_id, steps), cfg.erosion_kernel,
                                self.geometry[cam].shape)
            t1 = self.timer.clock()
            geom = self.geometry[cam]
            inside = ~masks.outside[row_c]
            n_in = int(np.count_nonzero(inside))
            self._warn("box_outside", n_ok - n_in, frame, cam)
            if n_in:  # the samples of all views of the camera at once, then one back-projection
                t_in, r_in = obj_c[inside], row_c[inside]
                rr, cc, z, counts, wts = camera_samples(
                    geom, depth, masks.roi, masks.masks, masks.step, r_in.tolist(), caps[t_in].tolist(),
                    spacing[t_in].tolist(), stride=cfg.pixel_stride, depth_min=cfg.depth_min,
                    depth_max=cfg.depth_max, compiled=self._use_observe_kernels(), flat=masks.flat)
                has = counts > 0
                self._warn("empty_mask_or_invalid_depth", n_in - int(np.count_nonzero(has)), frame, cam)
                pts = geom.backproject(rr, cc, z)
                wv = wts * self.pixel_weight[cam]
                far = np.zeros(n_in, dtype=bool)
                if cfg.fit_bottom_cut:  # a low rigid object cut at the image bottom: does it hide its near top?
                    bottom = self.cameras[cam].height - 1
                    cand = np.flatnonzero(has & self._low[cls[t_in]] & (dets.xyxy[r_in, 3] >= bottom))
                    if cand.size:
                        ends = np.cumsum(counts)
                        for a in cand.tolist():
                            far[a] = self._near_top_hidden(cam, dets.xyxy[r_in[a]], int(cls[t_in[a]]),
                                                           pts[ends[a] - counts[a]:ends[a]])
                cuts = self._cut_dirs(cam, dets.xyxy[r_in[has]]) \
                    if cfg.fit_truncated or cfg.observe_truncated else np.zeros((int(has.sum()), 2))
                seg_obj.append(t_in[has])
                seg_n.append(counts[has])
                seg_p.append(pts)
                seg_w.append(np.repeat(wv, counts))
                v_obj.append(t_in[has])
                v_xy.append(np.broadcast_to(geom.camera.centre[:2], (cuts.shape[0], 2)))
                v_w.append(_repeat_sums(wv, counts)[has])
                v_far.append(far[has])
                v_cut.append(cuts)
            self._time("mask", t1 - t0)
            self._time("backproject", self.timer.clock() - t1)
        views = _Views(obj=np.concatenate(v_obj).astype(np.intp) if v_obj else np.zeros(0, dtype=np.intp),
                       xy=np.concatenate(v_xy) if v_xy else np.zeros((0, 2)),
                       weight=np.concatenate(v_w) if v_w else np.zeros(0),
                       far=np.concatenate(v_far) if v_far else np.zeros(0, dtype=bool),
                       cut=np.concatenate(v_cut) if v_cut else np.zeros((0, 2)))
        if not seg_obj:
            return Clouds.empty(n), views
        sobj, scnt = np.concatenate(seg_obj), np.concatenate(seg_n)
        P, W = np.concatenate(seg_p), np.concatenate(seg_w)
        if sobj.size > 1 and not np.all(sobj[1:] > sobj[:-1]):  # by object, each object's views in camera order
            order = np.argsort(sobj, kind="stable")
            idx = segment_index((np.cumsum(scnt) - scnt)[order], scnt[order])
            P, W = P[idx], W[idx]
        per = np.zeros(n, dtype=np.int64)
        np.add.at(per, sobj, scnt)
        return Clouds(P, W, np.r_[0, np.cumsum(per)].astype(np.int64)), views

    def _boxes2d(self, members: _Members, tracked: Mapping[str, Detections],
                 objects: npt.NDArray[np.intp]) -> _Boxes2D:
        """The detected boxes of every member view of ``objects`` (increasing object indices; rows outside
        ``tracked`` or of unknown cameras skipped); ``obj`` indexes ``objects``."""
        obj, cam, rows = [], [], []
        slot = {k: t for t, k in enumerate(objects.tolist())}
        for k, c, r in zip(members.obj.tolist(), members.cam.tolist(), members.row.tolist(), strict=True):
            t = slot.get(k)
            if t is None:
                continue
            name = members.cameras[c]
            dets = tracked.get(name)
            if dets is not None and name in self._cam_index and 0 <= r < len(dets):
                obj.append(t)
                cam.append(self._cam_index[name])
                rows.append(dets.xyxy[r])
        ci = np.asarray(cam, dtype=np.int64)
        return _Boxes2D(obj=np.asarray(obj, dtype=np.intp), cam=ci, P=self._cam_P[ci], wh=self._cam_wh[ci],
                        xyxy=np.asarray(rows, dtype=np.float64).reshape(-1, 4))

    def _pooled(self, members: _Members, n: int, seen: _Observed) -> tuple[Clouds, _Views]:
        """The clouds of the objects ``members`` from the rows' points kept by :meth:`observe`. A view sampled
        with a higher per-view cap than the object's now (it gained cameras since the previous frame) is thinned
        with a fixed stride, its weights scaled to keep its total; where the caps agree the clouds equal
        :meth:`_collect_points`'. The kept points copied once, the thinned views' weights scaled per view."""
        rank = np.argsort(np.argsort(np.array(members.cameras, dtype=object), kind="stable"), kind="stable")
        order = np.lexsort((np.arange(members.obj.size), rank[members.cam], members.obj))  # camera name order
        mo, mc, mr = members.obj[order], members.cam[order], members.row[order]
        k = _kept_rows(mc, mr, members.cameras, seen.lut)  # each member's row in the kept rows
        got = k >= 0
        mo, k = mo[got], k[got]
        cap = self._view_caps(members.counts(n))[mo]
        cb = seen.clouds.bounds
        start, npts = cb[k], cb[k + 1] - cb[k]
        thin = (cap > 0) & (cap < seen.caps[k]) & (npts > cap)  # sampled for fewer views than it has now
        stride = np.where(thin, -(-npts // np.maximum(cap, 1)), 1)
        taken = -(-npts // stride)
        ends = np.cumsum(taken)
        segs = list(zip(start.tolist(), (start + npts).tolist(), stride.tolist(), strict=True))
        sp, sw = seen.clouds.points, seen.clouds.weights  # contiguous slices copy faster than a gather
        P = np.concatenate([sp[a:b:t] for a, b, t in segs]) if segs else np.zeros((0, 3))
        W = np.concatenate([sw[a:b:t] for a, b, t in segs]) if segs else np.zeros(0)
        for a in np.flatnonzero(thin).tolist():  # keep the view's total weight
            total = seen.clouds.weights[start[a]:start[a] + npts[a]].sum()
            w = W[ends[a] - taken[a]:ends[a]]
            W[ends[a] - taken[a]:ends[a]] = w * (total / max(w.sum(), 1e-300))
        per = np.zeros(n, dtype=np.int64)
        np.add.at(per, mo, taken)
        j = seen.slot[k]
        v = (taken > 0) & (j >= 0)
        j = j[v]
        vw = seen.views
        views = _Views(obj=mo[v].astype(np.intp), xy=vw.xy[j], weight=vw.weight[j], far=vw.far[j], cut=vw.cut[j])
        return Clouds(P, W, np.r_[0, np.cumsum(per)].astype(np.int64)), views

    def _still_yaw(self, frame: int, ids: npt.NDArray[np.int64], cls: npt.NDArray[np.int64],
                   fitted: npt.NDArray[np.bool_], stats: list[ClusterStats | None],
                   yaw: npt.NDArray[np.float64]) -> npt.NDArray[np.bool_]:
        """In place: the yaw of objects without a motion heading (or of a class without learned heading samples;
        with ``static_yaw = "stopped"`` also of tracks that did not move over their last yaw interval).

        Fitted still objects take the footprint of their cloud (:func:`mtmc3d.lift.footprint.footprint_yaw`),
        estimated once per ``footprint_interval`` frames and held in between (a still object turns slowly), for
        all objects due in one call (:func:`mtmc3d.lift.footprint.footprint_yaws`, the numba kernel with
        ``lift.kernels``). Returns the still objects of box-shaped classes (learned
        ``box_yaw_error`` within ``silhouette_max_error``) without a decided footprint: their yaw comes from
        their 2D boxes once their centres are fitted (:meth:`_silhouette_yaw`). With ``still_yaw_hold`` the
        others keep the last yaw decided for them (footprint or silhouette) where that is newer than their
        motion heading."""
        cfg = self.config
        still = ~self.yaw.has_heading(ids) | (self.priors.heading_samples[cls] == 0)
        if cfg.static_yaw == "stopped":
            still |= ~self.yaw.moving(ids)
        boxy = np.zeros(ids.shape[0], dtype=bool)
        if cfg.silhouette_max_error > 0:
            with np.errstate(invalid="ignore"):
                boxy = still & (self.priors.box_yaw_error[cls] <= cfg.silhouette_max_error)
        fresh = np.zeros(ids.shape[0], dtype=bool)  # a footprint decided within the footprint interval
        held = self._footprints
        cand = np.flatnonzero(fitted & still).tolist()
        due: list[int] = []  # the objects whose footprint is estimated now (all at once), in order
        now: set[int] = set()
        for k in cand:
            gid = int(ids[k])
            got = (frame, None) if gid in now else held.get(gid)  # a repeated id sees the first one's
            if got is None or frame - got[0] >= cfg.footprint_interval or frame < got[0]:
                due.append(k)
                now.add(gid)
        clouds = [st.points for k in due if (st := stats[k]) is not None]  # (m, 3) world points
        got_fp = footprint_yaws([p[:, :2] for p in clouds], self.priors.size[cls[due], :2],
                                compiled=bool(due) and self._use_kernels())
        if cfg.principal_yaw_ratio > 0:
            self._calibrate_axes(frame, cls, fitted & ~still, stats, yaw)
            if np.isnan(got_fp).any():
                und = np.flatnonzero(np.isnan(got_fp))
                got_fp[und] = self._axis_yaw(cls[np.asarray(due, dtype=np.intp)[und]],
                                             [clouds[i] for i in und.tolist()])
        est = dict(zip(due, got_fp.tolist(), strict=True))
        for k in cand:
            gid = int(ids[k])
            got = held.get(gid)
            if k in est:
                got = (frame, None if np.isnan(est[k]) else est[k])
                held[gid] = got
                if got[1] is not None:
                    self._decided[gid] = got
            if got[1] is not None:
                yaw[k] = got[1]
                fresh[k] = True
                self.stats["footprint_yaw"] += 1
        if cfg.still_yaw_hold:
            since = self.yaw.heading_frames(ids)
            for k in np.flatnonzero(still & ~fresh):
                got = self._decided.get(int(ids[k]))
                if got is not None and got[0] > since[k]:
                    yaw[k] = got[1]
                    self.stats["held_yaw"] += 1
        for per_track in (held, self._decided):  # bounded: drop the tracks not refreshed for a while
            if len(per_track) > 4 * max(len(ids), 64):
                for gid in [g for g, (f, _) in per_track.items() if frame - f > cfg.yaw_forget_frames]:
                    del per_track[gid]
        return boxy & ~fresh

    def _moving_footprint(self, frame: int, ids: npt.NDArray[np.int64], cls: npt.NDArray[np.int64],
                          fitted: npt.NDArray[np.bool_], stats: list[ClusterStats | None],
                          yaw: npt.NDArray[np.float64]) -> None:
        """In place: moving fitted objects of box-shaped classes (not walkers; elongated priors) take their cloud's
        footprint yaw (:func:`mtmc3d.lift.footprint.footprint_yaws`, every frame: a turning vehicle's yaw
        changes) where it is decided and lies within ``moving_footprint_tol`` degrees of their motion heading
        modulo pi (a box is symmetric under a half turn), on the heading's side; elsewhere the heading stays.
        The footprint only says how the box lies, the heading which way it goes; a footprint far off the
        heading is a partial face fitted the wrong way round."""
        moving = fitted & self.yaw.has_heading(ids) & self.yaw.moving(ids) & (self.priors.heading_samples[cls] > 0)
        moving &= ~is_pedestrian(cls) & self._elongated(cls)
        wl = self.priors.size[cls, :2]
        k = np.flatnonzero(moving)
        if not k.size:
            return
        fp = footprint_yaws([stats[i].points[:, :2] for i in k.tolist()],  # type: ignore[union-attr]
                            wl[k], compiled=self._use_kernels())
        und = np.flatnonzero(np.isnan(fp))
        if und.size and self.config.moving_axis_lag > 0:
            fp[und] = self._moving_axis(frame, ids[k[und]], cls[k[und]], [stats[i] for i in k[und].tolist()],
                                        yaw[k[und]])
        d = wrap_half_turn(fp - yaw[k])  # footprint - heading, modulo pi
        ok = np.isfinite(d) & (np.abs(d) <= np.radians(self.config.moving_footprint_tol))
        yaw[k[ok]] = wrap_angle(yaw[k[ok]] + d[ok])
        self.stats["moving_footprint_yaw"] += int(ok.sum())

    def _moving_axis(self, frame: int, ids: npt.NDArray[np.int64], cls: npt.NDArray[np.int64],
                     stats: list[ClusterStats], heading: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """(n,) yaw of moving vehicles whose footprint is undecided (a box seen from above, a filled rectangle)
        from their cloud's principal axis, where their class has shown along which side of the box it lies
        (every frame, against the heading) and that it changes less than the heading over
        ``moving_axis_lag`` frames (:class:`mtmc3d.lift.footprint.Steadiness`); NaN elsewhere."""
        ax = principal_axes([st.points for st in stats], min_ratio=self.config.principal_yaw_ratio)
        long_side = self._long_side(cls)
        self._vehicle_axes.add(cls, ax, heading + long_side)
        self._steadiness.add(frame, ids, cls, heading, ax)  # changes modulo pi: the box side does not matter
        y = ax - self._vehicle_axes.offset(cls, assume_long_side=False) - long_side
        return np.where(self._steadiness.second_steadier(cls), y, np.nan)

    def _long_side(self, cls: npt.NDArray[np.int64]) -> npt.NDArray[np.float64]:
        """(n,) angle of each class's box long side from its yaw (0: along local x, pi/2: along local y)."""
        wl = self.priors.size[cls, :2]
        return np.where(wl[:, 0] >= wl[:, 1], 0.0, 0.5 * np.pi)

    def _elongated(self, cls: npt.NDArray[np.int64]) -> npt.NDArray[np.bool_]:
        """(n,) whether each class's prior footprint is elongated (long side at least ``MIN_ASPECT`` times the
        short): only then does its orientation show in, and matter to, its box."""
        wl = self.priors.size[cls, :2]
        return wl.max(axis=1) >= MIN_ASPECT * wl.min(axis=1)

    def _calibrate_axes(self, frame: int, cls: npt.NDArray[np.int64], moving: npt.NDArray[np.bool_],
                        stats: list[ClusterStats | None], yaw: npt.NDArray[np.float64]) -> None:
        """Every ``principal_sample_interval`` frames: the principal axes of the fitted objects whose yaw their
        motion gives, against their box's long side, into the per-class :class:`AxisCalibration`."""
        cfg = self.config
        if frame % cfg.principal_sample_interval:
            return
        k = [i for i in np.flatnonzero(moving & is_pedestrian(cls)).tolist() if stats[i] is not None]
        if not k:
            return
        kk = np.asarray(k, dtype=np.intp)
        axes = principal_axes([stats[i].points for i in k],  # type: ignore[union-attr]
                              min_z=cfg.principal_min_height * self.priors.size[cls[kk], 2],
                              min_ratio=cfg.principal_yaw_ratio)
        self._axes.add(cls[kk], axes, yaw[kk] + self._long_side(cls[kk]))

    def _axis_yaw(self, cls: npt.NDArray[np.int64], clouds: list[Any]) -> npt.NDArray[np.float64]:
        """(n,) yaw of still blobs from their principal axis where their class is calibrated (else NaN)."""
        off = self._axes.offset(cls)
        out = np.full(cls.shape[0], np.nan)
        todo = np.flatnonzero(np.isfinite(off) & self._elongated(cls) & is_pedestrian(cls))
        if todo.size:
            axes = principal_axes([clouds[i] for i in todo.tolist()],
                                  min_z=self.config.principal_min_height * self.priors.size[cls[todo], 2],
                                  min_ratio=self.config.principal_yaw_ratio)
            y = axes - off[todo] - self._long_side(cls[todo])
            out[todo] = wrap_half_turn(y)
        return out

    def _silhouette_yaw(self, frame: int, ids: npt.NDArray[np.int64], cls: npt.NDArray[np.int64],
                        boxy: npt.NDArray[np.bool_], centre_xy: npt.NDArray[np.float64],
                        members: _Members, tracked: Mapping[str, Detections],
                        yaw: npt.NDArray[np.float64]) -> None:
        """In place: the yaw of the objects ``boxy`` from their 2D boxes in two or more cameras at ``centre_xy``
        ((n, 2), or (n, SILHOUETTE_STEPS, 2): a centre per candidate yaw, :meth:`_centres_per_yaw`;
        :func:`mtmc3d.lift.boxyaw.silhouette_yaw`); undecided ones keep their yaw (the last decided one with
        ``still_yaw_hold``, see :meth:`_still_yaw`). The yaw decided for a track within the last
        ``SILHOUETTE_HOLD_FRAMES`` frames stays unless the boxes clearly favour another
        (``lift.silhouette_hysteresis``)."""
        which = np.flatnonzero(boxy)
        b = self._boxes2d(members, tracked, which)
        prev = np.full(which.size, np.nan)  # the still yaw decided within the last few frames
        for r, k in enumerate(which.tolist()):
            got = self._decided.get(int(ids[k]))
            if got is not None and frame - got[0] <= SILHOUETTE_HOLD_FRAMES:
                prev[r] = got[1]
        sil = silhouette_yaw(centre_xy[which], self.priors.size[cls[which]], b.obj, b.P, b.wh, b.xyxy, b.cam,
                             previous=prev, hysteresis=self.config.silhouette_hysteresis)
        for k, v in zip(which.tolist(), sil.tolist(), strict=True):
            if np.isfinite(v):
                self._decided[int(ids[k])] = (frame, float(v))
                yaw[k] = v
                self.stats["silhouette_yaw"] += 1

    def _fit(self, frame: int, ids: npt.NDArray[np.int64], cls: npt.NDArray[np.int64], gxy: npt.NDArray[np.float64],
             score: npt.NDArray[np.float64], clouds: Clouds, views: _Views,
             members: _Members, tracked: Mapping[str, Detections]) -> Boxes3D:
        cfg = self.config
        n = ids.shape[0]
        stats: list[ClusterStats | None] = [None] * n
        t0 = self.timer.clock()
        counts = clouds.counts
        enough_mask = counts >= cfg.min_points
        enough = np.flatnonzero(enough_mask).tolist()
        eps = np.asarray(cfg.eps, dtype=np.float64)[cls[enough]]
        obj = np.repeat(np.arange(len(enough)), counts[enough])
        pts, wts = clouds.select(enough_mask)
        got = select_clusters(pts, wts, obj, len(enough), voxel=cfg.voxel_size, eps=eps, min_samples=cfg.min_samples,
                              height_percentile=cfg.height_percentile, pool=self._helper(),
                              compiled=self._use_kernels(), **self._anchor(gxy[enough], cls[enough]))
        for k, st in zip(enough, got, strict=True):
            stats[k] = st
        self._warn("no_cluster", sum(1 for k in enough if stats[k] is None), frame)
        if cfg.far_cluster_fallback and cfg.cluster_anchor > 0:
            self._drop_far(stats, cls, gxy)  # counted as far_cluster, not as no_cluster
        t1 = self.timer.clock()
        fitted = np.array([s is not None for s in stats], dtype=bool)
        self.fitted_ids = ids[fitted]  # the global ids boxed from a cloud this frame (the track state reads it)
        self._warn("no_points", int(np.count_nonzero(~fitted & ~enough_mask)), frame)
        centre_xy = gxy.copy()
        for k in np.flatnonzero(fitted):
            centre_xy[k] = stats[k].centre_xy  # type: ignore[union-attr]
        yaw = self._yaw(frame, ids, cls, centre_xy if cfg.yaw_source == "box" else gxy)
        boxy = np.zeros(n, dtype=bool)
        if cfg.static_yaw != "default" and cfg.yaw_refine:
            boxy = self._still_yaw(frame, ids, cls, fitted, stats, yaw)
        if cfg.moving_footprint_tol > 0 and cfg.yaw_refine:
            self._moving_footprint(frame, ids, cls, fitted, stats, yaw)
        boxes = baseline_boxes(ids, cls, gxy, score, self.priors, yaw)
        centre, size = boxes.centre.copy(), boxes.size.copy()
        fit_idx = np.flatnonzero(fitted)
        if fit_idx.size:
            self._extents(frame, fit_idx, stats, cls, yaw, views, centre, size)
        if boxy.any():  # the silhouette yaw at the fitted centres, then the extents again with it
            before = yaw.copy()
            at = centre[:, :2]
            if cfg.silhouette_refit:
                at = self._centres_per_yaw(boxy & fitted, stats, cls, views, centre)
            self._silhouette_yaw(frame, ids, cls, boxy, at, members, tracked, yaw)
            redo = fit_idx[yaw[fit_idx] != before[fit_idx]]
            if redo.size:
                self._extents(frame, redo, stats, cls, yaw, views, centre, size, count=False)
        if cfg.yaw_second == "fitted" and cfg.yaw_refine and cfg.yaw_source == "box":
            self.yaw.add_second(frame, ids[fit_idx], centre[fit_idx, :2])  # for the next samples' headings
        self.stats["baseline"] += n - int(fitted.sum())
        self._time("dbscan", t1 - t0)
        self._time("fit", self.timer.clock() - t1)
        return boxes.with_(centre=centre, size=size, yaw=yaw)

    def _drop_far(self, stats: list[ClusterStats | None], cls: npt.NDArray[np.int64],
                  gxy: npt.NDArray[np.float64]) -> None:
        """In place: forget the clusters farther than ``cluster_anchor`` footprint diagonals from their track's
        multi-camera position (``lift.far_cluster_fallback``; the box goes to that position at the prior
        size), unless another track of the class lies that near the cluster (it is that object's cloud: the
        box keeps it, and fusion merges the two tracks' boxes)."""
        k = np.array([i for i, st in enumerate(stats) if st is not None], dtype=np.intp)
        if k.size == 0:
            return
        centre = np.array([stats[i].centre_xy for i in k.tolist()])  # type: ignore[union-attr]
        radius = self._anchor_radius(cls)
        far = np.hypot(*(centre - gxy[k]).T) > radius[k]
        if not far.any():
            return
        k, centre = k[far], centre[far]
        d = np.hypot(*(centre[:, None, :] - gxy[None, :, :]).transpose(2, 0, 1))  # (far, all tracks)
        other = (cls[None, :] == cls[k][:, None]) & (np.arange(cls.size)[None, :] != k[:, None])
        claimed = np.any(other & (d <= radius[k][:, None]), axis=1)
        for i in k[~claimed].tolist():
            stats[i] = None
        self.stats["far_cluster"] += int((~claimed).sum())

    def _anchor(self, gxy: npt.NDArray[np.float64], cls: npt.NDArray[np.int64]) -> dict[str, Any]:
        """The cluster selection's preference (``lift.cluster_anchor``): clusters within that many footprint
        diagonals of the tracks' multi-camera positions ``gxy``."""
        if self.config.cluster_anchor <= 0:
            return {}
        return {"anchor": gxy, "radius": self._anchor_radius(cls)}

    def _anchor_radius(self, cls: npt.NDArray[np.int64]) -> npt.NDArray[np.float64]:
        """(n,) ``cluster_anchor`` footprint diagonals (prior w, l) of objects of classes ``cls``."""
        size = self.priors.size[cls]
        return self.config.cluster_anchor * np.hypot(size[:, 0], size[:, 1])

    def _centres_per_yaw(self, objects: npt.NDArray[np.bool_], stats: list[ClusterStats | None],
                         cls: npt.NDArray[np.int64], views: _Views, centre: npt.NDArray[np.float64]
                         ) -> npt.NDArray[np.float64]:
        """(n, SILHOUETTE_STEPS, 2) the xy centre of every object at each of the silhouette's candidate yaws:
        for the fitted ``objects`` the box fitted to their cluster at that yaw (a box on a partial cloud moves
        with the yaw it is fitted at; clusters thinned with a fixed stride to at most ``SILHOUETTE_POINTS``
        points: these centres only rank the candidates, the chosen yaw's box is fitted to the whole cluster),
        for the others (or a non-finite fit) ``centre``'s."""
        k = SILHOUETTE_STEPS
        out = np.repeat(centre[:, None, :2], k, axis=1)
        which = np.flatnonzero(objects)
        if which.size:
            theta = np.arange(k) * (np.pi / k)
            thin = list(stats)
            for i in which.tolist():
                st = stats[i]
                step = -(-st.points.shape[0] // SILHOUETTE_POINTS)  # type: ignore[union-attr]
                if step > 1:
                    thin[i] = ClusterStats(st.points[::step], st.weights[::step], st.centre_xy,  # type: ignore[union-attr]
                                           st.height)  # type: ignore[union-attr]
            ck, _, good = self._extent_rows(np.repeat(which, k), thin, cls, np.tile(theta, which.size), views)
            got = out[which].reshape(-1, 2)
            got[good] = ck[good, :2]
            out[which] = got.reshape(which.size, k, 2)
        return out

    def _extents(self, frame: int, fit_idx: npt.NDArray[np.intp], stats: list[ClusterStats | None],
                 cls: npt.NDArray[np.int64], yaw: npt.NDArray[np.float64], views: _Views,
                 centre: npt.NDArray[np.float64], size: npt.NDArray[np.float64], *, count: bool = True) -> None:
        """In place: the centres and sizes of the fitted objects ``fit_idx`` from their clusters at ``yaw``
        (``centre``, ``size``: (n, 3) of all objects; an object whose fit is not finite keeps its entry)."""
        ck, sz, good = self._extent_rows(fit_idx, stats, cls, yaw[fit_idx], views, count=count)
        centre[fit_idx[good]], size[fit_idx[good]] = ck[good], sz[good]
        if count:
            self.stats["fitted"] += int(good.sum())
            self._warn("non_finite_fit", int((~good).sum()), frame)

    def _extent_rows(self, rows: npt.NDArray[np.intp], stats: list[ClusterStats | None], cls: npt.NDArray[np.int64],
                     yaw_rows: npt.NDArray[np.float64], views: _Views, *, count: bool = False
                     ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.bool_]]:
        """``(centre (m, 3), size (m, 3), finite (m,))`` of the fitted objects ``rows`` (indices into the frame's
        objects; one may repeat, each row with its own yaw ``yaw_rows``) from their clusters."""
        cfg = self.config
        m = rows.size
        sel = [stats[k] for k in rows.tolist()]
        xy, wl, q = box_quantiles_many(sel, yaw_rows, low=cfg.percentile_low, high=cfg.percentile_high,
                                       centre="mean" if cfg.xy_centre == "surface" else cfg.xy_centre,
                                       compiled=self._use_kernels())
        c = cls[rows]
        h = np.array([st.height for st in sel], dtype=np.float64)  # type: ignore[union-attr]
        sz, gated = gate_sizes(np.column_stack([wl, h]), self.priors.size[c], self.priors.volume[c].astype(np.float64),
                               cfg.alpha_lower, cfg.alpha_upper)
        rigid = self.rigid[c]
        sz[rigid] = self.priors.size[c[rigid]]
        with np.errstate(invalid="ignore"):  # measured heights within the class's learned heights
            plausible = np.abs(h - self.priors.size[c, 2]) <= cfg.size_height_sigmas * self.priors.size_std[c, 2]
        scaled = self.height_scaled[c] & plausible
        if scaled.any():  # the footprint from the measured height
            sz[scaled] = np.column_stack([self.priors.shape_ratio[c[scaled]] * h[scaled, None], h[scaled]])
            if count:
                self.stats["height_size"] += int(scaled.sum())
        tall = ~rigid & ~self.height_scaled[c] & plausible if cfg.height_measured else np.zeros(c.size, dtype=bool)
        if tall.any():  # the measured height; the footprint as it was
            sz[tall, 2] = h[tall]
            if count:
                self.stats["measured_height"] += int(tall.sum())
        if cfg.xy_centre == "surface":
            # each view of an object once per row of it: views grouped by object, rows by object
            order = np.argsort(views.obj, kind="stable")
            v_obj = views.obj[order]
            starts = np.searchsorted(v_obj, rows, side="left")
            ends = np.searchsorted(v_obj, rows, side="right")
            counts = ends - starts
            v_row = np.repeat(np.arange(m), counts)
            v_at = order[segment_index(starts, counts)]
            xy = surface_centres(xy, yaw_rows, q, sz[:, :2], views.xy[v_at], views.weight[v_at], v_row,
                                 view_far=None if views.far is None else views.far[v_at],
                                 view_cut=views.cut[v_at] if cfg.fit_truncated and views.cut is not None
                                 else None,
                                 surface_depth=self.surface.depth()[c] if cfg.surface_depth else None)
        ck = np.column_stack([xy, 0.5 * sz[:, 2]])
        good = np.all(np.isfinite(ck), axis=1) & np.all(np.isfinite(sz), axis=1) & np.all(sz > 0, axis=1)
        if count:
            self.stats["size_gate"] += int(gated.sum())
        return ck, sz, good


def _share_a_camera(members: _Members, n: int) -> npt.NDArray[np.bool_]:
    """(n, n) bool: objects ``i != j`` holding different detections of one camera (one camera's two detections
    in one frame are two objects) and no detection in common. O(n^2 (C + M)) on small matrices."""
    by_cam = np.zeros((n, len(members.cameras)), dtype=np.float64)
    by_cam[members.obj, members.cam] = 1.0
    _, det = np.unique(members.cam * (int(members.row.max(initial=0)) + 1) + members.row, return_inverse=True)
    by_det = np.zeros((n, int(det.max(initial=-1)) + 1), dtype=np.float64)
    by_det[members.obj, det.reshape(-1)] = 1.0
    cam_in_common = by_cam @ by_cam.T
    det_in_common = by_det @ by_det.T
    # a camera in common without a detection in common: two detections of it (a track holds one per camera)
    out = (cam_in_common > 0) & (det_in_common == 0)
    np.fill_diagonal(out, False)
    return out
