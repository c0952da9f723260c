"""Box-prompted object masks for the late 3D aggregation (one mask per box, stored as crops).

A :class:`Segmenter` takes one camera's frame context (:class:`CameraView`: camera geometry, depth,
auxiliary input) and ``(N, 4)`` box prompts and returns a :class:`MaskSet`: for each box its integer crop
``roi = (x0, y0, x1, y1)`` (the box clipped to the image, exclusive ends) and a boolean mask of that crop.
Crops instead of full-image masks keep memory and time proportional to the boxes.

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
(:func:`erode_union`).

Cost (1920x1080, benchmarks/bench_lift.py): depth segmenter ~0.1 ms per 100x200 box; erosion ~0.05 ms per
box crop.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import cv2
import numpy as np
import numpy.typing as npt

from mtmc3d.errors import SceneFormatError
from mtmc3d.lift.pointcloud import PixelGeometry

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]


@dataclass(frozen=True, eq=False)
class MaskSet:
    """Masks of N boxes of one camera frame.

    Attributes:
        roi: (N, 4) int64 ``(x0, y0, x1, y1)`` crops in full-image pixels (exclusive ends, may be empty).
        masks: N bool arrays, ``masks[k].shape == (y1 - y0, x1 - x0)`` of ``roi[k]``.
    """

    roi: npt.NDArray[np.int64]
    masks: tuple[BoolArray, ...]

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
    """Box prompts (N, 4) xyxy pixels + their class ids (N,) in, one mask per box out."""

    def segment(self, view: CameraView, xyxy: FloatArray, class_id: npt.NDArray[np.int64]) -> MaskSet: ...


def clip_rois(xyxy: npt.ArrayLike, width: int, height: int) -> npt.NDArray[np.int64]:
    """(N, 4) float boxes -> (N, 4) int64 pixel crops clipped to the image (covering every pixel whose
    centre lies in the box); non-finite boxes give empty crops."""
    b = np.asarray(xyxy, dtype=np.float64).reshape(-1, 4)
    good = np.all(np.isfinite(b), axis=1)
    b = np.where(good[:, None], b, 0.0)
    lo = np.floor(b[:, :2] + 0.5)
    hi = np.ceil(b[:, 2:] - 0.5)
    roi = np.concatenate([lo, hi], axis=1)
    roi[:, [0, 2]] = np.clip(roi[:, [0, 2]], 0, width)
    roi[:, [1, 3]] = np.clip(roi[:, [1, 3]], 0, height)
    roi[~good] = 0
    roi[:, 2] = np.maximum(roi[:, 2], roi[:, 0])
    roi[:, 3] = np.maximum(roi[:, 3], roi[:, 1])
    return roi.astype(np.int64)


def _empty_like(roi: npt.NDArray[np.int64]) -> tuple[BoolArray, ...]:
    return tuple(np.zeros((int(r[3] - r[1]), int(r[2] - r[0])), dtype=bool) for r in roi)


class BoxSegmenter:
    """The whole (clipped) box is the mask (ablation of the segmentation step)."""

    def segment(self, view: CameraView, xyxy: FloatArray, class_id: npt.NDArray[np.int64]) -> MaskSet:
        cam = view.geometry.camera
        roi = clip_rois(xyxy, cam.width, cam.height)
        return MaskSet(roi, tuple(np.ones((int(r[3] - r[1]), int(r[2] - r[0])), dtype=bool) for r in roi))


class DepthSegmenter:
    """Foreground depth mode inside each box (see module docstring); needs no model.

    Args:
        class_diag: (C,) horizontal diagonal ``hypot(w, l)`` of each class in metres (from the priors).
        floor_height, depth_bin, mode_fraction, window_factor, depth_min, depth_max, mode_samples: see
            :class:`mtmc3d.lift.config.LiftConfig` (same names; ``depth_window_factor`` is ``window_factor``).
    """

    def __init__(self, class_diag: npt.ArrayLike, *, floor_height: float = 0.04, depth_bin: float = 0.2,
                 mode_fraction: float = 0.3, window_factor: float = 1.0, depth_min: float = 0.1,
                 depth_max: float = 80.0, mode_samples: int = 2000):
        self.class_diag = np.asarray(class_diag, dtype=np.float64)
        self.floor_height = floor_height
        self.depth_bin = depth_bin
        self.mode_fraction = mode_fraction
        self.window_factor = window_factor
        self.depth_min = depth_min
        self.depth_max = depth_max
        self.mode_samples = max(int(mode_samples), 1)

    def _floor_free(self, geom: PixelGeometry, d: npt.NDArray[np.floating], x0: int, y0: int, s: int
                    ) -> BoolArray:
        """Pixels of the depth crop ``d`` (top-left pixel ``(x0, y0)``, sampled every ``s`` pixels) whose world
        height is above ``floor_height``: ``d * (zu[col] + zv[row]) + camera z > floor_height``."""
        h, w = d.shape
        zu = geom.zu[x0:x0 + s * w:s].astype(d.dtype)
        zv = geom.zv[y0:y0 + s * h:s].astype(d.dtype)
        limit = np.asarray(self.floor_height - geom.camera.centre[2], dtype=d.dtype)  # keep d's precision
        with np.errstate(invalid="ignore"):
            return d * (zu[None, :] + zv[:, None]) > limit

    def _mode(self, dv: npt.NDArray[np.floating]) -> float:
        """Foreground depth mode (m) of sampled valid depths: the nearest histogram peak holding at least
        ``mode_fraction`` of the largest bin (inf when there is none)."""
        if dv.size == 0:
            return np.inf
        dmin = float(dv.min())
        hist = np.bincount(((dv - dmin) / self.depth_bin).astype(np.int64))
        k = int(np.flatnonzero(hist >= self.mode_fraction * hist.max())[0])
        while k + 1 < hist.shape[0] and hist[k + 1] > hist[k]:  # climb to the local peak
            k += 1
        return dmin + (k + 0.5) * self.depth_bin

    def segment(self, view: CameraView, xyxy: FloatArray, class_id: npt.NDArray[np.int64]) -> MaskSet:
        """Two passes. First, a foreground mode per box from a grid of about ``mode_samples`` pixels orders the
        boxes near to far (ties within a depth bin: the box whose bottom edge is lower in the image is
        nearer). Then, near to far, each box drops the pixels already claimed by nearer overlapping boxes
        (re-estimating its mode if it had any) and keeps, at full resolution, the valid above-floor pixels
        within its class-sized depth window. Cost ~7 vectorised passes over each box's pixels."""
        geom = view.geometry
        cam = geom.camera
        roi = clip_rois(xyxy, cam.width, cam.height)
        if view.depth is None:
            return MaskSet(roi, _empty_like(roi))
        depth = view.depth
        n = len(roi)
        cls = np.clip(np.asarray(class_id, dtype=np.int64), 0, self.class_diag.shape[0] - 1)
        area = (roi[:, 2] - roi[:, 0]) * (roi[:, 3] - roi[:, 1])
        step = np.maximum(1, np.sqrt(area / self.mode_samples).astype(np.int64))
        samples: list[tuple[npt.NDArray[np.floating], BoolArray]] = []
        mode0 = np.full(n, np.inf)
        for k, r in enumerate(roi.tolist()):
            s = int(step[k])
            ds = depth[r[1]:r[3]:s, r[0]:r[2]:s]
            with np.errstate(invalid="ignore"):  # NaN compares False: invalid
                ok = (ds > self.depth_min) & (ds < self.depth_max) & self._floor_free(geom, ds, r[0], r[1], s)
            samples.append((ds, ok))
            mode0[k] = self._mode(ds[ok])
        bin0 = np.where(np.isfinite(mode0), np.floor(mode0 / self.depth_bin), np.inf)
        order = np.lexsort((np.arange(n), -roi[:, 3], bin0))
        ix0 = np.maximum(roi[:, None, 0], roi[None, :, 0])
        iy0 = np.maximum(roi[:, None, 1], roi[None, :, 1])
        ix1 = np.minimum(roi[:, None, 2], roi[None, :, 2])
        iy1 = np.minimum(roi[:, None, 3], roi[None, :, 3])
        touch = (ix1 > ix0) & (iy1 > iy0)
        masks: list[BoolArray] = [np.zeros(0, bool)] * n
        for pos, k in enumerate(order.tolist()):
            x0, y0, x1, y1 = (int(v) for v in roi[k])
            mode = mode0[k]
            claimed = None
            nearer = [j for j in order[:pos].tolist() if touch[j, k]]
            if nearer:
                claimed = np.zeros((y1 - y0, x1 - x0), dtype=bool)
                for j in nearer:
                    a0, b0, a1, b1 = int(ix0[j, k]), int(iy0[j, k]), int(ix1[j, k]), int(iy1[j, k])
                    claimed[b0 - y0:b1 - y0, a0 - x0:a1 - x0] |= masks[j][b0 - roi[j, 1]:b1 - roi[j, 1],
                                                                          a0 - roi[j, 0]:a1 - roi[j, 0]]
                s = int(step[k])
                ds, ok = samples[k]
                mode = self._mode(ds[ok & ~claimed[::s, ::s]])
            if not np.isfinite(mode):
                masks[k] = np.zeros((y1 - y0, x1 - x0), dtype=bool)
                continue
            half = self.window_factor * float(self.class_diag[cls[k]]) + self.depth_bin
            d = depth[y0:y1, x0:x1]
            lo, hi = max(mode - half, self.depth_min), min(mode + half, self.depth_max)
            with np.errstate(invalid="ignore"):
                m = (d >= lo) & (d <= hi)
            m &= self._floor_free(geom, d, x0, y0, 1)
            if claimed is not None:
                m &= ~claimed
            masks[k] = m
        return MaskSet(roi, tuple(masks))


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

    def segment(self, view: CameraView, xyxy: FloatArray, class_id: npt.NDArray[np.int64]) -> MaskSet:
        cam = view.geometry.camera
        roi = clip_rois(xyxy, cam.width, cam.height)
        inst = view.aux if view.aux is not None else self.instance_map(cam.id, view.frame)
        if inst is None:
            return MaskSet(roi, _empty_like(roi))
        inst = np.asarray(inst)
        if inst.shape != (cam.height, cam.width):
            raise SceneFormatError(f"camera {cam.id}: frame {view.frame}: instance map has shape {inst.shape}, "
                                   f"expected {(cam.height, cam.width)}")
        masks = []
        for r in roi:
            crop = inst[r[1]:r[3], r[0]:r[2]]
            ids, counts = np.unique(crop[crop > 0], return_counts=True)
            if ids.size == 0:
                masks.append(np.zeros(crop.shape, dtype=bool))
            else:
                masks.append(crop == ids[int(np.argmax(counts))])
        return MaskSet(roi, tuple(masks))


