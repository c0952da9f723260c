"""Box-prompted object masks for the late 3D aggregation (one mask per box, stored as sampled crops).

A :class:`Segmenter` takes one camera's frame context (:class:`CameraView`: camera geometry, depth,
auxiliary input), ``(N, 4)`` box prompts and a sampling step per box, and returns a :class:`MaskSet`: for
each box its integer crop ``roi = (x0, y0, x1, y1)`` (the box clipped to the image, exclusive ends), its
step ``s`` and a boolean mask of the pixels ``(x0 + s j, y0 + s i)`` of the crop. Crops instead of full-image
masks keep memory and time proportional to the boxes; the step (chosen by the Lifter from the box area, see
``LiftConfig.mask_max_pixels``) keeps them bounded for near, large boxes, whose pixels are subsampled for
the point cloud anyway. ``step = 1`` is the full resolution.

Backends:

- :class:`DepthSegmenter` (default, no model): inside each box, pixels with valid depth whose world height
  is above the floor; the foreground depth mode is the nearest histogram peak with enough mass; pixels
  within a class-sized depth window of it are kept; where boxes overlap, pixels claimed by a nearer box
  are removed from farther boxes.
- :class:`OracleSegmenter`: the simulator's instance maps (``masks/<cam>.h5``, dataset
  ``instance_{frame:05d}``, object id + 1, 0 = background) standing in for SAM 2; each box takes the
  dominant instance inside it.
- :class:`BoxSegmenter`: the whole box (ablation).
- :class:`PerceptionSegmenter`: adapts a full-image ``mtmc3d.perception.protocols.Segmenter`` (SAM).

Post-processing (paper, Implementation Details): all masks of a camera frame are combined into one binary
mask, eroded with a ``k x k`` kernel; each object's mask is intersected with the eroded union
(:func:`erode_union`; on a box sampled with step s the radius is measured in pixels, so a 3x3 kernel
leaves boxes sampled with s >= 2 unchanged).

Cost: the depth
segmenter lays the histogram grids of a camera's boxes end to end in flat arrays, so the validity and
above-floor tests, the foreground modes (one histogram over (box, bin) keys) and the masks of boxes that no
nearer box overlaps take a few vectorised passes per camera; boxes overlapped by nearer ones still run a per-box
claim step. O(sum of crop samples). With
``kernels = 'numba'`` / ``'auto'`` (numba installed) both passes run as one compiled call per camera
(:func:`mtmc3d.lift.kernels.segment_boxes`, the same masks). Speed: docs/benchmarks/scale.md.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import cv2
import numpy as np
import numpy.typing as npt

from mtmc3d.core.errors import SceneFormatError
from mtmc3d.core.types import BoolArray, FloatArray, IntArray
from mtmc3d.lift.pointcloud import PixelGeometry


def grid_shape(roi: npt.ArrayLike, step: int) -> tuple[int, int]:
    """(rows, cols) of the samples of crop ``roi`` at ``step``: ``ceil(height / step), ceil(width / step)``."""
    x0, y0, x1, y1 = (int(v) for v in roi)
    return (-(-(y1 - y0) // step), -(-(x1 - x0) // step))


@dataclass(frozen=True, eq=False)
class MaskSet:
    """Masks of N boxes of one camera frame.

    Attributes:
        roi: (N, 4) int64 ``(x0, y0, x1, y1)`` crops in full-image pixels (exclusive ends, may be empty).
        masks: N bool arrays; ``masks[k][i, j]`` is the pixel ``(x0 + step[k] j, y0 + step[k] i)`` and
            ``masks[k].shape == grid_shape(roi[k], step[k])``.
        step: (N,) int64 sampling steps (default all 1 = full resolution).
        flat: optional ``(buffer, offsets (N + 1,))`` when the masks are views of one buffer laid end to end
            (``masks[k]`` is ``buffer[offsets[k]:offsets[k + 1]]`` reshaped; the compiled depth segmenter
            makes them so): the sampling reads it directly. None otherwise.
    """

    roi: IntArray
    masks: tuple[BoolArray, ...]
    step: IntArray = field(default=None)  # type: ignore[assignment]
    flat: tuple[BoolArray, IntArray] | None = None

    def __post_init__(self) -> None:
        st = np.ones(len(self.masks), dtype=np.int64) if self.step is None else np.asarray(self.step, np.int64)
        object.__setattr__(self, "step", st)

    def __len__(self) -> int:
        return len(self.masks)

    @property
    def outside(self) -> BoolArray:
        """(N,) True where the clipped box is empty (box entirely outside the image or degenerate)."""
        return (self.roi[:, 2] <= self.roi[:, 0]) | (self.roi[:, 3] <= self.roi[:, 1])


@dataclass(frozen=True, eq=False)
class CameraView:
    """One camera frame as the segmenters see it.

    Attributes:
        geometry: the camera's precomputed pixel rays (and its :class:`Camera`).
        frame: AIC frame number.
        depth: (H, W) float depth in metres (NaN invalid) or None when missing.
        aux: optional extra input from the Lifter's ``mask_source`` (an instance map for the oracle, the BGR
            image for SAM), or None.
    """

    geometry: PixelGeometry
    frame: int
    depth: npt.NDArray[np.floating] | None = None
    aux: Any = None

    @property
    def camera_id(self) -> str:
        return self.geometry.camera.id


class Segmenter(Protocol):
    """Box prompts (N, 4) xyxy pixels, their class ids (N,) and sampling steps (N,) (None = all 1) in, one
    mask per box out (:class:`MaskSet`, with the given steps)."""

    def segment(self, view: CameraView, xyxy: FloatArray, class_id: IntArray,
                step: IntArray | None = None) -> MaskSet: ...


def clip_rois(xyxy: npt.ArrayLike, width: int, height: int) -> IntArray:
    """(N, 4) float boxes -> (N, 4) int64 pixel crops clipped to the image (covering every pixel whose
    centre lies in the box); non-finite boxes give empty crops."""
    b = np.asarray(xyxy, dtype=np.float64).reshape(-1, 4)
    roi = np.empty((b.shape[0], 4))
    np.floor(b[:, :2] + 0.5, out=roi[:, :2])
    np.ceil(b[:, 2:] - 0.5, out=roi[:, 2:])
    np.maximum(roi, 0.0, out=roi)  # np.clip's arithmetic without its Python wrapper
    np.minimum(roi, np.array([width, height, width, height], dtype=np.float64), out=roi)
    finite = np.logical_and.reduce(np.isfinite(b), axis=1)
    roi[~finite] = 0.0
    np.maximum(roi[:, 2:], roi[:, :2], out=roi[:, 2:])
    return roi.astype(np.int64)


def _steps(step: npt.ArrayLike | None, n: int) -> IntArray:
    if step is None:
        return np.ones(n, dtype=np.int64)
    st = np.asarray(step, dtype=np.int64).reshape(-1)
    if st.shape[0] != n or np.count_nonzero(st < 1):
        raise ValueError(f"segment: expected {n} sampling steps >= 1, got {st!r}")
    return st


def _empty_like(roi: IntArray, step: IntArray) -> tuple[BoolArray, ...]:
    return tuple(np.zeros(grid_shape(r, int(s)), dtype=bool) for r, s in zip(roi, step, strict=True))


def or_sampled(dst: BoolArray, origin: tuple[int, int], step: int, mask: BoolArray, roi: npt.ArrayLike,
               mask_step: int) -> None:
    """In place: ``dst |= mask`` resampled, where ``dst[i, j]`` is the pixel ``(origin_x + step j, origin_y +
    step i)`` and ``mask`` holds crop ``roi`` every ``mask_step`` pixels (each pixel takes the nearest sample
    at or before it; False outside the crop). Aligned grids use slicing; others fancy indexing on the
    overlapping block only."""
    x0, y0, x1, y1 = (int(v) for v in roi)
    ox, oy = origin
    h, w = dst.shape
    i0, i1 = max(0, -(-(y0 - oy) // step)), min(h, -(-(y1 - oy) // step))
    j0, j1 = max(0, -(-(x0 - ox) // step)), min(w, -(-(x1 - ox) // step))
    if i0 >= i1 or j0 >= j1:
        return
    py, px = oy + step * i0 - y0, ox + step * j0 - x0  # offsets of the first covered pixel in the crop
    if step % mask_step == 0 and py % mask_step == 0 and px % mask_step == 0:
        r = step // mask_step
        iy, ix = py // mask_step, px // mask_step
        block = mask[iy:iy + r * (i1 - i0):r, ix:ix + r * (j1 - j0):r]
    else:
        iy = (py + step * np.arange(i1 - i0)) // mask_step
        ix = (px + step * np.arange(j1 - j0)) // mask_step
        block = mask.take(iy, axis=0).take(ix, axis=1)
    dst[i0:i1, j0:j1] |= block


def _pairs_touching(roi: IntArray, grow: int = 0, other: IntArray | None = None) -> BoolArray:
    """(N, M) True where crop a of ``roi`` grown by ``grow`` pixels overlaps crop b of ``other`` (default:
    ``roi`` itself, M = N)."""
    ob = roi if other is None else other
    g = roi + np.array([-grow, -grow, grow, grow])
    ix0 = np.maximum(g[:, None, 0], ob[None, :, 0])
    iy0 = np.maximum(g[:, None, 1], ob[None, :, 1])
    ix1 = np.minimum(g[:, None, 2], ob[None, :, 2])
    iy1 = np.minimum(g[:, None, 3], ob[None, :, 3])
    return (ix1 > ix0) & (iy1 > iy0)


class BoxSegmenter:
    """The whole (clipped) box is the mask (ablation of the segmentation step)."""

    def segment(self, view: CameraView, xyxy: FloatArray, class_id: IntArray,
                step: IntArray | None = None) -> MaskSet:
        cam = view.geometry.camera
        roi = clip_rois(xyxy, cam.width, cam.height)
        st = _steps(step, len(roi))
        return MaskSet(roi, tuple(np.ones(grid_shape(r, int(s)), dtype=bool) for r, s in zip(roi, st, strict=True)),
                       st)


class DepthSegmenter:
    """Foreground depth mode inside each box (see module docstring); needs no model.

    Args:
        class_diag: (C,) horizontal diagonal ``hypot(w, l)`` of each class in metres (from the priors).
        floor_height, depth_bin, mode_fraction, window_factor, depth_min, depth_max, mode_samples: see
            :class:`mtmc3d.lift.config.LiftConfig` (same names; ``depth_window_factor`` is ``window_factor``).
    """

    def __init__(self, class_diag: npt.ArrayLike, *, floor_height: float = 0.04, depth_bin: float = 0.2,
                 mode_fraction: float = 0.3, window_factor: float = 1.0, depth_min: float = 0.1,
                 depth_max: float = 80.0, mode_samples: int = 2000, kernels: str = "numpy"):
        self.class_diag = np.asarray(class_diag, dtype=np.float64)
        # Python floats: a numpy float64 scalar would make numpy compare and bin float32 depth in float64
        self.floor_height = float(floor_height)
        self.depth_bin = float(depth_bin)
        self.mode_fraction = float(mode_fraction)
        self.window_factor = float(window_factor)
        self.depth_min = float(depth_min)
        self.depth_max = float(depth_max)
        self.mode_samples = max(int(mode_samples), 1)
        self.kernels = kernels  # 'numba' / 'auto': the compiled kernel (mtmc3d.lift.kernels), same masks

    def _floor_free(self, geom: PixelGeometry, d: npt.NDArray[np.floating], x0: int, y0: int, s: int
                    ) -> BoolArray:
        """Pixels of the depth samples ``d`` (top-left pixel ``(x0, y0)``, every ``s`` pixels) whose world
        height is above ``floor_height``: ``d * (zu[col] + zv[row]) + camera z > floor_height``."""
        with np.errstate(invalid="ignore"):
            return self._above_floor(geom, d, x0, y0, s)

    def _above_floor(self, geom: PixelGeometry, d: npt.NDArray[np.floating], x0: int, y0: int, s: int
                     ) -> BoolArray:
        """:meth:`_floor_free` without its ``errstate`` (the caller ignores invalid-value warnings)."""
        h, w = d.shape
        zu = geom.zu[x0:x0 + s * w:s].astype(d.dtype)
        zv = geom.zv[y0:y0 + s * h:s].astype(d.dtype)
        limit = np.asarray(self.floor_height - geom.camera.centre[2], dtype=d.dtype)  # keep d's precision
        f = zv[:, None] + zu[None, :]
        f *= d
        return f > limit

    def segment(self, view: CameraView, xyxy: FloatArray, class_id: IntArray,
                step: IntArray | None = None) -> MaskSet:
        """Two passes. First, a foreground mode per box from a grid of about ``mode_samples`` pixels orders the
        boxes near to far (ties within a depth bin: the box whose bottom edge is lower in the image is
        nearer). Then, near to far, each box drops the pixels already claimed by nearer overlapping boxes
        (re-estimating its mode if it had any) and keeps the valid above-floor samples within its
        class-sized depth window."""
        geom = view.geometry
        cam = geom.camera
        roi = clip_rois(xyxy, cam.width, cam.height)
        st = _steps(step, len(roi))
        if view.depth is None:
            return MaskSet(roi, _empty_like(roi, st), st)
        with np.errstate(invalid="ignore"):  # NaN compares False: invalid
            masks, flat = self._masks(geom, view.depth, roi, st, class_id)
        return MaskSet(roi, masks, st, flat)

    def _modes(self, d: npt.NDArray[np.floating], bounds: npt.NDArray[np.intp]) -> FloatArray:
        """The foreground depth mode of many boxes at once: ``d`` (m,) valid depths grouped by box, box ``k``'s
        being ``d[bounds[k]:bounds[k + 1]]``; (n,) modes in metres, inf for boxes without samples. A box's mode
        is the nearest histogram peak (bins of ``depth_bin`` from its nearest depth) holding at least
        ``mode_fraction`` of its largest bin. One histogram over (box, bin) keys; the per-box reference is
        ``depth_mode`` in tests/lift_oracles.py (the same bits)."""
        out = np.full(bounds.shape[0] - 1, np.inf)
        if d.size == 0:
            return out
        size = np.diff(bounds)
        has = size > 0
        first = bounds[:-1][has]  # first sample of each box with samples
        count = size[has]
        dmin = np.minimum.reduceat(d, first)  # in d's dtype, as float(dv.min())
        q = ((d - np.repeat(dmin, count)) / self.depth_bin).astype(np.int64)
        nbin = np.maximum.reduceat(q, first) + 1
        off = np.cumsum(nbin) - nbin
        q += np.repeat(off, count)
        hist = np.bincount(q, minlength=int(nbin.sum()))
        top = np.maximum.reduceat(hist, off)
        idx = np.arange(hist.shape[0])
        k0 = np.minimum.reduceat(np.where(hist >= self.mode_fraction * np.repeat(top, nbin), idx, hist.shape[0]), off)
        rise = np.zeros(hist.shape[0], dtype=bool)
        rise[:-1] = hist[1:] > hist[:-1]
        rise[off[1:] - 1] = False  # the last bin of a box does not climb into the next box
        stop = np.minimum.accumulate(np.where(rise, hist.shape[0], idx)[::-1])[::-1]  # next non-rising bin
        k = stop[k0] - off
        out[has] = dmin.astype(np.float64) + (k + 0.5) * self.depth_bin
        return out

    def _masks_compiled(self, geom: PixelGeometry, depth: npt.NDArray[np.floating], roi: IntArray, st: IntArray,
                        cls: IntArray) -> tuple[tuple[BoolArray, ...], tuple[BoolArray, IntArray]]:
        """:meth:`_masks` by the numba kernel (:func:`mtmc3d.lift.kernels.segment_boxes`), for equal mask and
        histogram grids; the same masks (tests/test_lift_fastpaths.py), views of one flat buffer (returned
        with its offsets)."""
        from mtmc3d.lift.kernels import segment_boxes

        hh, ww = -(-(roi[:, 3] - roi[:, 1]) // st), -(-(roi[:, 2] - roi[:, 0]) // st)
        offsets = np.zeros(roi.shape[0] + 1, dtype=np.int64)
        np.cumsum(hh * ww, out=offsets[1:])
        dt = depth.dtype
        consts = np.array([self.depth_min, self.depth_max, self.floor_height - geom.camera.centre[2], self.depth_bin],
                          dtype=np.float64).astype(dt)
        consts64 = np.array([self.depth_min, self.depth_max, self.depth_bin], dtype=np.float64)
        half = self.window_factor * self.class_diag[cls] + self.depth_bin
        flat = segment_boxes(depth, roi, st, geom.zu.astype(dt), geom.zv.astype(dt), consts, consts64, half,
                             self.mode_fraction, offsets)
        o = offsets.tolist()
        return tuple(flat[a:b].reshape(h, w) for a, b, h, w in
                     zip(o[:-1], o[1:], hh.tolist(), ww.tolist(), strict=True)), (flat, offsets)

    def _masks(self, geom: PixelGeometry, depth: npt.NDArray[np.floating], roi: IntArray, st: IntArray,
               class_id: IntArray) -> tuple[tuple[BoolArray, ...], tuple[BoolArray, IntArray] | None]:
        """The two passes of :meth:`segment` (under ``errstate(invalid="ignore")``): the masks and, from the
        compiled kernel, the flat buffer they are views of (:attr:`MaskSet.flat`).

        The histogram grids of all boxes are laid end to end in flat arrays (:meth:`_grids`), so the validity
        and above-floor tests, the foreground modes (:meth:`_modes`) and the masks of boxes that no nearer box
        touches (:meth:`_lone_masks`) are computed for all boxes of the camera together; only boxes overlapped
        by nearer ones run the per-box claim step (:meth:`_claim`). Where a box's mask grid is finer than its
        histogram grid (``mode_samples`` below the mask budget) its mask is computed per box on the mask grid.
        With the numba kernels the whole of it is one compiled call (:meth:`_masks_compiled`)."""
        n = len(roi)
        # np.clip's values without its Python wrapper
        cls = np.minimum(np.maximum(np.asarray(class_id, dtype=np.int64), 0), self.class_diag.shape[0] - 1)
        area = (roi[:, 2] - roi[:, 0]) * (roi[:, 3] - roi[:, 1])
        mstep = np.maximum(st, np.sqrt(area / self.mode_samples).astype(np.int64))  # histogram sampling
        if (n and self.kernels != "numpy" and depth.dtype in (np.float32, np.float64)
                and not np.count_nonzero(mstep != st)
                and not np.count_nonzero((roi[:, 2] > depth.shape[1]) | (roi[:, 3] > depth.shape[0]))):
            from mtmc3d.lift.kernels import usable

            if usable(self.kernels):
                return self._masks_compiled(geom, depth, roi, st, cls)
        g = self._grids(geom, depth, roi, mstep)
        sel = np.flatnonzero(g.ok)
        mode0 = self._modes(g.depth[sel], np.searchsorted(g.box[sel], np.arange(n + 1)))
        order, alone = self._near_to_far(roi, mode0)
        half_w = self.window_factor * self.class_diag[cls] + self.depth_bin
        lo = np.maximum(mode0 - half_w, self.depth_min)
        hi = np.minimum(mode0 + half_w, self.depth_max)
        fine = (mstep == st).tolist()  # the mask grid is the histogram grid
        lone = [a and f for a, f in zip(alone, fine, strict=True)]
        masks = self._lone_masks(g, mode0, lo, hi, lone)
        self._claim(geom, depth, roi, st, g, mode0, half_w, lo, hi, order, lone, masks)
        return tuple(masks), None

    def _grids(self, geom: PixelGeometry, depth: npt.NDArray[np.floating], roi: IntArray, mstep: IntArray
               ) -> _Grids:
        """Every box's histogram grid (crop sampled every ``mstep`` pixels) laid end to end: the depths, their
        above-floor and validity tests (in the depth's dtype, as :meth:`_above_floor`)."""
        rois = roi.tolist()
        steps = mstep.tolist()
        zu, zv = geom.zu.astype(depth.dtype), geom.zv.astype(depth.dtype)
        limit = np.asarray(self.floor_height - geom.camera.centre[2], dtype=depth.dtype)  # keep d's precision
        dparts, fparts, shapes = [], [], []
        for r, s in zip(rois, steps, strict=True):
            ds = depth[r[1]:r[3]:s, r[0]:r[2]:s]
            dparts.append(ds.ravel())
            fparts.append(np.add.outer(zv[r[1]:r[3]:s], zu[r[0]:r[2]:s]).ravel())
            shapes.append(ds.shape)
        size = [a * b for a, b in shapes]
        ends = np.cumsum(size).tolist()
        D = np.concatenate(dparts) if dparts else np.zeros(0, depth.dtype)
        F = np.concatenate(fparts) if fparts else np.zeros(0, depth.dtype)
        F *= D
        free = F > limit
        ok = D > self.depth_min
        ok &= D < self.depth_max
        ok &= free
        return _Grids(depth=D, free=free, ok=ok, box=np.repeat(np.arange(len(rois)), size), shapes=shapes,
                      starts=[e - m for e, m in zip(ends, size, strict=True)], ends=ends, step=steps)

    def _near_to_far(self, roi: IntArray, mode0: FloatArray) -> tuple[list[int], list[bool]]:
        """The boxes near to far (by depth bin of their mode, then lower bottom edge first, then index) and,
        per box, whether no nearer box touches it."""
        n = len(roi)
        bin0 = np.where(np.isfinite(mode0), np.floor(mode0 / self.depth_bin), np.inf)
        order = np.lexsort((np.arange(n), -roi[:, 3], bin0)).tolist()
        rank = np.empty(n, dtype=np.int64)
        rank[order] = np.arange(n)
        alone = (~np.any(_pairs_touching(roi) & (rank[:, None] < rank[None, :]), axis=0)).tolist()
        return order, alone

    def _lone_masks(self, g: _Grids, mode0: FloatArray, lo: FloatArray, hi: FloatArray, which: list[bool]
                    ) -> list[BoolArray]:
        """The masks of the boxes ``which`` (no nearer box touches them, mask grid = histogram grid) from the
        flat grids at once: above the floor and within the box's depth window; placeholders elsewhere."""
        M = g.depth >= lo.astype(g.depth.dtype)[g.box]
        M &= g.depth <= hi.astype(g.depth.dtype)[g.box]
        M &= g.free
        masks: list[BoolArray] = [np.zeros((0, 0), bool)] * len(which)
        finite = np.isfinite(mode0).tolist()
        for k in np.flatnonzero(which).tolist():
            sh = g.shapes[k]
            masks[k] = M[g.starts[k]:g.ends[k]].reshape(sh) if finite[k] else np.zeros(sh, bool)
        return masks

    def _claim(self, geom: PixelGeometry, depth: npt.NDArray[np.floating], roi: IntArray, st: IntArray, g: _Grids,
               mode0: FloatArray, half_w: FloatArray, lo: FloatArray, hi: FloatArray, order: list[int],
               lone: list[bool], masks: list[BoolArray]) -> None:
        """In place, near to far: the masks of the boxes not ``lone`` (those :meth:`_lone_masks` left). A box
        touched by nearer ones drops the pixels they claimed and re-estimates its mode without them; a box whose
        mask grid is finer than its histogram grid is masked on the mask grid.

        A box's mask depends on the masks of the nearer boxes touching it only, so the boxes go in levels (level
        0: no nearer box touches it; level l: the deepest nearer box touching it is at level l - 1): the boxes
        of one level are independent, and their modes are re-estimated in one :meth:`_modes` call."""
        rois = roi.tolist()
        steps = st.tolist()
        touch = _pairs_touching(roi).tolist()
        level = [0] * len(rois)
        nearer: dict[int, list[int]] = {}
        for pos, k in enumerate(order):
            if not lone[k]:  # a lone box has no nearer box touching it: level 0
                nearer[k] = [j for j in order[:pos] if touch[j][k]]
                level[k] = 1 + max(level[j] for j in nearer[k]) if nearer[k] else 0
        todo = [k for k in order if not lone[k]]
        for lev in sorted({level[k] for k in todo}):
            batch = [k for k in todo if level[k] == lev]
            claimed: dict[int, BoolArray] = {}
            dvs = []
            for k in batch:
                if nearer[k]:
                    claimed[k], dv = self._claimed(g, k, rois, steps, nearer[k], masks)
                    dvs.append(dv)
            if dvs:
                bounds = np.cumsum([0] + [dv.size for dv in dvs])
                modes = iter(self._modes(np.concatenate(dvs), bounds).tolist())
            for k in batch:
                if k in claimed:
                    mode = next(modes)
                    half = float(half_w[k])
                    lo_k, hi_k = max(mode - half, self.depth_min), min(mode + half, self.depth_max)
                else:
                    mode, lo_k, hi_k = float(mode0[k]), float(lo[k]), float(hi[k])
                masks[k] = self._window_mask(geom, depth, g, k, rois[k], steps[k], mode, lo_k, hi_k, claimed.get(k))

    def _claimed(self, g: _Grids, k: int, rois: list[list[int]], steps: list[int], nearer: list[int],
                 masks: list[BoolArray]) -> tuple[BoolArray, npt.NDArray[np.floating]]:
        """Box ``k``'s pixels claimed by the ``nearer`` boxes' masks (on its mask grid) and its valid depths on
        its histogram grid without them."""
        x0, y0 = rois[k][0], rois[k][1]
        s = steps[k]
        claimed = np.zeros(grid_shape(rois[k], s), dtype=bool)
        for j in nearer:
            or_sampled(claimed, (x0, y0), s, masks[j], rois[j], steps[j])
        a, b, sh = g.starts[k], g.ends[k], g.shapes[k]
        if g.step[k] == s:
            claimed_m = claimed
        else:
            claimed_m = np.zeros(sh, dtype=bool)
            or_sampled(claimed_m, (x0, y0), g.step[k], claimed, rois[k], s)
        return claimed, g.depth[a:b].reshape(sh)[g.ok[a:b].reshape(sh) & ~claimed_m]

    def _window_mask(self, geom: PixelGeometry, depth: npt.NDArray[np.floating], g: _Grids, k: int, r: list[int],
                     s: int, mode: float, lo: float, hi: float, claimed: BoolArray | None) -> BoolArray:
        """Box ``k``'s mask on its mask grid (crop ``r``, step ``s``): valid, above the floor, within
        ``[lo, hi]`` and not ``claimed``; empty when the box has no mode."""
        x0, y0, x1, y1 = r
        if g.step[k] == s:
            a, b, sh = g.starts[k], g.ends[k], g.shapes[k]
            d = g.depth[a:b].reshape(sh)
            fr = g.free[a:b].reshape(sh)
        else:
            d = depth[y0:y1:s, x0:x1:s]
            fr = self._above_floor(geom, d, x0, y0, s)
        if not np.isfinite(mode):
            return np.zeros(d.shape, dtype=bool)
        m = d >= lo
        m &= d <= hi
        m &= fr
        if claimed is not None:
            m &= ~claimed
        return m


@dataclass(frozen=True, eq=False)
class _Grids:
    """The histogram grids of one camera's boxes laid end to end (:meth:`DepthSegmenter._grids`): depth, above
    floor, valid (all three flat, in the depth's dtype / bool), box index of each sample; per box its grid shape,
    slice ``starts[k]:ends[k]`` and sampling step."""

    depth: npt.NDArray[np.floating]
    free: BoolArray
    ok: BoolArray
    box: npt.NDArray[np.intp]
    shapes: list[tuple[int, int]]
    starts: list[int]
    ends: list[int]
    step: list[int]


class OracleSegmenter:
    """Instance-map masks (simulator ground truth standing in for SAM 2).

    The instance map of a camera frame comes from ``view.aux`` when given (an (H, W) integer array, object
    id + 1, 0 = background), else from ``paths[camera]`` (``masks/<cam>.h5``, dataset
    ``instance_{frame:05d}``). Each box takes the most frequent non-zero instance inside its crop.
    A missing file or dataset gives empty masks (the Lifter counts them and falls back).
    """

    def __init__(self, paths: Mapping[str, str | Path] | None = None):
        self.paths = {k: Path(v) for k, v in (paths or {}).items()}
        self._readers: dict[str, Any] = {}

    def instance_map(self, camera_id: str, frame: int) -> npt.NDArray[np.integer] | None:
        """The (H, W) instance map of a camera frame from its HDF5 file, or None when file or frame is absent."""
        from mtmc3d.io.masks import MaskReader

        path = self.paths.get(camera_id)
        if path is None:
            return None
        reader = self._readers.get(camera_id)
        if reader is None:
            if not path.exists():
                return None
            reader = self._readers[camera_id] = MaskReader(path)
        try:
            return reader.read(frame)
        except SceneFormatError:
            return None

    def close(self) -> None:
        for reader in self._readers.values():
            reader.close()
        self._readers.clear()

    def segment(self, view: CameraView, xyxy: FloatArray, class_id: IntArray,
                step: IntArray | None = None) -> MaskSet:
        cam = view.geometry.camera
        roi = clip_rois(xyxy, cam.width, cam.height)
        st = _steps(step, len(roi))
        inst = view.aux if view.aux is not None else self.instance_map(cam.id, view.frame)
        if inst is None:
            return MaskSet(roi, _empty_like(roi, st), st)
        inst = np.asarray(inst)
        if inst.shape != (cam.height, cam.width):
            raise SceneFormatError(f"camera {cam.id}: frame {view.frame}: instance map has shape {inst.shape}, "
                                   f"expected {(cam.height, cam.width)}")
        masks = []
        for r, s in zip(roi.tolist(), st.tolist(), strict=True):
            crop = inst[r[1]:r[3]:s, r[0]:r[2]:s]
            ids, counts = np.unique(crop[crop > 0], return_counts=True)
            if ids.size == 0:
                masks.append(np.zeros(crop.shape, dtype=bool))
            else:
                masks.append(crop == ids[int(np.argmax(counts))])
        return MaskSet(roi, tuple(masks), st)


class PerceptionSegmenter:
    """Adapter: a full-image perception segmenter (``segment(camera, frame, image, boxes) -> (N, H, W)``,
    e.g. an ONNX SAM backend) as a lift :class:`Segmenter`; the image comes from ``view.aux``."""

    def __init__(self, inner: Any):
        self.inner = inner

    def segment(self, view: CameraView, xyxy: FloatArray, class_id: IntArray,
                step: IntArray | None = None) -> MaskSet:
        cam = view.geometry.camera
        roi = clip_rois(xyxy, cam.width, cam.height)
        st = _steps(step, len(roi))
        if len(roi) == 0:
            return MaskSet(roi, (), st)
        full = np.asarray(self.inner.segment(cam.id, view.frame, view.aux, np.asarray(xyxy, dtype=np.float64)))
        if full.shape != (len(roi), cam.height, cam.width):
            raise SceneFormatError(f"camera {cam.id}: frame {view.frame}: segmenter returned masks of shape "
                                   f"{full.shape}, expected {(len(roi), cam.height, cam.width)}")
        return MaskSet(roi, tuple(full[k, r[1]:r[3]:s, r[0]:r[2]:s].astype(bool)
                                  for k, (r, s) in enumerate(zip(roi.tolist(), st.tolist(), strict=True))), st)


def erode_union(masks: MaskSet, kernel: int = 3, image_shape: tuple[int, int] | None = None) -> MaskSet:
    """The paper's post-processing: union of all masks of the camera frame, eroded with a ``kernel x
    kernel`` square, intersected with each mask. ``kernel <= 1`` returns the masks unchanged.

    The union is built per box on its sample grid grown by the erosion radius (every mask overlapping it
    sampled there), which for full-resolution masks equals eroding the full-image union but costs
    O(sum of crop samples), not O(H W). On a box sampled with step ``s`` the radius ``kernel // 2`` pixels
    becomes ``(kernel // 2) // s`` samples: a boundary band thinner than one sample is not eroded (eroding
    a whole sample would strip ``s`` pixels and shrink the box; measured in docs/benchmarks/lift.md). With
    ``image_shape = (H, W)`` pixels outside the image count as foreground (OpenCV's default border), so
    masks are not eroded at the image border; without it they count as background.
    """
    if kernel <= 1 or len(masks) == 0:
        return masks
    rad = kernel // 2  # erosion radius in pixels
    roi, st = masks.roi, masks.step
    inside = ~masks.outside
    target = np.flatnonzero(inside & (st <= rad))  # boxes sampled with a step > rad are not eroded
    if target.size == 0:
        return masks
    live = np.flatnonzero(inside)  # every mask is part of the union
    touch = _pairs_touching(roi[target], grow=rad, other=roi[live])
    out = list(masks.masks)
    changed = False
    for a, k in enumerate(target.tolist()):
        s = int(st[k])
        r = rad // s  # in samples: a band thinner than one sample is not eroded
        if r == 0:
            continue
        kern = np.ones((2 * r + 1, 2 * r + 1), np.uint8)
        h, w = out[k].shape
        ox, oy = int(roi[k, 0]) - r * s, int(roi[k, 1]) - r * s
        union = np.zeros((h + 2 * r, w + 2 * r), dtype=bool)
        if image_shape is not None:  # foreground outside the image
            ys = oy + s * np.arange(h + 2 * r)
            xs = ox + s * np.arange(w + 2 * r)
            union |= ((ys < 0) | (ys >= image_shape[0]))[:, None] | ((xs < 0) | (xs >= image_shape[1]))[None, :]
        for b in np.flatnonzero(touch[a]).tolist():
            j = int(live[b])
            or_sampled(union, (ox, oy), s, masks.masks[j], roi[j], int(st[j]))
        eroded = cv2.erode(union.view(np.uint8), kern, borderType=cv2.BORDER_REPLICATE)
        h, w = out[k].shape
        out[k] = out[k] & eroded[r:r + h, r:r + w].view(bool)
        changed = True
    return MaskSet(roi, tuple(out), st) if changed else masks