class PerceptionSegmenter:
    """Adapter: a full-image perception segmenter (``segment(camera, frame, image, boxes) -> (N, H, W)``,
    e.g. an ONNX SAM backend) as a lift :class:`Segmenter`; the image comes from ``view.aux``."""

    def __init__(self, inner: Any):
        self.inner = inner

    def segment(self, view: CameraView, xyxy: FloatArray, class_id: npt.NDArray[np.int64]) -> MaskSet:
        cam = view.geometry.camera
        roi = clip_rois(xyxy, cam.width, cam.height)
        if len(roi) == 0:
            return MaskSet(roi, ())
        full = np.asarray(self.inner.segment(cam.id, view.frame, view.aux, np.asarray(xyxy, dtype=np.float64)))
        if full.shape != (len(roi), cam.height, cam.width):
            raise SceneFormatError(f"camera {cam.id}: frame {view.frame}: segmenter returned masks of shape "
                                   f"{full.shape}, expected {(len(roi), cam.height, cam.width)}")
        return MaskSet(roi, tuple(full[k, r[1]:r[3], r[0]:r[2]].astype(bool) for k, r in enumerate(roi)))


def erode_union(masks: MaskSet, kernel: int = 3, image_shape: tuple[int, int] | None = None) -> MaskSet:
    """The paper's post-processing: union of all masks of the camera frame, eroded with a ``kernel x
    kernel`` square, intersected with each mask. ``kernel <= 1`` returns the masks unchanged.

    The union is built per box on its crop grown by ``kernel // 2`` pixels (all masks overlapping it pasted
    in), which equals eroding the full-image union but costs O(sum of crop areas), not O(H W). With
    ``image_shape = (H, W)`` pixels outside the image count as foreground (OpenCV's default border), so masks
    are not eroded at the image border; without it they count as background.
    """
    if kernel <= 1 or len(masks) == 0:
        return masks
    live = np.flatnonzero(~masks.outside)
    if live.size == 0:
        return masks
    r = kernel // 2
    roi = masks.roi
    g = roi[live] + np.array([-r, -r, r, r])  # grown crops, may extend outside the image
    ix0 = np.maximum(g[:, None, 0], roi[None, live, 0])
    iy0 = np.maximum(g[:, None, 1], roi[None, live, 1])
    ix1 = np.minimum(g[:, None, 2], roi[None, live, 2])
    iy1 = np.minimum(g[:, None, 3], roi[None, live, 3])
    touch = (ix1 > ix0) & (iy1 > iy0)
    kern = np.ones((kernel, kernel), np.uint8)
    out = list(masks.masks)
    for a, k in enumerate(live.tolist()):
        gx0, gy0, gx1, gy1 = (int(v) for v in g[a])
        if image_shape is None:
            union = np.zeros((gy1 - gy0, gx1 - gx0), dtype=np.uint8)
        else:  # foreground outside the image, background inside until the masks are pasted
            union = np.ones((gy1 - gy0, gx1 - gx0), dtype=np.uint8)
            union[max(0, -gy0):image_shape[0] - gy0, max(0, -gx0):image_shape[1] - gx0] = 0
        for b in np.flatnonzero(touch[a]).tolist():
            j = int(live[b])
            x0, y0, x1, y1 = int(ix0[a, b]), int(iy0[a, b]), int(ix1[a, b]), int(iy1[a, b])
            union[y0 - gy0:y1 - gy0, x0 - gx0:x1 - gx0] |= masks.masks[j][y0 - roi[j, 1]:y1 - roi[j, 1],
                                                                         x0 - roi[j, 0]:x1 - roi[j, 0]]
        eroded = cv2.erode(union, kern, borderType=cv2.BORDER_REPLICATE)
        out[k] = out[k] & eroded[r:r + roi[k, 3] - roi[k, 1], r:r + roi[k, 2] - roi[k, 0]].astype(bool)
    return MaskSet(masks.roi, tuple(out))
